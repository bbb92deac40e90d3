"""Input shapers (ZV, ZVD) for reach and lift commands, and their residual sway.

A shaper is a train of impulses A_i at times t_i (sum A_i = 1); the shaped
command is the convolution ``sum_i A_i command(t - t_i)``
(``command.shifted(t_i).scaled(A_i)``, summed exactly by ``Profile.__add__``).
For a mode of natural frequency omega_n and damping ratio zeta, with
omega_d = omega_n sqrt(1 - zeta^2) and K = exp(-zeta pi / sqrt(1 - zeta^2))
(Singer & Seering 1990)::

    ZV:  A = [1, K] / (1 + K),               t = [0, pi/omega_d]
    ZVD: A = [1, 2K, K^2] / (1 + K)^2,       t = [0, pi/omega_d, 2 pi/omega_d]

ZV cancels that mode's residual vibration exactly in a linear model; ZVD also
zeroes its derivative with respect to omega_n, so it tolerates a wrong
frequency better at the price of another half period of command time.
:func:`vibration_ratio` is the residual relative to the unshaped command
(the classic sensitivity curve) of a single linear mode.
"""
from __future__ import annotations

import functools
import math
import operator
from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.physics.profiles import Profile

SHAPERS = ("zv", "zvd")
#: the fastest mode a shaper is designed for, Hz (impulses half a period apart: 5 ms; a mast's sway modes
#: lie below ~20 Hz)
MAX_FREQUENCY = 100.0


@dataclass(frozen=True)
class Shaper:
    """name; times (s) and amplitudes (sum 1) of the impulses; the design frequency (Hz) and damping ratio."""

    name: str
    times: np.ndarray
    amplitudes: np.ndarray
    frequency: float
    damping_ratio: float

    @property
    def duration(self) -> float:
        """The time the shaper adds to a command, s."""
        return float(self.times[-1])

    def shape(self, command: Profile) -> Profile:
        """The shaped command: sum_i A_i command(t - t_i)."""
        parts = [command.shifted(float(t)).scaled(float(a)) for t, a in zip(self.times, self.amplitudes)]
        return functools.reduce(operator.add, parts)


def design(name: str, frequency: float, damping_ratio: float) -> Shaper:
    """The ``zv`` or ``zvd`` shaper for a mode of ``frequency`` Hz (natural) and ``damping_ratio``."""
    if not (math.isfinite(frequency) and frequency > 0 and 0 <= damping_ratio < 1):
        raise MastswayInputError(f"shape: the configuration does not oscillate (f = {frequency:g} Hz, "
                                 f"zeta = {damping_ratio:g}): no shaper to design")
    if frequency > MAX_FREQUENCY:
        raise MastswayInputError(f"shape: frequency {frequency:g} Hz: at most {MAX_FREQUENCY:g} Hz (a mast's sway "
                                 f"modes lie below ~20 Hz)")
    root = math.sqrt(1.0 - damping_ratio ** 2)
    half = math.pi / (2 * math.pi * frequency * root)
    k = math.exp(-damping_ratio * math.pi / root)
    if name == "zv":
        amps, times = np.array([1.0, k]) / (1 + k), np.array([0.0, half])
    elif name == "zvd":
        amps, times = np.array([1.0, 2 * k, k * k]) / (1 + k) ** 2, np.array([0.0, half, 2 * half])
    else:
        raise MastswayInputError.of("shapers", f"{name}", f"unknown shaper (known: {', '.join(SHAPERS)})")
    return Shaper(name.upper(), times, amps, float(frequency), float(damping_ratio))


def vibration_ratio(shaper: Shaper, frequency, damping_ratio) -> np.ndarray:
    """Residual vibration of a linear mode (frequency Hz, damping ratio) with the shaper relative
    to the unshaped command, at any time after the last impulse: ``|sum_i A_i exp(-lambda t_i)|``,
    lambda = -zeta omega_n + i omega_d (each impulse starts a free vibration exp(lambda (t - t_i)))."""
    w = 2 * np.pi * np.atleast_1d(np.asarray(frequency, float))
    lam = -damping_ratio * w + 1j * w * np.sqrt(1 - damping_ratio ** 2)
    terms = shaper.amplitudes[:, None] * np.exp(-lam[None, :] * shaper.times[:, None])
    return np.abs(terms.sum(axis=0))
