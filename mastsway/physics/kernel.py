"""Compiled equations of motion of a planar mast: any frame tree the model file describes.

Generalised coordinates (SI units inside the kernels: m, kg, N, s, rad)::

    q = [theta_1 .. theta_R, s_1 .. s_S]

theta_j is the relative angle at revolute joint j (the model file's joints of
type ``revolute`` or ``revolute_prismatic`` in file order: j1 the mast frame
on the reach carriage, then the stages' roller joints, then the fork
carriage), s_k a free slide (the fork carriage along the inner stage, held by
its chain).  Angles are positive when the upper body tilts forward (+x): a
rotation about +y.  For the thesis' Triplex HiLo q = [theta1..theta4, s4].

The bodies move with kinematic *frames*: frame 0 is the reach carriage (the
ground of the thesis, here moving with the prescribed base motion x(t), z(t),
pitch(t) about the base reference point), every other frame is the child of
one joint.  A frame f hangs from its parent p at a joint whose pivot slides
along the parent by ``s_p`` and whose child slides along itself by ``s_c``
(thesis section 3.1, Figure 3.4, Table 4.6: a stage's pivot rides x_m/2 up
its parent while the stage rises another x_m/2; the free-lift piston slides
by -x_f; the fork carriage by its free slide).  Each slide is a factor times a
*slide source*: row 0 none, row 1 the main motion (the pivot stroke x_m/2),
row 2 the free-lift motion x_f, rows 6.. the free slide coordinates
(rows 3-5 hold the base motion).
Prismatic directions are the local z axes, so they turn with their guide.  A
point with initial global coordinates p0 on frame f is at::

    r = o_f + R(phi_f) (p0 - loc_f),   R(phi) (x, z) = (c x + s z, -s x + c z)

Velocities and accelerations are propagated from the base outwards with the
moving-pivot terms kept (``2 w S R e_z s_dot`` Coriolis and ``R e_z s_ddot``
terms of the prescribed slides) and the base's own acceleration, angular
velocity and angular acceleration, so the base motion enters exactly.  The
equations of motion are the projected Newton-Euler equations (Kane's form)::

    M(q, t) q_ddot = sum_b J_b^T (m_b g - m_b a_b^bias) - I_b w_b^T alpha_b^bias + Q

with Q the joint torques (BISTOP, section 4.4), chain forces (eq. 3.5 in the
SimXpert form of section 4.3) and the pull force.  Array sizes come from the
model (``km``): the counts of angles, free slides, coordinates and frames are
plain integers read at run time, so every mast (any frame tree) shares one
compiled kernel, which numba caches.  (Until issue 12 they were the lengths of
tuples whose types carried them as compile-time constants: each topology
compiled its own kernels, ~40 s each on a 2-core machine, and the fully
unrolled loops made the BDF's evaluation ~1.5x slower, the Rosenbrock's ~5 %.)
The hot functions are inlined (numba IR) into :func:`assemble`, which is
compiled once and called by the statics, the outputs and the checks; the
right-hand side :func:`state_derivative` has its own inlined copy
(:func:`assemble_inlined`): numba passes the model and workspace tuples into a
call field by field, and saving that makes the integration ~9 % faster for
one more compiled copy (~15 s on 2 cores, once for every mast).  Inlining it
into every caller would compile four more copies for no gain where it matters.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numba as nb
import numpy as np

from mastsway.physics.adams import bistop_scalar, step5_rates
from mastsway.physics.profiles import profile_eval

# rows of the motion array ``slides`` ([value, rate, accel] each): slide sources none, main
# motion (pivot stroke x_m/2), free-lift motion x_f, then the base x, z (m) and pitch (rad),
# then the free slide coordinates
SRC_NONE, SRC_MAIN, SRC_FREE_LIFT, ROW_BASE_X, ROW_BASE_Z, ROW_BASE_PITCH, SRC_FREE0 = 0, 1, 2, 3, 4, 5, 6
# motion profiles (kernel tables): main, free lift, base x, base z, base pitch
MOT_MAIN, MOT_FREE_LIFT, MOT_BASE_X, MOT_BASE_Z, MOT_BASE_PITCH = 0, 1, 2, 3, 4
# torsion clearance modes
TQ_FIXED, TQ_OVERLAP = 0, 1

KernelModel = namedtuple("KernelModel", [
    "n_rot", "n_free", "ndof", "n_frames",                           # counts (runtime values)
    "f_parent", "f_loc", "f_rot",                                    # frames
    "f_psrc", "f_pfac", "f_csrc", "f_cfac",                          # frame slides
    "b_frame", "b_mass", "b_cm", "b_inertia",                        # bodies
    "gravity",                                                       # (2,) m/s^2
    "p_frame", "p_xyz",                                              # points
    "s_a", "s_b", "s_chain", "ch_ea", "ch_l0",                       # chains
    "tq_mode", "tq_theta_c", "tq_dmax", "tq_src", "tq_fac", "tq_cfac", "tq_chi",  # torsion per joint
    "tq_exp", "alpha",
    "pr_off", "pr_breaks", "pr_coef", "pr_step5",                    # motion profiles
    "pull_point", "pull_dir", "pull_mag", "pull_prof",               # pull
    "sw_pull", "sw_main", "sw_free_lift", "sw_base", "sw_chain0",    # switch layout (locks first)
    "seg_lo", "seg_hi",   # s: the integration segment, whose ends see its own pieces (NaN: none)
    "base_moves",         # bool: some base profile is not identically zero (else rows 3-5 stay zero)
])


@nb.njit(cache=True, inline="always", _nrt=False)
def _rot(cs, f, x, z):
    """R(phi_f) (x, z) with cs[f] = (cos phi_f, sin phi_f)."""
    c = cs[f, 0]
    s = cs[f, 1]
    return c * x + s * z, -s * x + c * z


def frame_arrays(km):
    """Work arrays for :func:`propagate`: o, phi, cs, v, w, a, al."""
    nf = km.n_frames
    return (np.empty((nf, 2)), np.empty(nf), np.empty((nf, 2)), np.empty((nf, 2)),
            np.empty(nf), np.empty((nf, 2)), np.empty(nf))


@nb.njit(cache=True, inline="always", _nrt=False)
def motion_values_into(t, km, sw, out):
    """Prescribed motions at time t into out (6 + n_free, 3): rows of [value, rate, accel].

    Row SRC_MAIN: the main motion (the stage pivots' stroke x_m/2 along their
    parents, m); row SRC_FREE_LIFT: the free-lift stroke x_f (m); rows
    ROW_BASE_X, ROW_BASE_Z, ROW_BASE_PITCH: the reach carriage's motion (m, m,
    rad).  A deactivated (or frozen) motion holds its value with zero rates.
    Rows of free slides are filled by :func:`propagate`.
    """
    out[:, :] = 0.0
    _motion_row(t, km, MOT_MAIN, sw[km.sw_main] > 0.5, out[SRC_MAIN])
    _motion_row(t, km, MOT_FREE_LIFT, sw[km.sw_free_lift] > 0.5, out[SRC_FREE_LIFT])
    if not km.base_moves:               # a grounded reach carriage: rows stay zero
        return
    on = sw[km.sw_base] > 0.5
    _motion_row(t, km, MOT_BASE_X, on, out[ROW_BASE_X])
    _motion_row(t, km, MOT_BASE_Z, on, out[ROW_BASE_Z])
    _motion_row(t, km, MOT_BASE_PITCH, on, out[ROW_BASE_PITCH])


@nb.njit(cache=True, inline="always", _nrt=False)
def _motion_row(t, km, m, on, row):
    st = km.pr_step5
    if st[m, 0] == 1.0:                 # one Adams STEP5: its own formula, no table look-up
        row[0], row[1], row[2] = step5_rates(t, st[m, 1], st[m, 2], st[m, 3], st[m, 4])
        if not on:
            row[1] = 0.0
            row[2] = 0.0
        return
    tp = t
    if km.seg_lo == km.seg_lo:          # inside a segment [lo, hi]: its ends take the inner pieces
        eps = 1e-9 * (km.seg_hi - km.seg_lo)
        tp = min(max(t, km.seg_lo + eps), km.seg_hi - eps)
    profile_eval(km.pr_breaks, km.pr_coef, km.pr_step5[m], km.pr_off[m], km.pr_off[m + 1], t, row, tp)
    if not on:
        row[1] = 0.0
        row[2] = 0.0


@nb.njit(cache=True)
def motion_values(t, km, sw):
    """:func:`motion_values_into` into a new (6 + n_free, 3) array."""
    out = np.empty((SRC_FREE0 + km.n_free, 3))
    motion_values_into(t, km, sw, out)
    return out


@nb.njit(cache=True, inline="always", _nrt=False)
def propagate(q, qd, qdd, slides, km, o, phi, cs, v, w, a, al):
    """Frame poses, velocities and accelerations, base outwards.

    q, qd, qdd: (ndof,) coordinates and their rates; slides: motion rows of
    :func:`motion_values_into` (the free-slide rows are overwritten from q).
    Fills o (nf,2) m, phi (nf,) rad, cs (nf,2) their cos and sin, v (nf,2) m/s,
    w (nf,) rad/s, a (nf,2) m/s^2, al (nf,) rad/s^2 for the frame reference points.
    """
    f_loc, f_parent, f_rot = km.f_loc, km.f_parent, km.f_rot
    f_psrc, f_pfac, f_csrc, f_cfac = km.f_psrc, km.f_pfac, km.f_csrc, km.f_cfac
    n_rot = km.n_rot
    for k in range(km.n_free):
        slides[SRC_FREE0 + k, 0] = q[n_rot + k]
        slides[SRC_FREE0 + k, 1] = qd[n_rot + k]
        slides[SRC_FREE0 + k, 2] = qdd[n_rot + k]
    # frame 0: the reach carriage, moved by the base motion about its reference point
    o[0, 0] = f_loc[0, 0] + slides[ROW_BASE_X, 0]
    o[0, 1] = f_loc[0, 1] + slides[ROW_BASE_Z, 0]
    phi[0] = slides[ROW_BASE_PITCH, 0]
    cs[0, 0] = math.cos(phi[0])
    cs[0, 1] = math.sin(phi[0])
    v[0, 0] = slides[ROW_BASE_X, 1]
    v[0, 1] = slides[ROW_BASE_Z, 1]
    w[0] = slides[ROW_BASE_PITCH, 1]
    a[0, 0] = slides[ROW_BASE_X, 2]
    a[0, 1] = slides[ROW_BASE_Z, 2]
    al[0] = slides[ROW_BASE_PITCH, 2]
    for f in range(1, km.n_frames):
        p = f_parent[f]
        k = f_rot[f]
        th, thd, thdd = (q[k], qd[k], qdd[k]) if k >= 0 else (0.0, 0.0, 0.0)
        phi[f] = phi[p] + th
        cs[f, 0] = math.cos(phi[f])
        cs[f, 1] = math.sin(phi[f])
        w[f] = w[p] + thd
        al[f] = al[p] + thdd
        sp, spd, spdd = _slide(slides, f_psrc[f], f_pfac[f])
        sc, scd, scdd = _slide(slides, f_csrc[f], f_cfac[f])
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


@nb.njit(cache=True, inline="always", _nrt=False)
def _slide(slides, src, fac):
    """(value, rate, accel) of a frame slide: fac times its source row (0 for SRC_NONE)."""
    if src == SRC_NONE:
        return 0.0, 0.0, 0.0
    return fac * slides[src, 0], fac * slides[src, 1], fac * slides[src, 2]


@nb.njit(cache=True, inline="always", _nrt=False)
def point_offset(km, f, x0, z0, cs):
    """Global offset (x, z) from frame f's reference to the material point (x0, z0)."""
    return _rot(cs, f, x0 - km.f_loc[f, 0], z0 - km.f_loc[f, 1])


@nb.njit(cache=True, inline="always", _nrt=False)
def frame_jacobians(o, cs, slides, km, jv, jw):
    """Partial velocities of the frame references, jv (ndof, nf, 2) and jw (ndof, nf).

    From the current poses (o, cs and the slides as updated by
    :func:`propagate`): a rotation dof of frame g turns every frame f at or
    beyond g about g's pivot, ``d o_f / d theta = S (o_f - pivot_g)``; a free
    slide of frame g moves them along the parent's (or g's own) axis.
    Prescribed motions have no partials.
    """
    f_loc, f_parent, f_rot = km.f_loc, km.f_parent, km.f_rot
    f_psrc, f_pfac, f_csrc, f_cfac = km.f_psrc, km.f_pfac, km.f_csrc, km.f_cfac
    n_rot = km.n_rot
    jv[:, :, :] = 0.0
    jw[:, :] = 0.0
    for f in range(1, km.n_frames):
        g = f
        while g > 0:
            p = f_parent[g]
            sp = f_pfac[g] * slides[f_psrc[g], 0] if f_psrc[g] != SRC_NONE else 0.0
            dpx, dpz = _rot(cs, p, f_loc[g, 0] - f_loc[p, 0], f_loc[g, 1] - f_loc[p, 1] + sp)
            k = f_rot[g]
            if k >= 0:
                rx = o[f, 0] - (o[p, 0] + dpx)
                rz = o[f, 1] - (o[p, 1] + dpz)
                jv[k, f, 0] = rz
                jv[k, f, 1] = -rx
                jw[k, f] = 1.0
            if f_psrc[g] >= SRC_FREE0:
                kk = n_rot + f_psrc[g] - SRC_FREE0
                jv[kk, f, 0] += f_pfac[g] * cs[p, 1]
                jv[kk, f, 1] += f_pfac[g] * cs[p, 0]
            if f_csrc[g] >= SRC_FREE0:
                kk = n_rot + f_csrc[g] - SRC_FREE0
                jv[kk, f, 0] += f_cfac[g] * cs[g, 1]
                jv[kk, f, 1] += f_cfac[g] * cs[g, 0]
            g = p


@nb.njit(cache=True)
def frame_jacobians_by_propagation(q, slides, km, jv, jw):
    """The same partial velocities from unit-rate velocity propagation (a check)."""
    nf = km.n_frames
    o = np.empty((nf, 2))
    phi = np.empty(nf)
    cs = np.empty((nf, 2))
    a = np.empty((nf, 2))
    al = np.empty(nf)
    zero = np.zeros(km.ndof)
    unit = np.zeros(km.ndof)
    sl = slides.copy()
    sl[1:SRC_FREE0, 1] = 0.0            # prescribed motions at rest
    for k in range(km.ndof):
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
    nf = km.n_frames
    n = km.ndof
    return Workspace(np.zeros((SRC_FREE0 + km.n_free, 3)), np.empty((nf, 2)), np.empty(nf),
                     np.empty((nf, 2)), np.empty((nf, 2)), np.empty(nf), np.empty((nf, 2)), np.empty(nf),
                     np.zeros(n), np.empty((n, nf, 2)), np.empty((n, nf)),
                     np.empty((n, 2)), np.empty(km.n_rot), np.empty(km.n_rot), np.empty((n_pts, 2)),
                     np.empty(n_ch), np.empty(n_ch), np.empty((n, n)), np.empty(n),
                     np.empty((n, n)), np.empty(n), np.empty(n), np.empty(n),
                     np.empty(n, dtype=np.int64))


@nb.njit(cache=True, inline="always", _nrt=False)
def theta_c_into(km, slides, out):
    """Clearance angle of every revolute joint into out (n_rot,), rad (eq. 3.2, 3.4).

    Roller joints (TQ_OVERLAP): theta_c = atan(alpha / d) with the roller
    overlap d = d_max - fac * stroke, the stroke read from the joint's slide
    source (the thesis' stages: d = d_max - x_m, which with h = 2 x_m + h_f is
    eq. 3.4's d_min + (h_max - h)/2 for h > h_f and d_max while retracted).
    Other joints: their fixed theta_c.
    """
    for j in range(km.n_rot):
        if km.tq_mode[j] == TQ_OVERLAP:
            out[j] = math.atan(km.alpha / (km.tq_dmax[j] - km.tq_fac[j] * slides[km.tq_src[j], 0]))
        else:
            out[j] = km.tq_theta_c[j]


@nb.njit(cache=True)
def theta_c(km, slides):
    """:func:`theta_c_into` into a new (n_rot,) array."""
    out = np.empty(km.n_rot)
    theta_c_into(km, slides, out)
    return out


@nb.njit(cache=True, inline="always", _nrt=False)
def joint_torques_into(q, qd, km, par, tc, tau):
    """BISTOP torsion torques on the revolute joints into tau (n_rot,), N m (section 4.4).

    tc: clearance angles (rad); par = [kappa_1..R (N m/rad), c_1..R (N m s/rad)];
    a joint with its damping switched off (tq_cfac 0) is a spring only.
    """
    n = km.n_rot
    for j in range(n):
        tau[j] = bistop_scalar(q[j], qd[j], -tc[j], tc[j], par[j], km.tq_exp, km.tq_cfac[j] * par[n + j],
                               km.tq_chi[j])


@nb.njit(cache=True, inline="always", _nrt=False)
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
    """Global (x, z) of the points ``rows`` for every state in Y (n, 2 ndof): (n, len(rows), 2), m."""
    ws = make_workspace(km)
    ws.slides[:, :] = slides
    out = np.empty((Y.shape[0], rows.shape[0], 2))
    for i in range(Y.shape[0]):
        propagate(Y[i, :km.ndof], ws.zero, ws.zero, ws.slides, km, ws.o, ws.phi, ws.cs, ws.v, ws.w, ws.a, ws.al)
        points_into(km, ws.o, ws.cs, ws.pos)
        for r in range(rows.shape[0]):
            out[i, r, 0] = ws.pos[rows[r], 0]
            out[i, r, 1] = ws.pos[rows[r], 1]
    return out


@nb.njit(cache=True)
def output_series(time, states, switches, km, par):
    """Post-processing of a run, per sample i of states (n, 2 ndof) at time[i] with switches[i]:
    point positions (n, n_points, 2) m, joint torques (n, n_rot) N m, chain tensions
    (n, n_chains) N, frame reference positions (n, nf, 2) m and angles (n, nf) rad
    (frame 0 is the reach carriage)."""
    n = time.shape[0]
    nd = km.ndof
    nf = km.n_frames
    ws = make_workspace(km)
    pos = np.empty((n, km.p_frame.shape[0], 2))
    torques = np.empty((n, km.n_rot))
    tensions = np.empty((n, km.ch_ea.shape[0]))
    origins = np.empty((n, nf, 2))
    angles = np.empty((n, nf))
    for i in range(n):
        q = states[i, :nd]
        qd = states[i, nd:]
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


@nb.njit(cache=True, inline="always", _nrt=False)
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


@nb.njit(cache=True, inline="always", _nrt=False)
def chain_tensions_into(lengths, km, sw, t):
    """Chain tension into t, N: EA * max(0, 1 - L0 / max(1 mm, L)) (section 4.3)."""
    ch_ea, ch_l0 = km.ch_ea, km.ch_l0
    for c in range(lengths.shape[0]):
        ratio = 1.0 - ch_l0[c] / max(1e-3, lengths[c])
        t[c] = ch_ea[c] * ratio if (ratio > 0.0 and sw[km.sw_chain0 + c] > 0.5) else 0.0


@nb.njit(cache=True, inline="always", _nrt=False)
def pull_force(t, km, sw):
    """Pull force magnitude at time t, N (STEP5 profile, section 4.6)."""
    if sw[km.sw_pull] < 0.5:
        return 0.0
    v, _, _ = step5_rates(t, km.pull_prof[0], 0.0, km.pull_prof[1], 1.0)
    return km.pull_mag * v


def _assemble(t, q, qd, km, par, sw, ws):
    """Mass matrix ws.M (ndof, ndof) and right-hand side ws.rhs (ndof,) at (t, q, qd).

    Compiled twice (see the module docstring): :func:`assemble`, one copy called by
    the statics, the outputs and the checks, and :func:`assemble_inlined`, inlined
    into the right-hand side.  Arrays are taken out of the tuples once: every
    attribute access inside a loop would cost numba a reference-count round trip.
    """
    o, cs, w, a, al, jv, jw, jb = ws.o, ws.cs, ws.w, ws.a, ws.al, ws.jv, ws.jw, ws.jb
    M, rhs, pos, slides, tension = ws.M, ws.rhs, ws.pos, ws.slides, ws.tension
    b_frame, b_mass, b_cm, b_inertia = km.b_frame, km.b_mass, km.b_cm, km.b_inertia
    p_frame, p_xyz, s_a, s_b, s_chain = km.p_frame, km.p_xyz, km.s_a, km.s_b, km.s_chain
    gx, gz = km.gravity[0], km.gravity[1]
    nd = km.ndof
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
        for k in range(nd):
            jb[k, 0] = jv[k, f, 0] + jw[k, f] * dz
            jb[k, 1] = jv[k, f, 1] - jw[k, f] * dx
        for k in range(nd):
            rhs[k] += jb[k, 0] * fx + jb[k, 1] * fz - inertia * jw[k, f] * al[f]
            for l in range(k, nd):
                M[k, l] += m * (jb[k, 0] * jb[l, 0] + jb[k, 1] * jb[l, 1]) + inertia * jw[k, f] * jw[l, f]
    for k in range(nd):
        for l in range(k):
            M[k, l] = M[l, k]
    # joint torsion elements act on the relative angles directly
    tau = ws.tau
    theta_c_into(km, slides, ws.tc)
    joint_torques_into(q, qd, km, par, ws.tc, tau)
    for j in range(km.n_rot):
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


#: :func:`_assemble` compiled once, called by every caller but the right-hand side
assemble = nb.njit(cache=True, _nrt=False)(_assemble)
#: :func:`_assemble` inlined (numba IR) into :func:`state_derivative` (module docstring)
assemble_inlined = nb.njit(cache=True, inline="always", _nrt=False)(_assemble)


@nb.njit(cache=True)
def mass_and_forces(t, q, qd, km, par, sw, M, rhs):
    """Fill the mass matrix M (ndof, ndof) and right-hand side rhs (ndof,) at (t, q, qd)."""
    ws = make_workspace(km)
    assemble(t, q, qd, km, par, sw, ws)
    M[:, :] = ws.M
    rhs[:] = ws.rhs


@nb.njit(cache=True, inline="always", _nrt=False)
def _add_point_force(p_frame, i, fx, fz, pos, o, jv, jw, rhs):
    f = p_frame[i]
    dx = pos[i, 0] - o[f, 0]
    dz = pos[i, 1] - o[f, 1]
    for k in range(rhs.shape[0]):
        rhs[k] += fx * (jv[k, f, 0] + jw[k, f] * dz) + fz * (jv[k, f, 1] - jw[k, f] * dx)


@nb.njit(cache=True)
def free_mask(km, sw):
    """Which coordinates move: the angles unless locked, and every free slide."""
    free = np.ones(km.ndof, dtype=np.bool_)
    for j in range(km.n_rot):
        free[j] = sw[j] < 0.5
    return free


@nb.njit(cache=True, inline="always", _nrt=False)
def _free_indices(km, sw, idx):
    """Fill idx with the free coordinates (angles unless locked, then the slides); return their count."""
    n = 0
    for j in range(km.n_rot):
        if sw[j] < 0.5:
            idx[n] = j
            n += 1
    for k in range(km.n_rot, km.ndof):
        idx[n] = k
        n += 1
    return n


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


@nb.njit(cache=True, inline="always", _nrt=False)
def accelerations_into(km, sw, ws):
    """q_ddot into ws.qdd from M q_ddot = rhs on the free coordinates (locked ones 0), with
    ws.M and ws.rhs assembled."""
    M, rhs, Mf, bf, idx, qdd = ws.M, ws.rhs, ws.Mf, ws.bf, ws.idx, ws.qdd
    n = _free_indices(km, sw, idx)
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
    nd = km.ndof
    for k in range(nd):
        qd[k] = y[nd + k]
    for j in range(km.n_rot):
        if sw[j] > 0.5:
            qd[j] = 0.0
    assemble_inlined(t, y[:nd], qd, km, par, sw, ws)
    accelerations_into(km, sw, ws)
    for k in range(nd):
        out[k] = qd[k]
        out[nd + k] = qdd[k]


@nb.njit(cache=True)
def frozen(km, sw):
    """A copy of the switches with every prescribed motion frozen (value kept, rates zero)."""
    out = sw.copy()
    out[km.sw_main] = 0.0
    out[km.sw_free_lift] = 0.0
    out[km.sw_base] = 0.0
    return out


@nb.njit(cache=True)
def static_residual(t, q, km, par, sw):
    """Generalised force at rest (qd = 0, motions frozen at time t), N or N m."""
    ws = make_workspace(km)
    assemble(t, q, ws.zero, km, par, frozen(km, sw), ws)
    return ws.rhs.copy()


@nb.njit(cache=True)
def _body_kinematics(ws, km, b):
    """Offset (dx, dz) of body b's centre from its frame reference, m, with ws filled by propagate."""
    return point_offset(km, km.b_frame[b], km.b_cm[b, 0], km.b_cm[b, 1], ws.cs)


@nb.njit(cache=True)
def energy(t, y, km, par, sw):
    """Total mechanical energy, J: kinetic (absolute velocities) + gravity + chains + torsion springs.

    Conserved when damping is off, the pull is inactive and nothing is
    prescribed to move; with a moving base its rate equals the power of
    :func:`base_reaction`.  Chain energy integrates eq. 3.5's SimXpert form:
    EA (L - L0 - L0 ln(L / L0)) for L > L0.
    """
    b_frame, b_mass, b_inertia, ch_ea, ch_l0, gravity = km.b_frame, km.b_mass, km.b_inertia, km.ch_ea, km.ch_l0, km.gravity
    nd = km.ndof
    q = y[:nd]
    qd = y[nd:]
    ws = make_workspace(km)
    assemble(t, q, qd, km, par, sw, ws)
    kinetic = 0.0
    potential = 0.0
    for b in range(b_frame.shape[0]):
        f = b_frame[b]
        dx, dz = _body_kinematics(ws, km, b)
        vx = ws.v[f, 0] + ws.w[f] * dz
        vz = ws.v[f, 1] - ws.w[f] * dx
        kinetic += 0.5 * b_mass[b] * (vx * vx + vz * vz) + 0.5 * b_inertia[b] * ws.w[f] * ws.w[f]
        potential -= b_mass[b] * (gravity[0] * (ws.o[f, 0] + dx) + gravity[1] * (ws.o[f, 1] + dz))
    for c in range(ws.lengths.shape[0]):
        ln, l0 = ws.lengths[c], ch_l0[c]
        if ln > l0 and sw[km.sw_chain0 + c] > 0.5:
            potential += ch_ea[c] * (ln - l0 - l0 * math.log(ln / l0))
    for j in range(km.n_rot):
        pen = abs(q[j]) - ws.tc[j]
        if pen > 0.0:
            potential += par[j] * pen ** (km.tq_exp + 1.0) / (km.tq_exp + 1.0)
    return kinetic + potential


@nb.njit(cache=True)
def base_reaction(t, y, km, par, sw):
    """Force (Fx, Fz) N and moment My N m the reach carriage exerts on the mast.

    Newton-Euler for the whole mast: F = sum_b m_b (a_b - g) - F_pull, and about
    the base reference point o_0 (moment conjugate to the pitch angle, so
    ``M = r_z F_x - r_x F_z``) M = sum_b [r_b x m_b (a_b - g)] + I_b alpha_b - M_pull.
    The power the base feeds in is ``F . v_0 + M pitch_rate``.
    """
    nd = km.ndof
    ws = make_workspace(km)
    qd = y[nd:].copy()
    for j in range(km.n_rot):
        if sw[j] > 0.5:
            qd[j] = 0.0
    assemble(t, y[:nd], qd, km, par, sw, ws)
    accelerations_into(km, sw, ws)
    propagate(y[:nd], qd, ws.qdd, ws.slides, km, ws.o, ws.phi, ws.cs, ws.v, ws.w, ws.a, ws.al)
    points_into(km, ws.o, ws.cs, ws.pos)
    gx, gz = km.gravity[0], km.gravity[1]
    fx_t = 0.0
    fz_t = 0.0
    m_t = 0.0
    for b in range(km.b_frame.shape[0]):
        f = km.b_frame[b]
        dx, dz = _body_kinematics(ws, km, b)
        ax = ws.a[f, 0] + ws.al[f] * dz - ws.w[f] * ws.w[f] * dx - gx
        az = ws.a[f, 1] - ws.al[f] * dx - ws.w[f] * ws.w[f] * dz - gz
        m = km.b_mass[b]
        rx = ws.o[f, 0] + dx - ws.o[0, 0]
        rz = ws.o[f, 1] + dz - ws.o[0, 1]
        fx_t += m * ax
        fz_t += m * az
        m_t += rz * m * ax - rx * m * az + km.b_inertia[b] * ws.al[f]
    fp = pull_force(t, km, sw)
    if fp != 0.0:
        px, pz = fp * km.pull_dir[0], fp * km.pull_dir[1]
        rx = ws.pos[km.pull_point, 0] - ws.o[0, 0]
        rz = ws.pos[km.pull_point, 1] - ws.o[0, 1]
        fx_t -= px
        fz_t -= pz
        m_t -= rz * px - rx * pz
    return fx_t, fz_t, m_t


@nb.njit(cache=True, _nrt=False)
def state_derivative_args(t, y, args, out):
    """:func:`state_derivative` with (km, par, sw, workspace) packed for the integrator."""
    state_derivative(t, y, args[0], args[1], args[2], args[3], out)
