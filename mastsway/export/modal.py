"""Real modal form of a linear mast model: the coordinates an LPV family interpolates.

For every oscillating eigenvalue pair lambda = sigma +- i omega_d of A (eigenvector
v, scaled so that its *reference* output -- e.g. the top marker's x -- is 1) the
modal coordinates are (p, p_dot): p is that mode's contribution to the reference
output, and the block of A is the companion form ``[[0, 1], [-|lambda|^2, 2 sigma]]``
= ``[[0, 1], [-omega_n^2, -2 zeta omega_n]]``.  With v = a + i b,
``x = (a - b sigma/omega_d) p + (b/omega_d) p_dot``.  A real (overdamped)
eigenvalue keeps a one-state block ``[lambda]`` with its real eigenvector.
Order: oscillating modes by |lambda|, then real ones by |lambda|.

Interpolating these blocks interpolates omega_n^2 and zeta omega_n, which
vary smoothly over (h, m); interpolating the physical-coordinate A entrywise
does not (the gravity-softened sway mode's omega^2 is a small difference of
large stiffness entries: at 10 m / 750 kg between 9 and 11 m it gives 0.87 Hz
for a true 0.66 Hz, the modal form 0.68 Hz).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class ModalForm:
    """x = T xi; A_m = T^-1 A T, B_m = T^-1 B, C_m = C T.  kinds: per mode "oscillating" or
    "real"; eigenvalues (modes,) complex, 1/s (upper half plane); vectors (n, modes) complex,
    reference component 1; reference: per mode the row of [C; I] it is scaled by."""

    T: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    kinds: list
    eigenvalues: np.ndarray
    vectors: np.ndarray
    reference: list


def _modes(A: np.ndarray):
    lam, vec = np.linalg.eig(A)
    scale = np.abs(lam).max()
    osc = [i for i in range(lam.size) if lam[i].imag > 1e-9 * scale]
    real = [i for i in range(lam.size) if abs(lam[i].imag) <= 1e-9 * scale]
    osc.sort(key=lambda i: abs(lam[i]))
    real.sort(key=lambda i: abs(lam[i]))
    return lam[osc + real], vec[:, osc + real], ["oscillating"] * len(osc) + ["real"] * len(real)


def mac(u: np.ndarray, v: np.ndarray) -> float:
    """Modal assurance criterion |u^H v|^2 / (|u|^2 |v|^2) of two (complex) vectors."""
    return float(abs(np.vdot(u, v)) ** 2 / (np.vdot(u, u).real * np.vdot(v, v).real))


def modal_form(A, B, C, D, previous: ModalForm | None = None) -> ModalForm:
    """The real modal form; with ``previous`` (a neighbouring point) modes are matched to it by
    the MAC of their outputs and states ([C; I] v), one to one (the assignment of largest total
    MAC, per kind), and scaled by the same reference rows, so that the forms interpolate."""
    lam, vec, kinds = _modes(A)
    n = A.shape[0]
    observe = np.vstack([C, np.eye(n)])
    if previous is not None:
        if sorted(kinds) != sorted(previous.kinds):
            raise ValueError("the modal structure changes between neighbouring points "
                             f"({kinds.count('real')} vs {previous.kinds.count('real')} overdamped modes)")
        order = np.empty(lam.size, dtype=int)
        for kind in set(kinds):
            old = [j for j, k in enumerate(previous.kinds) if k == kind]
            new = [i for i, k in enumerate(kinds) if k == kind]
            score = np.array([[mac(observe @ previous.vectors[:, j], observe @ vec[:, i]) for i in new]
                              for j in old])
            rows, cols = linear_sum_assignment(-score)
            order[[old[r] for r in rows]] = [new[c] for c in cols]
        lam, vec, kinds = lam[order], vec[:, order], [kinds[i] for i in order]
        reference = list(previous.reference)
    else:
        reference = [int(np.argmax(np.abs(observe @ vec[:, i]))) for i in range(lam.size)]
    vec = vec / (observe[reference] * vec.T).sum(axis=1)[None, :]
    cols = []
    for i, kind in enumerate(kinds):
        if kind == "real":
            cols.append(vec[:, i].real)
            continue
        a, b = vec[:, i].real, vec[:, i].imag
        sigma, omega = lam[i].real, lam[i].imag
        cols += [a - b * sigma / omega, b / omega]
    T = np.column_stack(cols)
    Tinv = np.linalg.inv(T)
    return ModalForm(T, Tinv @ A @ T, Tinv @ B, C @ T, np.asarray(D, float).copy(), kinds, lam, vec, reference)
