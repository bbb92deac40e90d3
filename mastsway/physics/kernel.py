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


@nb.njit(cache=True, inline="always", _nrt=False)
def _rot(cs, f, x, z):
    """R(phi_f) (x, z) with cs[f] = (cos phi_f, sin phi_f)."""
    c = cs[f, 0]
    s = cs[f, 1]
    return c * x + s * z, -s * x + c * z


def frame_arrays():
    """Work arrays for :func:`propagate`: o, phi, cs, v, w, a, al."""
    return (np.empty((NFRAME, 2)), np.empty(NFRAME), np.empty((NFRAME, 2)), np.empty((NFRAME, 2)),
            np.empty(NFRAME), np.empty((NFRAME, 2)), np.empty(NFRAME))


@nb.njit(cache=True, _nrt=False)
def motion_values_into(t, km, sw, out):
    """Prescribed slides at time t into out (4, 3): rows of [value, rate, accel].

    Row SLIDE_MAIN: the main motion (x_m / 2 on the mast-frame dummy, m);
    row SLIDE_FREE_LIFT: the piston's slide along the inner guide (-x_f, m).
    A deactivated motion holds its value with zero rate.
    """
    out[:, :] = 0.0
    _motion_row(t, km, 0, 1.0, sw[SW_MAIN] > 0.5, out[SLIDE_MAIN])
    _motion_row(t, km, 1, -1.0, sw[SW_FREE_LIFT] > 0.5, out[SLIDE_FREE_LIFT])


@nb.njit(cache=True, inline="always", _nrt=False)
def _motion_row(t, km, m, sign, on, row):
    v, r, a = step5_rates(t, km.mot[m, 0], km.mot[m, 1], km.mot[m, 2], km.mot[m, 3])
    row[0] = sign * v
    if on:
        row[1] = sign * r
        row[2] = sign * a


@nb.njit(cache=True)
def motion_values(t, km, sw):
    """:func:`motion_values_into` into a new (4, 3) array."""
    out = np.empty((4, 3))
    motion_values_into(t, km, sw, out)
    return out


@nb.njit(cache=True, _nrt=False)
def propagate(q, qd, qdd, slides, km, o, phi, cs, v, w, a, al):
    """Frame poses, velocities and accelerations, ground outwards.

    q, qd, qdd: (5,) coordinates and their rates; slides: (4, 3) prescribed
    slide [value, rate, accel] rows (row SLIDE_S4 is overwritten from q).
    Fills o (6,2) m, phi (6,) rad, cs (6,2) their cos and sin, v (6,2) m/s,
    w (6,) rad/s, a (6,2) m/s^2, al (6,) rad/s^2 for the frame reference points.
    """
    f_cslide, f_loc, f_parent, f_pslide, f_rot = km.f_cslide, km.f_loc, km.f_parent, km.f_pslide, km.f_rot
    slides[SLIDE_S4, 0] = q[4]
    slides[SLIDE_S4, 1] = qd[4]
    slides[SLIDE_S4, 2] = qdd[4]
    o[0, 0] = f_loc[0, 0]
    o[0, 1] = f_loc[0, 1]
    phi[0] = 0.0
    cs[0, 0] = 1.0
    cs[0, 1] = 0.0
    w[0] = 0.0
    al[0] = 0.0
    v[0, :] = 0.0
    a[0, :] = 0.0
    for f in range(1, NFRAME):
        p = f_parent[f]
        k = f_rot[f]
        th, thd, thdd = (q[k], qd[k], qdd[k]) if k >= 0 else (0.0, 0.0, 0.0)
        phi[f] = phi[p] + th
        cs[f, 0] = math.cos(phi[f])
        cs[f, 1] = math.sin(phi[f])
        w[f] = w[p] + thd
        al[f] = al[p] + thdd
        sp, spd, spdd = slides[f_pslide[f], 0], slides[f_pslide[f], 1], slides[f_pslide[f], 2]
        if f_pslide[f] == SLIDE_NONE:
            sp = spd = spdd = 0.0
        sc, scd, scdd = slides[f_cslide[f], 0], slides[f_cslide[f], 1], slides[f_cslide[f], 2]
        if f_cslide[f] == SLIDE_NONE:
            sc = scd = scdd = 0.0
        # parent side: pivot at loc_f + e_z sp in the parent's initial coordinates
        dpx, dpz = _rot(cs, p, f_loc[f, 0] - f_loc[p, 0], f_loc[f, 1] - f_loc[p, 1] + sp)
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


@nb.njit(cache=True, _nrt=False)
def point_offset(km, f, x0, z0, cs):
    """Global offset (x, z) from frame f's reference to the material point (x0, z0)."""
    return _rot(cs, f, x0 - km.f_loc[f, 0], z0 - km.f_loc[f, 1])


@nb.njit(cache=True, _nrt=False)
def frame_jacobians(o, cs, slides, km, jv, jw):
    """Partial velocities of the frame references, jv (5,6,2) and jw (5,6).

    From the current poses (o, cs and the slides as updated by
    :func:`propagate`): a rotation dof of
    frame g turns every frame f at or beyond g about g's pivot,
    ``d o_f / d theta = S (o_f - pivot_g)``; the slide s4 of frame g moves
    them along the parent's axis.  Prescribed slides have no partials.
    """
    f_cslide, f_loc, f_parent, f_pslide, f_rot = km.f_cslide, km.f_loc, km.f_parent, km.f_pslide, km.f_rot
    jv[:, :, :] = 0.0
    jw[:, :] = 0.0
    for f in range(1, NFRAME):
        g = f
        while g > 0:
            p = f_parent[g]
            sp = slides[f_pslide[g], 0] if f_pslide[g] != SLIDE_NONE else 0.0
            dpx, dpz = _rot(cs, p, f_loc[g, 0] - f_loc[p, 0], f_loc[g, 1] - f_loc[p, 1] + sp)
            k = f_rot[g]
            if k >= 0:
                rx = o[f, 0] - (o[p, 0] + dpx)
                rz = o[f, 1] - (o[p, 1] + dpz)
                jv[k, f, 0] = rz
                jv[k, f, 1] = -rx
                jw[k, f] = 1.0
            if f_pslide[g] == SLIDE_S4:
                ex, ez = cs[p, 1], cs[p, 0]
                jv[4, f, 0] += ex
                jv[4, f, 1] += ez
            if f_cslide[g] == SLIDE_S4:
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


Workspace = namedtuple("Workspace", [
    "slides", "o", "phi", "cs", "v", "w", "a", "al", "zero", "jv", "jw", "jb",
    "tc", "tau", "pos", "lengths", "tension", "M", "rhs", "Mf", "bf", "qd", "qdd", "idx",
])


@nb.njit(cache=True)
def make_workspace(km):
    """Scratch arrays for one evaluation of the equations (no allocation per call)."""
    n_pts = km.p_frame.shape[0]
    n_ch = km.ch_ea.shape[0]
    return Workspace(np.zeros((4, 3)), np.empty((NFRAME, 2)), np.empty(NFRAME), np.empty((NFRAME, 2)),
                     np.empty((NFRAME, 2)), np.empty(NFRAME), np.empty((NFRAME, 2)), np.empty(NFRAME),
                     np.zeros(NDOF), np.empty((NDOF, NFRAME, 2)), np.empty((NDOF, NFRAME)),
                     np.empty((NDOF, 2)), np.empty(4), np.empty(4), np.empty((n_pts, 2)),
                     np.empty(n_ch), np.empty(n_ch), np.empty((NDOF, NDOF)), np.empty(NDOF),
                     np.empty((NDOF, NDOF)), np.empty(NDOF), np.empty(NDOF), np.empty(NDOF),
                     np.empty(NDOF, dtype=np.int64))


@nb.njit(cache=True, _nrt=False)
def theta_c_into(km, slides, out):
    """Clearance angles of j1..j4 into out (4,), rad (eq. 3.2 with d(h) of eq. 3.4).

    d = d_max - x_m: with h = 2 x_m + h_f this is eq. 3.4's
    d_min + (h_max - h)/2 for h > h_f, and d_max while retracted.
    """
    tq_overlap, tq_theta_c = km.tq_overlap, km.tq_theta_c
    x_m = 2.0 * slides[SLIDE_MAIN, 0]
    for j in range(4):
        if tq_overlap[j]:
            out[j] = math.atan(km.alpha / (km.d_max - x_m))
        else:
            out[j] = tq_theta_c[j]


@nb.njit(cache=True)
def theta_c(km, slides):
    """:func:`theta_c_into` into a new (4,) array."""
    out = np.empty(4)
    theta_c_into(km, slides, out)
    return out


@nb.njit(cache=True, _nrt=False)
def joint_torques_into(q, qd, km, par, tc, tau):
    """BISTOP torsion torques on j1..j4 into tau (4,), N m (section 4.4).

    tc: clearance angles (rad); par = [kappa1..4 (N m/rad), c1..4 (N m s/rad)].
    """
    for j in range(4):
        tau[j] = bistop_scalar(q[j], qd[j], -tc[j], tc[j], par[j], km.tq_exp, par[4 + j], km.tq_chi)


@nb.njit(cache=True, _nrt=False)
def points_into(km, o, cs, pos):
    """Global (x, z) of every model point into pos (n_points, 2), m."""
    p_frame, p_xyz = km.p_frame, km.p_xyz
    for i in range(p_frame.shape[0]):
        f = p_frame[i]
        dx, dz = point_offset(km, f, p_xyz[i, 0], p_xyz[i, 2], cs)
        pos[i, 0] = o[f, 0] + dx
        pos[i, 1] = o[f, 1] + dz


@nb.njit(cache=True)
def point_positions(q, slides, km):
    """Global (x, z) of every model point, m; a new (n_points, 2) array."""
    ws = make_workspace(km)
    ws.slides[:, :] = slides
    propagate(q, ws.zero, ws.zero, ws.slides, km, ws.o, ws.phi, ws.cs, ws.v, ws.w, ws.a, ws.al)
    points_into(km, ws.o, ws.cs, ws.pos)
    return ws.pos


@nb.njit(cache=True)
def point_series(Y, slides, km, rows):
    """Global (x, z) of the points ``rows`` for every state in Y (n, 10): (n, len(rows), 2), m."""
    ws = make_workspace(km)
    ws.slides[:, :] = slides
    out = np.empty((Y.shape[0], rows.shape[0], 2))
    for i in range(Y.shape[0]):
        propagate(Y[i, :NDOF], ws.zero, ws.zero, ws.slides, km, ws.o, ws.phi, ws.cs, ws.v, ws.w, ws.a, ws.al)
        points_into(km, ws.o, ws.cs, ws.pos)
        for r in range(rows.shape[0]):
            out[i, r, 0] = ws.pos[rows[r], 0]
            out[i, r, 1] = ws.pos[rows[r], 1]
    return out


@nb.njit(cache=True)
def output_series(time, states, switches, km, par):
    """Post-processing of a run, per sample i of states (n, 10) at time[i] with switches[i]:
    point positions (n, n_points, 2) m, joint torques (n, 4) N m, chain tensions
    (n, n_chains) N, frame reference positions (n, 6, 2) m and angles (n, 6) rad."""
    n = time.shape[0]
    ws = make_workspace(km)
    pos = np.empty((n, km.p_frame.shape[0], 2))
    torques = np.empty((n, 4))
    tensions = np.empty((n, km.ch_ea.shape[0]))
    origins = np.empty((n, NFRAME, 2))
    angles = np.empty((n, NFRAME))
    for i in range(n):
        q = states[i, :NDOF]
        qd = states[i, NDOF:]
        motion_values_into(time[i], km, switches[i], ws.slides)
        propagate(q, ws.zero, ws.zero, ws.slides, km, ws.o, ws.phi, ws.cs, ws.v, ws.w, ws.a, ws.al)
        points_into(km, ws.o, ws.cs, ws.pos)
        theta_c_into(km, ws.slides, ws.tc)
        joint_torques_into(q, qd, km, par, ws.tc, ws.tau)
        chain_lengths_into(ws.pos, km, ws.lengths)
        chain_tensions_into(ws.lengths, km, switches[i], ws.tension)
        pos[i] = ws.pos
        torques[i] = ws.tau
        tensions[i] = ws.tension
        origins[i] = ws.o
        angles[i] = ws.phi
    return pos, torques, tensions, origins, angles


@nb.njit(cache=True, _nrt=False)
def chain_lengths_into(pos, km, lengths):
    """Total 3-D length of each chain into lengths, m (segments keep their y offsets)."""
    p_xyz, s_a, s_b, s_chain = km.p_xyz, km.s_a, km.s_b, km.s_chain
    lengths[:] = 0.0
    for s in range(s_a.shape[0]):
        ia, ib = s_a[s], s_b[s]
        dx = pos[ib, 0] - pos[ia, 0]
        dy = p_xyz[ib, 1] - p_xyz[ia, 1]
        dz = pos[ib, 1] - pos[ia, 1]
        lengths[s_chain[s]] += math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(cache=True)
def chain_lengths(pos, km):
    """Total 3-D length of each chain, m (a new array)."""
    lengths = np.empty(km.ch_ea.shape[0])
    chain_lengths_into(pos, km, lengths)
    return lengths


@nb.njit(cache=True, _nrt=False)
def chain_tensions_into(lengths, km, sw, t):
    """Chain tension into t, N: EA * max(0, 1 - L0 / max(1 mm, L)) (section 4.3)."""
    ch_ea, ch_l0 = km.ch_ea, km.ch_l0
    for c in range(lengths.shape[0]):
        ratio = 1.0 - ch_l0[c] / max(1e-3, lengths[c])
        t[c] = ch_ea[c] * ratio if (ratio > 0.0 and sw[SW_CHAIN0 + c] > 0.5) else 0.0


@nb.njit(cache=True, _nrt=False)
def pull_force(t, km, sw):
    """Pull force magnitude at time t, N (STEP5 profile, section 4.6)."""
    if sw[SW_PULL] < 0.5:
        return 0.0
    v, _, _ = step5_rates(t, km.pull_prof[0], 0.0, km.pull_prof[1], 1.0)
    return km.pull_mag * v


@nb.njit(cache=True, _nrt=False)
def assemble(t, q, qd, km, par, sw, ws):
    """Mass matrix ws.M (5,5) and right-hand side ws.rhs (5,) at (t, q, qd).

    Arrays are taken out of the tuples once: every attribute access inside a
    loop would cost numba a reference-count round trip.
    """
    o, cs, w, a, al, jv, jw, jb = ws.o, ws.cs, ws.w, ws.a, ws.al, ws.jv, ws.jw, ws.jb
    M, rhs, pos, slides, tension = ws.M, ws.rhs, ws.pos, ws.slides, ws.tension
    b_frame, b_mass, b_cm, b_inertia = km.b_frame, km.b_mass, km.b_cm, km.b_inertia
    p_frame, p_xyz, s_a, s_b, s_chain = km.p_frame, km.p_xyz, km.s_a, km.s_b, km.s_chain
    gx, gz = km.gravity[0], km.gravity[1]
    motion_values_into(t, km, sw, slides)
    propagate(q, qd, ws.zero, slides, km, o, ws.phi, cs, ws.v, w, a, al)
    frame_jacobians(o, cs, slides, km, jv, jw)
    M[:, :] = 0.0
    rhs[:] = 0.0
    # bodies: inertia and gravity
    for b in range(b_frame.shape[0]):
        f = b_frame[b]
        m = b_mass[b]
        inertia = b_inertia[b]
        dx, dz = point_offset(km, f, b_cm[b, 0], b_cm[b, 1], cs)
        abx = a[f, 0] + al[f] * dz - w[f] * w[f] * dx
        abz = a[f, 1] - al[f] * dx - w[f] * w[f] * dz
        fx = m * (gx - abx)
        fz = m * (gz - abz)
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
    tau = ws.tau
    theta_c_into(km, slides, ws.tc)
    joint_torques_into(q, qd, km, par, ws.tc, tau)
    for j in range(4):
        rhs[j] += tau[j]
    # chains: tension along every segment
    points_into(km, o, cs, pos)
    chain_lengths_into(pos, km, ws.lengths)
    chain_tensions_into(ws.lengths, km, sw, tension)
    for s in range(s_a.shape[0]):
        tn = tension[s_chain[s]]
        if tn == 0.0:
            continue
        ia, ib = s_a[s], s_b[s]
        dx = pos[ib, 0] - pos[ia, 0]
        dy = p_xyz[ib, 1] - p_xyz[ia, 1]
        dz = pos[ib, 1] - pos[ia, 1]
        ln = math.sqrt(dx * dx + dy * dy + dz * dz)
        fx, fz = tn * dx / ln, tn * dz / ln          # on end A, towards B
        _add_point_force(p_frame, ia, fx, fz, pos, o, jv, jw, rhs)
        _add_point_force(p_frame, ib, -fx, -fz, pos, o, jv, jw, rhs)
    # pull force on the load
    fp = pull_force(t, km, sw)
    if fp != 0.0:
        _add_point_force(p_frame, km.pull_point, fp * km.pull_dir[0], fp * km.pull_dir[1], pos, o, jv, jw, rhs)


@nb.njit(cache=True)
def mass_and_forces(t, q, qd, km, par, sw, M, rhs):
    """Fill the mass matrix M (5,5) and right-hand side rhs (5,) at (t, q, qd)."""
    ws = make_workspace(km)
    assemble(t, q, qd, km, par, sw, ws)
    M[:, :] = ws.M
    rhs[:] = ws.rhs


@nb.njit(cache=True, inline="always", _nrt=False)
def _add_point_force(p_frame, i, fx, fz, pos, o, jv, jw, rhs):
    f = p_frame[i]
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


@nb.njit(cache=True, inline="always", _nrt=False)
def _free_indices(sw, idx):
    """Fill idx with the free coordinates (angles unless locked, then s4); return their count."""
    n = 0
    for j in range(4):
        if sw[SW_LOCK0 + j] < 0.5:
            idx[n] = j
            n += 1
    idx[n] = 4
    return n + 1


@nb.njit(cache=True, _nrt=False)
def cholesky_solve_into(a, b, n, x):
    """Solve a[:n,:n] x = b[:n] for symmetric positive definite a (a is overwritten)."""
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
    for i in range(n):
        x[i] = b[i]
        for k in range(i):
            x[i] -= a[i, k] * x[k]
        x[i] /= a[i, i]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            x[i] -= a[k, i] * x[k]
        x[i] /= a[i, i]


@nb.njit(cache=True, _nrt=False)
def accelerations_into(t, q, qd, km, par, sw, ws):
    """q_ddot into ws.qdd from M q_ddot = rhs on the free coordinates (locked ones 0)."""
    assemble(t, q, qd, km, par, sw, ws)
    M, rhs, Mf, bf, idx, qdd = ws.M, ws.rhs, ws.Mf, ws.bf, ws.idx, ws.qdd
    n = _free_indices(sw, idx)
    for i in range(n):
        bf[i] = rhs[idx[i]]
        for j in range(n):
            Mf[i, j] = M[idx[i], idx[j]]
    sol = ws.jb[:, 0]          # scratch (jb is free again after assemble)
    cholesky_solve_into(Mf, bf, n, sol)
    qdd[:] = 0.0
    for i in range(n):
        qdd[idx[i]] = sol[i]


@nb.njit(cache=True, _nrt=False)
def state_derivative(t, y, km, par, sw, ws, out):
    """First-order form y = [q, qd]: out = [qd, q_ddot] (locked rows zero)."""
    qd, qdd = ws.qd, ws.qdd
    for k in range(NDOF):
        qd[k] = y[NDOF + k]
    for j in range(4):
        if sw[SW_LOCK0 + j] > 0.5:
            qd[j] = 0.0
    accelerations_into(t, y[:NDOF], qd, km, par, sw, ws)
    for k in range(NDOF):
        out[k] = qd[k]
        out[NDOF + k] = qdd[k]


@nb.njit(cache=True)
def static_residual(t, q, km, par, sw):
    """Generalised force at rest (qd = 0, motions frozen at time t), N or N m."""
    ws = make_workspace(km)
    sw_frozen = sw.copy()
    sw_frozen[SW_MAIN] = 0.0        # frozen motions: value kept, rates zero
    sw_frozen[SW_FREE_LIFT] = 0.0
    assemble(t, q, ws.zero, km, par, sw_frozen, ws)
    return ws.rhs.copy()


@nb.njit(cache=True)
def energy(t, y, km, par, sw):
    """Total mechanical energy, J: kinetic + gravity + chains + torsion springs.

    Valid as a conserved quantity when motions are at rest, damping is off
    and the pull is inactive.  Chain energy integrates eq. 3.5's SimXpert
    form: EA (L - L0 - L0 ln(L / L0)) for L > L0.
    """
    b_cm, b_frame, b_mass, ch_ea, ch_l0, gravity = km.b_cm, km.b_frame, km.b_mass, km.ch_ea, km.ch_l0, km.gravity
    q = y[:NDOF]
    qd = y[NDOF:]
    ws = make_workspace(km)
    assemble(t, q, qd, km, par, sw, ws)
    kinetic = 0.5 * qd @ (ws.M @ qd)
    potential = 0.0
    for b in range(b_frame.shape[0]):
        f = b_frame[b]
        dx, dz = point_offset(km, f, b_cm[b, 0], b_cm[b, 1], ws.cs)
        potential -= b_mass[b] * (gravity[0] * (ws.o[f, 0] + dx) + gravity[1] * (ws.o[f, 1] + dz))
    for c in range(ws.lengths.shape[0]):
        ln, l0 = ws.lengths[c], ch_l0[c]
        if ln > l0 and sw[SW_CHAIN0 + c] > 0.5:
            potential += ch_ea[c] * (ln - l0 - l0 * math.log(ln / l0))
    for j in range(4):
        pen = abs(q[j]) - ws.tc[j]
        if pen > 0.0:
            potential += par[j] * pen ** (km.tq_exp + 1.0) / (km.tq_exp + 1.0)
    return kinetic + potential


@nb.njit(cache=True, _nrt=False)
def state_derivative_args(t, y, args, out):
    """:func:`state_derivative` with (km, par, sw, workspace) packed for the integrator."""
    state_derivative(t, y, args[0], args[1], args[2], args[3], out)
