"""Compiled equations of motion of the planar Triplex HiLo mast.

Generalised coordinates (SI units inside the kernels: m, kg, N, s, rad)::

    q = [theta1, theta2, theta3, theta4, s4]

theta1 is the mast frame's angle on the reach carriage (joint j1), theta2 and
theta3 the relative angles at the revolute-prismatic joints j2 and j3,
theta4 the forks' angle on the fork carriage (j4), s4 the forks' slide along
the inner guide (held by the free-lift chain).  Angles are positive when the
upper body tilts forward (+x): a rotation about +y.

The bodies move with six kinematic *frames* (0 ground, 1 mast frame,
2 middle guide, 3 inner guide, 4 free-lift piston, 5 forks with load).  A
frame f hangs from its parent p at a joint whose pivot slides along the parent
by ``s_p`` and whose child slides along itself by ``s_c`` (thesis section 3.1,
Figure 3.4, Table 4.6: the j2/j3 pivots ride x_m/2 up the parent while the
child rises another x_m/2; the piston slides by -x_f; the fork carriage by
s4).  Prismatic directions are the local z axes, so they turn with their
guide.  A point with initial global coordinates p0 on frame f is at::

    r = o_f + R(phi_f) (p0 - loc_f),   R(phi) (x, z) = (c x + s z, -s x + c z)

Velocities and accelerations are propagated from the ground outwards with the
moving-pivot terms kept (``2 w S R e_z s_dot`` Coriolis and ``R e_z s_ddot``
terms of the prescribed slides).  The equations of motion are the projected
Newton-Euler equations (Kane's form)::

    M(q, t) q_ddot = sum_b J_b^T (m_b g - m_b a_b^bias) - I_b w_b^T alpha_b^bias + Q

with Q the joint torques (BISTOP, section 4.4), chain forces (eq. 3.5 in the
SimXpert form of section 4.3) and the pull force.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numba as nb
import numpy as np

from mastsway.physics.adams import bistop_scalar, step5_rates

NDOF = 5
NSTATE = 2 * NDOF
NFRAME = 6
# slide sources (f_pslide / f_cslide)
SLIDE_NONE, SLIDE_MAIN, SLIDE_FREE_LIFT, SLIDE_S4 = 0, 1, 2, 3
# switch vector: rotation locks of j1..j4, pull, main motion, free-lift motion, chains
SW_LOCK0, SW_PULL, SW_MAIN, SW_FREE_LIFT, SW_CHAIN0 = 0, 4, 5, 6, 7

KernelModel = namedtuple("KernelModel", [
    "f_parent", "f_loc", "f_rot", "f_pslide", "f_cslide",          # frames
    "b_frame", "b_mass", "b_cm", "b_inertia",                        # bodies
    "gravity",                                                       # (2,) m/s^2
    "p_frame", "p_xyz",                                              # points
    "s_a", "s_b", "s_chain", "ch_ea", "ch_l0",                       # chains
    "tq_theta_c", "tq_overlap", "tq_exp", "tq_chi", "alpha", "d_max",  # torsion
    "mot",                                                           # (2, 4) STEP5 args
    "pull_point", "pull_dir", "pull_mag", "pull_prof",               # pull
])


@nb.njit(cache=True, inline="always")
def _rot(cs, f, x, z):
    """R(phi_f) (x, z) with cs[f] = (cos phi_f, sin phi_f)."""
    c = cs[f, 0]
    s = cs[f, 1]
    return c * x + s * z, -s * x + c * z


def frame_arrays():
    """Work arrays for :func:`propagate`: o, phi, cs, v, w, a, al."""
    return (np.empty((NFRAME, 2)), np.empty(NFRAME), np.empty((NFRAME, 2)), np.empty((NFRAME, 2)),
            np.empty(NFRAME), np.empty((NFRAME, 2)), np.empty(NFRAME))


@nb.njit(cache=True)
def motion_values(t, km, sw):
    """Prescribed slides at time t: (3, 3) array of [value, rate, accel].

    Row SLIDE_MAIN: the main motion (x_m / 2 on the mast-frame dummy, m);
    row SLIDE_FREE_LIFT: the piston's slide along the inner guide (-x_f, m).
    A deactivated motion holds its value with zero rate.
    """
    out = np.zeros((4, 3))
    for row, m, on in ((SLIDE_MAIN, 0, sw[SW_MAIN]), (SLIDE_FREE_LIFT, 1, sw[SW_FREE_LIFT])):
        v, r, a = step5_rates(t, km.mot[m, 0], km.mot[m, 1], km.mot[m, 2], km.mot[m, 3])
        sign = 1.0 if m == 0 else -1.0
        out[row, 0] = sign * v
        if on > 0.5:
            out[row, 1] = sign * r
            out[row, 2] = sign * a
    return out


@nb.njit(cache=True)
def propagate(q, qd, qdd, slides, km, o, phi, cs, v, w, a, al):
    """Frame poses, velocities and accelerations, ground outwards.

    q, qd, qdd: (5,) coordinates and their rates; slides: (4, 3) prescribed
    slide [value, rate, accel] rows (row SLIDE_S4 is overwritten from q).
    Fills o (6,2) m, phi (6,) rad, cs (6,2) their cos and sin, v (6,2) m/s,
    w (6,) rad/s, a (6,2) m/s^2, al (6,) rad/s^2 for the frame reference points.
    """
    slides[SLIDE_S4, 0] = q[4]
    slides[SLIDE_S4, 1] = qd[4]
    slides[SLIDE_S4, 2] = qdd[4]
    o[0, 0] = km.f_loc[0, 0]
    o[0, 1] = km.f_loc[0, 1]
    phi[0] = 0.0
    cs[0, 0] = 1.0
    cs[0, 1] = 0.0
    w[0] = 0.0
    al[0] = 0.0
    v[0, :] = 0.0
    a[0, :] = 0.0
    for f in range(1, NFRAME):
        p = km.f_parent[f]
        k = km.f_rot[f]
        th, thd, thdd = (q[k], qd[k], qdd[k]) if k >= 0 else (0.0, 0.0, 0.0)
        phi[f] = phi[p] + th
        cs[f, 0] = math.cos(phi[f])
        cs[f, 1] = math.sin(phi[f])
        w[f] = w[p] + thd
        al[f] = al[p] + thdd
        sp, spd, spdd = slides[km.f_pslide[f], 0], slides[km.f_pslide[f], 1], slides[km.f_pslide[f], 2]
        if km.f_pslide[f] == SLIDE_NONE:
            sp = spd = spdd = 0.0
        sc, scd, scdd = slides[km.f_cslide[f], 0], slides[km.f_cslide[f], 1], slides[km.f_cslide[f], 2]
        if km.f_cslide[f] == SLIDE_NONE:
            sc = scd = scdd = 0.0
        # parent side: pivot at loc_f + e_z sp in the parent's initial coordinates
        dpx, dpz = _rot(cs, p, km.f_loc[f, 0] - km.f_loc[p, 0], km.f_loc[f, 1] - km.f_loc[p, 1] + sp)
        epx, epz = cs[p, 1], cs[p, 0]
        # child side: the frame's reference sits e_z sc above the pivot
        ecx, ecz = cs[f, 1], cs[f, 0]
        dcx, dcz = ecx * sc, ecz * sc
        wp, wf, alp, alf = w[p], w[f], al[p], al[f]
        o[f, 0] = o[p, 0] + dpx + dcx
        o[f, 1] = o[p, 1] + dpz + dcz
        # S(x, z) = (z, -x) is d/dphi of R
        v[f, 0] = v[p, 0] + wp * dpz + epx * spd + wf * dcz + ecx * scd
        v[f, 1] = v[p, 1] - wp * dpx + epz * spd - wf * dcx + ecz * scd
        a[f, 0] = (a[p, 0] + alp * dpz - wp * wp * dpx + 2.0 * wp * epz * spd + epx * spdd
                   + alf * dcz - wf * wf * dcx + 2.0 * wf * ecz * scd + ecx * scdd)
        a[f, 1] = (a[p, 1] - alp * dpx - wp * wp * dpz - 2.0 * wp * epx * spd + epz * spdd
                   - alf * dcx - wf * wf * dcz - 2.0 * wf * ecx * scd + ecz * scdd)


@nb.njit(cache=True)
def point_offset(km, f, x0, z0, cs):
    """Global offset (x, z) from frame f's reference to the material point (x0, z0)."""
    return _rot(cs, f, x0 - km.f_loc[f, 0], z0 - km.f_loc[f, 1])


@nb.njit(cache=True)
def frame_jacobians(o, cs, slides, km, jv, jw):
    """Partial velocities of the frame references, jv (5,6,2) and jw (5,6).

    From the current poses (o, cs and the slides as updated by
    :func:`propagate`): a rotation dof of
    frame g turns every frame f at or beyond g about g's pivot,
    ``d o_f / d theta = S (o_f - pivot_g)``; the slide s4 of frame g moves
    them along the parent's axis.  Prescribed slides have no partials.
    """
    jv[:, :, :] = 0.0
    jw[:, :] = 0.0
    for f in range(1, NFRAME):
        g = f
        while g > 0:
            p = km.f_parent[g]
            sp = slides[km.f_pslide[g], 0] if km.f_pslide[g] != SLIDE_NONE else 0.0
            dpx, dpz = _rot(cs, p, km.f_loc[g, 0] - km.f_loc[p, 0], km.f_loc[g, 1] - km.f_loc[p, 1] + sp)
            k = km.f_rot[g]
            if k >= 0:
                rx = o[f, 0] - (o[p, 0] + dpx)
                rz = o[f, 1] - (o[p, 1] + dpz)
                jv[k, f, 0] = rz
                jv[k, f, 1] = -rx
                jw[k, f] = 1.0
            if km.f_pslide[g] == SLIDE_S4:
                ex, ez = cs[p, 1], cs[p, 0]
                jv[4, f, 0] += ex
                jv[4, f, 1] += ez
            if km.f_cslide[g] == SLIDE_S4:
                ex, ez = cs[g, 1], cs[g, 0]
                jv[4, f, 0] += ex
                jv[4, f, 1] += ez
            g = p


@nb.njit(cache=True)
def frame_jacobians_by_propagation(q, slides, km, jv, jw):
    """The same partial velocities from unit-rate velocity propagation (a check)."""
    o = np.empty((NFRAME, 2))
    phi = np.empty(NFRAME)
    cs = np.empty((NFRAME, 2))
    a = np.empty((NFRAME, 2))
    al = np.empty(NFRAME)
    zero = np.zeros(NDOF)
    unit = np.zeros(NDOF)
    sl = slides.copy()
    sl[SLIDE_MAIN, 1] = 0.0
    sl[SLIDE_FREE_LIFT, 1] = 0.0
    for k in range(NDOF):
        unit[:] = 0.0
        unit[k] = 1.0
        propagate(q, unit, zero, sl, km, o, phi, cs, jv[k], jw[k], a, al)


@nb.njit(cache=True)
def theta_c(km, slides):
    """Clearance angles of j1..j4, rad (eq. 3.2 with the overlap d(h) of eq. 3.4).

    d = d_max - x_m: with h = 2 x_m + h_f this is eq. 3.4's
    d_min + (h_max - h)/2 for h > h_f, and d_max while retracted.
    """
    out = np.empty(4)
    x_m = 2.0 * slides[SLIDE_MAIN, 0]
    for j in range(4):
        if km.tq_overlap[j]:
            out[j] = math.atan(km.alpha / (km.d_max - x_m))
        else:
            out[j] = km.tq_theta_c[j]
    return out


@nb.njit(cache=True)
def joint_torques(q, qd, slides, km, par):
    """BISTOP torsion torques on j1..j4, N m (section 4.4).

    par = [kappa1..4 (N m/rad), c1..4 (N m s/rad)].
    """
    tc = theta_c(km, slides)
    tau = np.empty(4)
    for j in range(4):
        tau[j] = bistop_scalar(q[j], qd[j], -tc[j], tc[j], par[j], km.tq_exp, par[4 + j], km.tq_chi)
    return tau


@nb.njit(cache=True)
def point_positions(q, slides, km):
    """Global (x, z) of every model point, m; (n_points, 2)."""
    o = np.empty((NFRAME, 2))
    phi = np.empty(NFRAME)
    cs = np.empty((NFRAME, 2))
    v = np.empty((NFRAME, 2))
    w = np.empty(NFRAME)
    a = np.empty((NFRAME, 2))
    al = np.empty(NFRAME)
    z = np.zeros(NDOF)
    propagate(q, z, z, slides.copy(), km, o, phi, cs, v, w, a, al)
    n = km.p_frame.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        f = km.p_frame[i]
        dx, dz = point_offset(km, f, km.p_xyz[i, 0], km.p_xyz[i, 2], cs)
        out[i, 0] = o[f, 0] + dx
        out[i, 1] = o[f, 1] + dz
    return out


@nb.njit(cache=True)
def chain_lengths(pos, km):
    """Total 3-D length of each chain, m (segments keep their y offsets)."""
    lengths = np.zeros(km.ch_ea.shape[0])
    for s in range(km.s_a.shape[0]):
        ia, ib = km.s_a[s], km.s_b[s]
        dx = pos[ib, 0] - pos[ia, 0]
        dy = km.p_xyz[ib, 1] - km.p_xyz[ia, 1]
        dz = pos[ib, 1] - pos[ia, 1]
        lengths[km.s_chain[s]] += math.sqrt(dx * dx + dy * dy + dz * dz)
    return lengths


@nb.njit(cache=True)
def chain_tensions(lengths, km, sw):
    """Chain tension, N: EA * max(0, 1 - L0 / max(1 mm, L)) (section 4.3)."""
    t = np.empty(lengths.shape[0])
    for c in range(lengths.shape[0]):
        ratio = 1.0 - km.ch_l0[c] / max(1e-3, lengths[c])
        t[c] = km.ch_ea[c] * ratio if (ratio > 0.0 and sw[SW_CHAIN0 + c] > 0.5) else 0.0
    return t


@nb.njit(cache=True)
def pull_force(t, km, sw):
    """Pull force magnitude at time t, N (STEP5 profile, section 4.6)."""
    if sw[SW_PULL] < 0.5:
        return 0.0
    v, _, _ = step5_rates(t, km.pull_prof[0], 0.0, km.pull_prof[1], 1.0)
    return km.pull_mag * v


@nb.njit(cache=True)
def mass_and_forces(t, q, qd, km, par, sw, M, rhs):
    """Fill the mass matrix M (5,5) and right-hand side rhs (5,) at (t, q, qd)."""
    slides = motion_values(t, km, sw)
    o = np.empty((NFRAME, 2))
    phi = np.empty(NFRAME)
    cs = np.empty((NFRAME, 2))
    v = np.empty((NFRAME, 2))
    w = np.empty(NFRAME)
    a = np.empty((NFRAME, 2))
    al = np.empty(NFRAME)
    zero = np.zeros(NDOF)
    propagate(q, qd, zero, slides, km, o, phi, cs, v, w, a, al)
    jv = np.empty((NDOF, NFRAME, 2))
    jw = np.empty((NDOF, NFRAME))
    frame_jacobians(o, cs, slides, km, jv, jw)
    M[:, :] = 0.0
    rhs[:] = 0.0
    jb = np.empty((NDOF, 2))
    # bodies: inertia and gravity
    for b in range(km.b_frame.shape[0]):
        f = km.b_frame[b]
        m = km.b_mass[b]
        inertia = km.b_inertia[b]
        dx, dz = point_offset(km, f, km.b_cm[b, 0], km.b_cm[b, 1], cs)
        abx = a[f, 0] + al[f] * dz - w[f] * w[f] * dx
        abz = a[f, 1] - al[f] * dx - w[f] * w[f] * dz
        fx = m * (km.gravity[0] - abx)
        fz = m * (km.gravity[1] - abz)
        for k in range(NDOF):
            jb[k, 0] = jv[k, f, 0] + jw[k, f] * dz
            jb[k, 1] = jv[k, f, 1] - jw[k, f] * dx
        for k in range(NDOF):
            rhs[k] += jb[k, 0] * fx + jb[k, 1] * fz - inertia * jw[k, f] * al[f]
            for l in range(k, NDOF):
                M[k, l] += m * (jb[k, 0] * jb[l, 0] + jb[k, 1] * jb[l, 1]) + inertia * jw[k, f] * jw[l, f]
    for k in range(NDOF):
        for l in range(k):
            M[k, l] = M[l, k]
    # joint torsion elements act on the relative angles directly
    tau = joint_torques(q, qd, slides, km, par)
    for j in range(4):
        rhs[j] += tau[j]
    # chains: tension along every segment
    n_pts = km.p_frame.shape[0]
    pos = np.empty((n_pts, 2))
    for i in range(n_pts):
        f = km.p_frame[i]
        dx, dz = point_offset(km, f, km.p_xyz[i, 0], km.p_xyz[i, 2], cs)
        pos[i, 0] = o[f, 0] + dx
        pos[i, 1] = o[f, 1] + dz
    tension = chain_tensions(chain_lengths(pos, km), km, sw)
    for s in range(km.s_a.shape[0]):
        tn = tension[km.s_chain[s]]
        if tn == 0.0:
            continue
        ia, ib = km.s_a[s], km.s_b[s]
        dx = pos[ib, 0] - pos[ia, 0]
        dy = km.p_xyz[ib, 1] - km.p_xyz[ia, 1]
        dz = pos[ib, 1] - pos[ia, 1]
        ln = math.sqrt(dx * dx + dy * dy + dz * dz)
        fx, fz = tn * dx / ln, tn * dz / ln          # on end A, towards B
        _add_point_force(km, ia, fx, fz, pos, o, jv, jw, rhs)
        _add_point_force(km, ib, -fx, -fz, pos, o, jv, jw, rhs)
    # pull force on the load
    fp = pull_force(t, km, sw)
    if fp != 0.0:
        _add_point_force(km, km.pull_point, fp * km.pull_dir[0], fp * km.pull_dir[1], pos, o, jv, jw, rhs)


@nb.njit(cache=True, inline="always")
def _add_point_force(km, i, fx, fz, pos, o, jv, jw, rhs):
    f = km.p_frame[i]
    dx = pos[i, 0] - o[f, 0]
    dz = pos[i, 1] - o[f, 1]
    for k in range(NDOF):
        rhs[k] += fx * (jv[k, f, 0] + jw[k, f] * dz) + fz * (jv[k, f, 1] - jw[k, f] * dx)


@nb.njit(cache=True)
def free_mask(sw):
    """Which coordinates move: the four angles unless locked, and s4."""
    free = np.ones(NDOF, dtype=np.bool_)
    for j in range(4):
        free[j] = sw[SW_LOCK0 + j] < 0.5
    return free


@nb.njit(cache=True)
def cholesky_solve(a, b):
    """Solve a x = b for a small symmetric positive definite a (a is overwritten)."""
    n = a.shape[0]
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        d = math.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    x = b.copy()
    for i in range(n):
        for k in range(i):
            x[i] -= a[i, k] * x[k]
        x[i] /= a[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= a[k, i] * x[k]
        x[i] /= a[i, i]
    return x


@nb.njit(cache=True)
def accelerations(t, q, qd, km, par, sw):
    """q_ddot (5,) from M q_ddot = rhs on the free coordinates (locked ones 0)."""
    M = np.empty((NDOF, NDOF))
    rhs = np.empty(NDOF)
    mass_and_forces(t, q, qd, km, par, sw, M, rhs)
    free = free_mask(sw)
    idx = np.nonzero(free)[0]
    n = idx.shape[0]
    Mf = np.empty((n, n))
    bf = np.empty(n)
    for i in range(n):
        bf[i] = rhs[idx[i]]
        for j in range(n):
            Mf[i, j] = M[idx[i], idx[j]]
    sol = cholesky_solve(Mf, bf)
    qdd = np.zeros(NDOF)
    for i in range(n):
        qdd[idx[i]] = sol[i]
    return qdd


@nb.njit(cache=True)
def state_derivative(t, y, km, par, sw, out):
    """First-order form y = [q, qd]: out = [qd, q_ddot] (locked rows zero)."""
    free = free_mask(sw)
    q = y[:NDOF]
    qd = y[NDOF:].copy()
    for k in range(NDOF):
        if not free[k]:
            qd[k] = 0.0
    qdd = accelerations(t, q, qd, km, par, sw)
    for k in range(NDOF):
        out[k] = qd[k]
        out[NDOF + k] = qdd[k]


@nb.njit(cache=True)
def static_residual(t, q, km, par, sw):
    """Generalised force at rest (qd = 0, motions frozen at time t), N or N m."""
    M = np.empty((NDOF, NDOF))
    rhs = np.empty(NDOF)
    sw_frozen = sw.copy()
    sw_frozen[SW_MAIN] = 0.0        # frozen motions: value kept, rates zero
    sw_frozen[SW_FREE_LIFT] = 0.0
    mass_and_forces(t, q, np.zeros(NDOF), km, par, sw_frozen, M, rhs)
    return rhs


@nb.njit(cache=True)
def energy(t, y, km, par, sw):
    """Total mechanical energy, J: kinetic + gravity + chains + torsion springs.

    Valid as a conserved quantity when motions are at rest, damping is off
    and the pull is inactive.  Chain energy integrates eq. 3.5's SimXpert
    form: EA (L - L0 - L0 ln(L / L0)) for L > L0.
    """
    q = y[:NDOF]
    qd = y[NDOF:]
    M = np.empty((NDOF, NDOF))
    rhs = np.empty(NDOF)
    mass_and_forces(t, q, qd, km, par, sw, M, rhs)
    kinetic = 0.5 * qd @ (M @ qd)
    slides = motion_values(t, km, sw)
    o = np.empty((NFRAME, 2))
    phi = np.empty(NFRAME)
    cs = np.empty((NFRAME, 2))
    v = np.empty((NFRAME, 2))
    w = np.empty(NFRAME)
    a = np.empty((NFRAME, 2))
    al = np.empty(NFRAME)
    z = np.zeros(NDOF)
    propagate(q, z, z, slides, km, o, phi, cs, v, w, a, al)
    potential = 0.0
    for b in range(km.b_frame.shape[0]):
        f = km.b_frame[b]
        dx, dz = point_offset(km, f, km.b_cm[b, 0], km.b_cm[b, 1], cs)
        potential -= km.b_mass[b] * (km.gravity[0] * (o[f, 0] + dx) + km.gravity[1] * (o[f, 1] + dz))
    lengths = chain_lengths(point_positions(q, slides, km), km)
    for c in range(lengths.shape[0]):
        ln, l0 = lengths[c], km.ch_l0[c]
        if ln > l0 and sw[SW_CHAIN0 + c] > 0.5:
            potential += km.ch_ea[c] * (ln - l0 - l0 * math.log(ln / l0))
    tc = theta_c(km, slides)
    for j in range(4):
        pen = abs(q[j]) - tc[j]
        if pen > 0.0:
            potential += par[j] * pen ** (km.tq_exp + 1.0) / (km.tq_exp + 1.0)
    return kinetic + potential


@nb.njit(cache=True)
def state_derivative_args(t, y, args, out):
    """:func:`state_derivative` with (km, par, sw) packed for the integrator."""
    state_derivative(t, y, args[0], args[1], args[2], out)
