"""Statics and the pass of a track on two-layer supports: rail pad, sleeper mass, and a ballast
that only pushes (docs/theory.md, "Two-layer supports"; parameters in :mod:`railvti.sleeper`).

Per sleeper ``i`` the rail deflection ``w_i`` and the sleeper deflection ``y_i`` (both positive
down). The pad (``k_p``, ``c_p``) joins them and is always connected; the sleeper (``m_s``,
weight ``m_s g``) rests on the layer below (``k_b``, ``c_b``, height ``h``), compressed by
``delta = y + h``. Its force on the sleeper (positive up) is ``R_b = k_b delta + c_b delta'``
for linear supports and, for tensionless ones, that value while ``delta > 0`` and it is positive,
else 0: the gap opens between sleeper and ballast, the sleeper's weight then hangs on the rail.

**Statics** (:func:`static_solution`). The sleeper is in equilibrium at every node, so the two
layers act on the rail like one support (:func:`railvti.sleeper.static_equivalent`), and the
tensionless statics are the exact active-set solution of :func:`railvti.supports.solve_static`.

**Pass** (:func:`two_layer_pass`, dispatched from :func:`railvti.simulate_pass` for a track with
``two_layer``). Average-acceleration Newmark makes a step's sleeper velocity and acceleration
affine in its displacement, so within a step each sleeper's equation involves only its own
``y_i`` and the rail's ``w_i``, and it is eliminated node by node: with ``K_p = k_p + a_1 c_p``,
``K_b = k_b + a_1 c_b`` (0 when the ballast is free) and ``D = a_0 m_s + K_p + K_b``, the sleeper
is ``y = (K_p w + g) / D`` and the rail node sees the stiffness ``K_p (D - K_p) / D`` and a load
from the sleeper's history ``g``. A *resting* sleeper (on the ballast surface, ``delta = 0``,
its force between 0 and the damper's jump at touchdown; the maximal monotone closure of the law,
as for the single layer in :mod:`railvti.window`) is held at ``y = -h`` and the rail node sees
``K_p``. The rail stays block tridiagonal, solved in the moving window as the single-layer
kernels do; every step is solved with the ballast states of the previous one, the states are
checked against the solution, and the step is re-solved with the changed states until none
changes (the primal-dual active-set method). A hanging sleeper carries no ballast force until
the rail pushes it down onto the ballast. With tensionless ballast the default window's ends
follow the rail's response at them (:class:`AdaptiveWindow`): where sleepers hang, the rail spans
them and the load reaches further.

References
----------
.. [1] W. Zhai, K. Wang, J. Lin, "Modelling and experiment of railway ballast vibrations",
   J. Sound Vib. 270 (2004) 673-683, doi:10.1016/S0022-460X(03)00186-X (the layered support).
.. [2] M. Hintermüller, K. Ito, K. Kunisch, "The primal-dual active set strategy as a semismooth
   Newton method", SIAM J. Optim. 13 (2002) 865-888, doi:10.1137/S1052623401383558.
.. [3] docs/theory.md, "Two-layer supports".
"""
from __future__ import annotations

import numba as nb
import numpy as np
from scipy.linalg import solveh_banded

from .banded import FAST, twisted_factor, twisted_solve, twisted_update
from .contact import hertz_coefficient, solve_condensed
from .integrator import (NEWMARK_BETA, NEWMARK_GAMMA, PassResult, _irregularity, _newmark_vehicle,
                         axle_span, default_window as _single_layer_window, node_blocks)
from .sleeper import G, static_equivalent
from .supports import solve_static
from .track import (STATIC_PADDING, Track, assemble_rail_band, element_stiffness, hermite, padded,
                    padding_nodes, self_weight_load, static_supports,
                    unloaded_state)
from .vehicle import _static_wheel_loads
from .window import (FREE, CONTACT, RESTING, MAX_ACTIVE_SET, _contact_gauss_seidel, _nearest_axle_peaks,
                     _predictor_update, _unit_load_response, _window_load, newmark_constants, shift)

__all__ = ["static_solution", "two_layer_window", "two_layer_pass", "AdaptiveWindow"]


def _sleeper_deflection(kp, kb, ms, h, w, tensionless):
    """Static sleeper deflection [m] under rail deflection ``w``: ``y = (k_p w + m g - k_b h) /
    (k_p + k_b)`` on the ballast, ``w + m g / k_p`` hanging (tensionless and ``y + h <= 0``)."""
    y = (kp * w + ms * G - kb * h) / (kp + kb)
    if tensionless:
        y = np.where(w + h + ms * G / kp > 0.0, y, w + ms * G / kp)
    return y


def static_solution(track: Track, loads=(), positions=()):
    """Exact static state of a two-layer track under point loads, gravity and gaps.

    Solves the rail on the single support that the two layers are statically
    (:func:`railvti.sleeper.static_equivalent`: series stiffness ``k_s``, height
    ``h + m_s g / k_p``, the sleeper's weight on the rail), for tensionless ballast exactly by
    the active-set method of :func:`railvti.supports.solve_static`, on the track padded by
    :data:`railvti.track.STATIC_PADDING` either side.

    Parameters
    ----------
    track : Track
        With ``two_layer``.
    loads : sequence of float
        Point loads [N], positive down.
    positions : sequence of float
        Their positions [m] (0 at the first sleeper), within the section.

    Returns
    -------
    dict
        Per section sleeper: ``rail`` and ``sleeper`` deflection [m] (positive down),
        ``ballast_force`` [N] (the force under the sleeper, >= 0 for tensionless ballast) and
        ``pad_force`` [N] (the rail seat load, positive in compression).

    References
    ----------
    .. [1] docs/theory.md, "Two-layer supports".
    """
    if track.two_layer is None:
        raise ValueError("static_solution: the track has no two_layer (rail pad and sleeper) parameters")
    loads = np.atleast_1d(np.asarray(loads, float))
    positions = np.atleast_1d(np.asarray(positions, float))
    if loads.shape != positions.shape:
        raise ValueError(f"loads {loads.shape} and positions {positions.shape}: one position per load")
    if positions.size and (positions.min() < 0 or positions.max() > track.length):
        raise ValueError(f"positions {positions.min():.3g}..{positions.max():.3g} m: must be within the "
                         f"section, 0..{track.length:.3g} m")
    l, rail = track.spacing, track.rail
    npad = padding_nodes(STATIC_PADDING, l)
    ks, hs, weight = static_supports(track, npad, npad)
    n = ks.size
    f = self_weight_load(n, rail, l)
    f[0::2] += weight
    for P, x in zip(loads, positions):
        s = x / l + npad
        e = min(int(np.floor(s)), n - 2)
        f[2 * e:2 * e + 4] += P * hermite(s - e, l)
    Kr = assemble_rail_band(element_stiffness(rail.EI, l), n)
    if track.tensionless:
        a0 = unloaded_state(ks, hs, rail, l, supports="linear", node_load=weight)
        a = solve_static(Kr, ks, hs, np.zeros(n), f, a0)[0]
        phi = a[0::2] + hs
        rb = ks * np.maximum(phi, 0.0)
    else:
        K = Kr.copy()
        K[0, 0::2] += ks
        fl = f.copy()
        fl[0::2] -= ks * hs
        a = solveh_banded(K, fl, lower=True)
        rb = ks * (a[0::2] + hs)
    sec = slice(npad, npad + track.n_sleepers)
    kp, _, ms = track.two_layer.arrays(track.n_sleepers)
    w = a[0::2][sec]
    y = _sleeper_deflection(kp, track.stiffness, ms, track.height, w, track.tensionless)
    return dict(rail=w, sleeper=y, ballast_force=rb[sec], pad_force=rb[sec] - ms * G)


#: Tolerance of the tensionless default window's ends (:class:`AdaptiveWindow`), a fraction of
#: the rail's deflection under the wheels: the static reach criterion of tensionless single-layer
#: supports (:func:`railvti.integrator.default_window`), applied to the pass's own response.
#: Measured against the whole track on the example section (docs/theory.md, "Two-layer
#: supports"): at 2e-4 the peak forces are 8.9e-5 of the wheel load off (the default window's
#: bound: 1e-4), at 3e-4 the contact force 4.2e-4 (bound: 3e-4); at 1e-4, 1.5e-5 and 1.6e-4.
WINDOW_TOL = 1e-4


class AdaptiveWindow(int):
    """The default moving window of a tensionless two-layer track (:func:`two_layer_window`).

    An ``int``, the least half-window [sleepers] (the linear one), whose ends follow the rail's
    response at them: the next node joins ahead while the last node of the window deflects (or
    rotates, times the sleeper spacing) by more than ``tol`` times the rail's deflection under
    the wheels, and the first node leaves behind once it and its neighbour are below that, and
    the window holds more nodes behind the last axle than ahead of the first (the reach found
    ahead is where the last axle is going; a node that left cannot return). A node joins at its
    unloaded state and leaves to it, as in the uniform window.
    """

    tol: float

    def __new__(cls, least, tol=WINDOW_TOL):
        obj = super().__new__(cls, int(least))
        obj.tol = float(tol)
        return obj


def two_layer_window(track: Track) -> int:
    """Default moving window [sleepers either side] of a two-layer track.

    Linear ballast: the single-layer window (:func:`railvti.integrator.default_window`) of the
    static series stiffness of pad and ballast. Tensionless ballast: an :class:`AdaptiveWindow`
    of at least that size, whose ends follow the rail's response during the pass (where sleepers
    hang, the rail spans them and the load reaches 10-45 sleepers). It needs no wheel load: the
    window's tolerances are relative to the pass's own deflection under the wheels.

    References
    ----------
    .. [1] docs/theory.md, "Moving window" and "Two-layer supports".
    """
    ks, hs, _ = static_equivalent(track.two_layer, track.stiffness, track.height)
    linear = _single_layer_window(Track(stiffness=ks, damping=track.damping, spacing=track.spacing,
                                        rail=track.rail))
    return AdaptiveWindow(linear) if track.tensionless else linear


def _window_bounds(window, n_nodes, nspan):
    """First and last node of the moving window while the leading axle is in the bay of each
    padded node: ``window`` sleepers either side of the axles' bays (behind the last, ahead of
    the first; for an :class:`AdaptiveWindow` the least window), the whole track for ``None``."""
    e = np.arange(n_nodes)
    if window is None:
        return np.zeros(n_nodes, np.int64), np.full(n_nodes, n_nodes - 1, np.int64)
    W = int(window)
    return np.maximum(e - nspan - W, 0).astype(np.int64), np.minimum(e + 1 + W, n_nodes - 1).astype(np.int64)


def two_layer_pass(track, vehicle, speed, dt, roughness, window, lead_in, lead_out, hist_idx):
    """One pass over a two-layer track (module notes); called by :func:`railvti.simulate_pass`.

    One vehicle (the 1/8 car or a car: one rigid-body block) in one moving window. Returns a
    :class:`~railvti.PassResult` whose ``peak_sleeper_force`` is the peak force under each
    sleeper (the ballast force, rail and sleeper weight included: what drives settlement), with
    ``peak_pad_force`` the peak rail seat load and ``peak_sleeper_displacement`` the largest
    sleeper deflection [m] (positive down).

    References
    ----------
    .. [1] docs/theory.md, "Two-layer supports".
    """
    l, rail = track.spacing, track.rail
    blocks = vehicle.blocks()
    if len(blocks) != 1:
        raise ValueError("two-layer supports: one vehicle of one block per pass (the 1/8 car or a car); "
                         "trains are not supported yet")
    M, Cv, Kv, Fv, wdofs, offs, radii = blocks[0]
    offsets = np.asarray(offs, float)
    nax = offsets.size
    span = axle_span(vehicle)
    W = int(window) if window is not None else 0
    extra = W + padding_nodes(10.0, l) + 2 + int(np.ceil(span / l))
    n_before = padding_nodes(lead_in, l) + extra
    n_after = padding_nodes(lead_out + span, l) + extra
    kb, cb, h = padded(track, n_before, n_after)
    n_nodes = kb.size
    edge = np.clip(np.arange(-n_before, track.n_sleepers + n_after), 0, track.n_sleepers - 1)
    kp, cp, ms = (a[edge] for a in track.two_layer.arrays(track.n_sleepers))
    ks, hs, weight = static_supports(track, n_before, n_after)
    tl = track.tensionless
    a0 = unloaded_state(ks, hs, rail, l, supports=track.supports, node_load=weight)
    y0 = _sleeper_deflection(kp, kb, ms, h, a0[0::2], tl)
    d = y0 + h
    rb0 = kb * np.maximum(d, 0.0) if tl else kb * d

    x_start = span - lead_in
    x_end = track.length + lead_out + span
    n_steps = int(np.floor((x_end - x_start) / (speed * dt) + 1e-9))
    x_lead = x_start + speed * dt * np.arange(n_steps + 1)
    rough = _irregularity(track, roughness, x_lead[:, None] - offsets[None, :])

    zc, Az, Av, Aa, inv = _newmark_vehicle(M, Cv, Kv, Fv, dt)
    wd = np.asarray(wdofs, np.int64)
    zu = np.ascontiguousarray(-inv[:, wd])
    P0 = _static_wheel_loads(M, Cv, Kv, Fv, wd)
    Gc = np.array([hertz_coefficient(r) for r in radii])

    # the window: from W nodes behind the last axle's bay to W ahead of the first axle's
    x_nodes0 = -n_before * l
    nspan = int(np.ceil(span / l - 1e-9))
    lo_n, hi_n = _window_bounds(window, n_nodes, nspan)
    tol_w = window.tol if isinstance(window, AdaptiveWindow) else 0.0
    e0 = int(np.floor((x_start - offsets[0] - x_nodes0) / l + 1e-12))
    start0, nw = int(lo_n[e0]), int(hi_n[e0] - lo_n[e0] + 1)
    # static start: track and vehicle in equilibrium, the window held at the unloaded state
    ab = assemble_rail_band(element_stiffness(rail.EI, l), n_nodes)[:, 2 * start0:2 * (start0 + nw)].copy()
    for dd in range(1, ab.shape[0]):
        ab[dd, 2 * nw - dd:] = 0.0
    f = np.zeros(2 * nw)
    sa = (x_start - offsets - x_nodes0) / l
    ea = np.floor(sa + 1e-12).astype(np.int64)
    for a in range(nax):
        f[2 * (ea[a] - start0):2 * (ea[a] - start0) + 4] += P0[a] * hermite(sa[a] - ea[a], l)
    win = slice(start0, start0 + nw)
    phi0 = a0[0::2][win] + hs[win]
    if tl:
        u = solve_static(ab, ks[win], phi0, ks[win] * np.maximum(phi0, 0.0), f)[0]
    else:
        ab[0, 0::2] += ks[win]
        u = solveh_banded(ab, f, lower=True)
    w_abs = a0[0::2][win] + u[0::2]
    v0 = _sleeper_deflection(kp[win], kb[win], ms[win], h[win], w_abs, tl) - y0[win]
    state0 = np.where(w_abs + hs[win] > 0.0, CONTACT, FREE).astype(np.int64) if tl else np.full(nw, CONTACT, np.int64)
    zw0 = np.array([hermite(sa[a] - ea[a], l) @ (a0[2 * ea[a]:2 * ea[a] + 4] + u[2 * (ea[a] - start0):2 * (ea[a] - start0) + 4])
                    for a in range(nax)]) - rough[0] + Gc * P0 ** (2.0 / 3.0)
    free = np.setdiff1d(np.arange(M.shape[0]), wd)
    z0 = np.zeros(M.shape[0])
    z0[wd] = zw0
    z0[free] = np.linalg.solve(Kv[np.ix_(free, free)], Fv[free] - Kv[np.ix_(free, wd)] @ zw0)

    a0c, a1c = 1.0 / (NEWMARK_BETA * dt * dt), NEWMARK_GAMMA / (NEWMARK_BETA * dt)
    hist_nodes = np.zeros(0, np.int64) if hist_idx is None else np.asarray(hist_idx, np.int64) + n_before
    P, zw, peak_ax, peak_pad, peak_y, hist, stats = _two_layer_kernel(
        (kb, cb, kp, cp, ms, d, rb0, a0, y0, tl, kp + a1c * cp, kb + a1c * cb, kb * d, rb0 - ms * G),
        node_blocks(rail, l, a0c, a1c),
        (l, x_nodes0, dt, speed, x_start, n_steps, lo_n, hi_n, start0, nw,
         n_nodes if tol_w > 0.0 else int(np.max(hi_n - lo_n)) + 1, tol_w),
        (u[0::2].copy(), u[1::2].copy(), v0, state0),
        (offsets, rough, Gc, P0),
        (z0, zc, Az, Av, Aa, zu, wd), hist_nodes)
    sec = slice(n_before, n_before + track.n_sleepers)
    single = nax == 1
    window = None if window is None else (int(stats[4]) if tol_w > 0.0 else int(window))
    return PassResult(
        time=dt * np.arange(n_steps + 1), position=x_lead, contact_force=P[:, 0].copy() if single else P,
        peak_sleeper_force=peak_ax[:, sec].max(axis=0), static_sleeper_force=rb0[sec].copy(),
        sleeper_positions=track.positions, wheel_displacement=zw[:, 0].copy() if single else zw,
        sleeper_force_history=hist if hist_idx is not None else None, history_sleepers=hist_idx,
        axle_peak_sleeper_force=peak_ax[:, sec].copy(), axle_offsets=offsets, axle_loads=P0,
        peak_pad_force=peak_pad[sec].copy(), peak_sleeper_displacement=peak_y[sec].copy(),
        info=dict(window=window, padding=(n_before, n_after), coupling="condensed", dt=dt, speed=speed,
                  n_steps=n_steps, lead_in=lead_in, lead_out=lead_out, newmark=(NEWMARK_BETA, NEWMARK_GAMMA),
                  kernel="two-layer", supports=track.supports, active_set_rounds=int(stats[0]),
                  max_rounds_per_step=int(stats[1]), resting_events=int(stats[2]), gauss_seidel_steps=int(stats[3]),
                  window_nodes=float(stats[5]) / n_steps))


# ----------------------------------------------------------------------------- kernel
#: Rows of the window's node-wise array (node index last): the sleeper's Newmark predictors, its
#: step coefficients (:func:`_coefficients`: effective rail diagonal, sleeper deflection in the
#: rail's), the node's constants (pad ``K_p``, ``c_p``; ballast ``K_b``, ``k_b d``, ``c_b``; static
#: pad force, sleeper deflection and ballast compression) and its peaks.
(_Y1, _Y2, _A00, _CV0, _CV1, _CV2, _CV3, _CV4, _KP, _CP, _KB, _KBD, _CB, _PAD, _Y0, _D,
 _PKP, _PKY) = range(18)
_ROWS = 18
#: Loops over the window run over its node count rounded up to this (the nodes beyond it held at
#: zero): the vectorised loops then need no scalar remainder (without, windows of 4k + 2 nodes
#: cost more than windows of 4k + 4; docs/benchmarks.md, section 11).
_LANES = 4


@nb.njit(cache=True, nogil=True)
def _coefficients(j, g, state, kb, cb, kp, cp, ms, d, rb0, a1c, a0c, a_rail0, S):
    """Node ``j`` (track node ``g``) of the window in ballast ``state``: its share ``S[_A00, j]``
    of the rail's effective diagonal, and the step's sleeper deflection ``v = Cv0 w + Cv1 y1 +
    Cv2 y2 + Cv3 z + Cv4`` in the rail's ``w``, the sleeper's Newmark predictors ``y1, y2`` and
    the rail's ``z`` (module notes: ``K_p = k_p + a1 c_p``, ``D = a0 m_s + K_p + K_b``; a resting
    sleeper is held at ``v = -d``). The sleeper's load on the rail is then ``K_p h + c_p (z -
    y2)`` with ``h`` the part of ``v`` without ``w``, in every state."""
    Kp = kp[g] + a1c * cp[g]
    if state == RESTING:
        S[_A00, j] = a_rail0 + Kp
        S[_CV0, j], S[_CV1, j], S[_CV2, j], S[_CV3, j], S[_CV4, j] = 0.0, 0.0, 0.0, 0.0, -d[g]
        return
    below = a0c * ms[g]  # a0 m_s (+ K_b), apart from K_p: a stiff pad then loses no digits
    c2 = cp[g]
    e0 = rb0[g]
    if state == CONTACT:
        below += kb[g] + a1c * cb[g]
        c2 += cb[g]
        e0 -= kb[g] * d[g]
    D = Kp + below
    S[_A00, j] = a_rail0 + Kp * below / D
    S[_CV0, j], S[_CV1, j], S[_CV2, j], S[_CV3, j], S[_CV4, j] = Kp / D, ms[g] / D, c2 / D, -cp[g] / D, e0 / D


@nb.njit(cache=True, nogil=True)
def _join(j, g, state, track, a1c, a0c, a_rail0, S):
    """Node ``j`` of the window becomes track node ``g``, at its unloaded state, in ``state``."""
    kb, cb, kp, cp, ms, d, rb0, a0, y0, tl, Kp, Kb, kbd, pad0 = track
    S[_Y1, j] = 0.0
    S[_Y2, j] = 0.0
    S[_KP, j], S[_CP, j], S[_KB, j], S[_KBD, j], S[_CB, j] = Kp[g], cp[g], Kb[g], kbd[g], cb[g]
    S[_PAD, j], S[_Y0, j], S[_D, j] = pad0[g], y0[g], d[g]
    _coefficients(j, g, state, kb, cb, kp, cp, ms, d, rb0, a1c, a0c, a_rail0, S)


@nb.njit(cache=True, nogil=True)
def _clear_tail(nw, nvp, S, st, pkb, rail_y, fd, fr, gd, gr):
    """Zero the padding nodes ``nw .. nvp - 1`` of the window (and the rail's predictor node
    beyond them), free ballast: the loops over ``nvp`` nodes then leave them at zero."""
    for j in range(nw, nvp):
        for r in range(_ROWS):
            S[r, j] = 0.0
        st[j] = FREE
        fd[j] = 0.0
        fr[j] = 0.0
        for a in range(gd.shape[0]):
            pkb[a, j] = 0.0
            for mm in range(4):
                gd[a, mm, j] = 0.0
                gr[a, mm, j] = 0.0
    for i in range(nw + 1, nvp + 2):
        for r in range(4):
            rail_y[r, i] = 0.0


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def _sleeper_loads(S, Zd, hv, es, nv):
    """The sleepers' part of a step's effective load, from the Newmark predictors (a change of
    state updates its own node's): ``h``, the sleeper's deflection apart from the rail's, and
    the load ``K_p h + c_p (z - y2)`` through the pad (:func:`_coefficients`)."""
    for j in range(nv):
        h_ = (S[_CV1, j] * S[_Y1, j] + S[_CV2, j] * S[_Y2, j]) + (S[_CV3, j] * Zd[j + 1] + S[_CV4, j])
        hv[j] = h_
        es[j] = S[_KP, j] * h_ + S[_CP, j] * (Zd[j + 1] - S[_Y2, j])


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def _two_layer_kernel(track, rail, geometry, window0, axles, vehicle, hist_nodes):
    """The pass of :func:`two_layer_pass` (module notes). Returns ``(P, z_w, peak ballast force
    per axle, peak pad force, peak sleeper deflection, ballast force history, stats)``."""
    kb, cb, kp, cp, ms, d, rb0, a0, y0, tl, Kp, Kb, kbd, pad0 = track
    Mg, Mc, Kg, Kc, a_rail, Bc, p, q = rail
    l, x_nodes0, dt, speed, x_start, n_steps, lo_n, hi_n, start, nw, nv, tol_w = geometry
    u0d, u0r, v0, state0 = window0
    offset, rough, Gc, P0 = axles
    z0, zc, Az, Av, Aa, zu, wdof = vehicle
    B = Bc.reshape(2, 2)
    gamma = 0.5
    nm = newmark_constants(dt)
    a0c, a1c, a2c, a3c, a4c, a5c = nm
    c2z = 2.0 * a1c
    nax = offset.shape[0]
    nbd = z0.shape[0]
    n_nodes = kb.shape[0]
    tol = 1e-9 * P0.max()
    nv = (nv + _LANES - 1) // _LANES * _LANES

    # rail: the predictor parts of the effective load (as window.single_window_kernel), node-wise
    # with one always-zero node either side (index j + 1 is node j)
    rail_y = np.zeros((4, nv + 2))
    Yd, Yr, Zd, Zr = rail_y[0], rail_y[1], rail_y[2], rail_y[3]
    S = np.zeros((_ROWS, nv))
    y1, y2, a00 = S[_Y1], S[_Y2], S[_A00]
    Cv0, Cv1, Cv2, Cv3, Cv4 = S[_CV0], S[_CV1], S[_CV2], S[_CV3], S[_CV4]
    wKp, wcp, wKb, wkbd, wcb, wpad, wy0, wd = S[_KP], S[_CP], S[_KB], S[_KBD], S[_CB], S[_PAD], S[_Y0], S[_D]
    pkp, pky = S[_PKP], S[_PKY]
    st = np.full(nv, FREE, np.int64)
    flag = np.zeros(nv, np.int64)
    fl = np.zeros(nv, np.bool_)
    vn = np.zeros(nv)
    Rb = np.zeros(nv)
    Rf = np.zeros(nv)
    hv = np.zeros(nv)
    es = np.zeros(nv)
    cs = np.zeros(nv)
    rd = np.zeros(nv)
    rr = np.zeros(nv)
    fd = np.zeros(nv)
    fr = np.zeros(nv)
    td = np.zeros(nv)
    tr = np.zeros(nv)
    tmpd = np.zeros(nv)
    tmpr = np.zeros(nv)
    sinv = np.zeros((3, nv))
    qrf = np.zeros((4, nv))
    gd = np.zeros((nax, 4, nv))
    gr = np.zeros((nax, 4, nv))
    pkb = np.zeros((nax, nv))
    jbr = np.full(nax, -1, np.int64)
    Nf = np.zeros((nax, 4))
    ebay = np.zeros(nax, np.int64)
    sax = np.zeros(nax)
    peak_ax = np.empty((nax, n_nodes))
    for a in range(nax):
        for g_ in range(n_nodes):
            peak_ax[a, g_] = rb0[g_]
    peak_pad = pad0.copy()
    peak_y = y0.copy()
    for j in range(nw):
        g_ = start + j
        Zd[j + 1] = a1c * u0d[j]  # at rest: y1 = a0 u, y2 = a1 u
        Zr[j + 1] = a1c * u0r[j]
        Yd[j + 1] = a0c * u0d[j] + p * Zd[j + 1]
        Yr[j + 1] = a0c * u0r[j] + p * Zr[j + 1]
        st[j] = state0[j]
        _join(j, g_, st[j], track, a1c, a0c, a_rail[0], S)
        y1[j] = a0c * v0[j]  # the sleeper at rest, deflected by v0 from its unloaded state
        y2[j] = a1c * v0[j]
        # the window's peaks are kept in its own arrays, handed to the track's when a node leaves
        for a in range(nax):
            pkb[a, j] = peak_ax[a, g_]
        pkp[j] = peak_pad[g_]
        pky[j] = peak_y[g_]
    nvp = (nw + _LANES - 1) // _LANES * _LANES
    for j in range(nw):
        td[j] = u0d[j]
        tr[j] = u0r[j]
    scale = np.max(np.abs(u0d[:nw]))
    widest = 0  # the largest half-window, and the nodes of the window summed over the steps
    sum_nodes = 0

    z = z0.copy()
    zdv = np.zeros(nbd)
    zdd = np.zeros(nbd)
    zfree = np.zeros(nbd)
    P = np.empty((n_steps + 1, nax))
    zw = np.empty((n_steps + 1, nax))
    nh = hist_nodes.shape[0]
    hist = np.empty((n_steps + 1, nh))
    Pn = P0.copy()
    tn = np.empty(nax)
    tp1 = np.empty(nax)
    tp2 = np.empty(nax)
    tguess = np.empty(nax)
    dfree = np.empty(nax)
    wa = np.empty(nax)
    Cn = np.zeros((nax, nax))
    nbc = np.full(nax, nax, np.int64)
    nbi = np.zeros((nax, nax), np.int64)
    for a in range(nax):
        P[0, a] = P0[a]
        zw[0, a] = z[wdof[a]]
        tn[a] = P0[a] ** (1.0 / 3.0)
        tp1[a] = tn[a]
        tp2[a] = tn[a]
        for m in range(nax):
            nbi[a, m] = m
    for m in range(nh):
        hist[0, m] = rb0[hist_nodes[m]]
    cut = np.zeros(nax + 1, np.int64)
    total_rounds = 0
    max_rounds = 0
    resting_events = 0
    n_gs = 0
    factored = False
    lo_c, hi_c = -1, -1  # the nodes whose diagonal changed since the last factorisation

    _sleeper_loads(S, Zd, hv, es, nvp)
    for n in range(1, n_steps + 1):
        x = x_start + speed * dt * n
        # --- the window follows the leading axle: nodes leave it behind, unloaded nodes
        # join it ahead (module notes; _window_bounds)
        e = min(int((x - offset[0] - x_nodes0) / l + 1e-12), n_nodes - 1)
        moved = False
        n_drop = 0
        n_grow = 0
        if tol_w > 0.0:
            # the window's ends follow the rail's response at them (AdaptiveWindow), judged on
            # the last step, one node a step (a sleeper bay takes ~200 steps)
            thr = tol_w * scale
            if start + nw < n_nodes and max(abs(td[nw - 1]), l * abs(tr[nw - 1])) > thr:
                n_grow = 1
            # behind, at least as many nodes as ahead: the reach the front end found is where
            # the last axle is going, and a node that left cannot return
            if (start < lo_n[e] and ebay[nax - 1] - start > start + nw - 1 - e
                    and max(abs(td[0]), l * abs(tr[0])) <= thr and max(abs(td[1]), l * abs(tr[1])) <= thr):
                n_drop = 1
        else:
            n_drop = max(lo_n[e] - start, 0)
        for _ in range(n_drop):
            for a in range(nax):
                peak_ax[a, start] = max(peak_ax[a, start], pkb[a, 0])
            peak_pad[start] = max(peak_pad[start], pkp[0])
            peak_y[start] = max(peak_y[start], pky[0])
            for r in range(4):
                shift(rail_y[r], nw)
            for j in range(nw - 1):
                for r in range(_ROWS):
                    S[r, j] = S[r, j + 1]
                for a in range(nax):
                    pkb[a, j] = pkb[a, j + 1]
                st[j] = st[j + 1]
            start += 1
            nw -= 1
            moved = True
        while start + nw - 1 < hi_n[e] or n_grow > 0:
            n_grow = 0
            j = nw
            g_ = start + j
            st[j] = CONTACT if (not tl or d[g_] > 0.0) else FREE
            _join(j, g_, st[j], track, a1c, a0c, a_rail[0], S)
            for a in range(nax):
                pkb[a, j] = peak_ax[a, g_]
            pkp[j] = peak_pad[g_]
            pky[j] = peak_y[g_]
            nw += 1
            moved = True
        if moved:
            nvp = (nw + _LANES - 1) // _LANES * _LANES
            _clear_tail(nw, nvp, S, st, pkb, rail_y, fd, fr, gd, gr)
            factored = False
            lo_c = -1
        # --- axles: bays and shape functions
        for a in range(nax):
            s_ = (x - offset[a] - x_nodes0) / l
            sax[a] = s_
            e = int(s_ + 1e-12)
            xi = s_ - e
            xi2 = xi * xi
            xi3 = xi2 * xi
            Nf[a, 0] = 1.0 - 3.0 * xi2 + 2.0 * xi3
            Nf[a, 1] = l * (xi - 2.0 * xi2 + xi3)
            Nf[a, 2] = 3.0 * xi2 - 2.0 * xi3
            Nf[a, 3] = l * (-xi2 + xi3)
            if e - start != jbr[a]:
                jbr[a] = -2  # new bay: its unit responses are due
            ebay[a] = e
            ie = 2 * e
            wa[a] = (Nf[a, 0] * a0[ie] + Nf[a, 1] * a0[ie + 1]) + (Nf[a, 2] * a0[ie + 2] + Nf[a, 3] * a0[ie + 3])
            tguess[a] = 3.0 * (tn[a] - tp1[a]) + tp2[a] if tp2[a] > 0.0 else tn[a]
            tp2[a] = tp1[a]
            tp1[a] = tn[a]
        # --- the vehicle's free response
        for i in range(nbd):
            s_ = zc[i]
            for m in range(nbd):
                s_ += Az[i, m] * z[m] + Av[i, m] * zdv[m] + Aa[i, m] * zdd[m]
            zfree[i] = s_
        if moved:
            _sleeper_loads(S, Zd, hv, es, nvp)
        _window_load(Mg, Mc, Kg, Kc, q, Yd, Yr, Zd, Zr, cs, es, rd, rr, nvp)
        rounds = 0
        while True:
            if not factored:
                if lo_c < 0:
                    twisted_factor(a00[:nw], a_rail[1], a_rail[2], B, sinv, qrf)
                else:  # only the blocks between the changed nodes and the middle
                    twisted_update(a00[:nw], a_rail[1], a_rail[2], B, sinv, qrf, lo_c, hi_c)
                factored = True
                lo_c = -1
                for a in range(nax):
                    jbr[a] = -2
            for a in range(nax):
                jb = ebay[a] - start
                if jbr[a] != jb:
                    for mm in range(4):
                        _unit_load_response(sinv, qrf, nw, jb + mm // 2, mm % 2, gd[a, mm], gr[a, mm], tmpd, tmpr)
                    jbr[a] = jb
            twisted_solve(sinv, qrf, rd, rr, fd, fr, nw)
            # contact forces: compliance of rail and vehicle between the wheels
            for a in range(nax):
                jb = jbr[a]
                N0, N1, N2, N3 = Nf[a, 0], Nf[a, 1], Nf[a, 2], Nf[a, 3]
                for m in range(nax):
                    rs = 0.0
                    for mm in range(4):
                        rs += Nf[m, mm] * ((N0 * gd[m, mm, jb] + N1 * gr[m, mm, jb])
                                           + (N2 * gd[m, mm, jb + 1] + N3 * gr[m, mm, jb + 1]))
                    Cn[a, m] = rs - zu[wdof[a], m]
                wr = wa[a] + ((N0 * fd[jb] + N1 * fr[jb]) + (N2 * fd[jb + 1] + N3 * fr[jb + 1]))
                dfree[a] = zfree[wdof[a]] - wr + rough[n, a]
            if nax == 1:
                Pn[0], tn[0] = solve_condensed(dfree[0], Cn[0, 0], Gc[0], tguess[0])
            else:
                _contact_gauss_seidel(dfree, Cn, nbc, nbi, Gc, tguess, Pn, tn)
                n_gs += 1
            # the rail under the contact forces (a chain of multiply-adds per node, as in
            # window.single_window_kernel), the sleepers, and the spring-damper's force at
            # their deflection (the ballast's force in contact)
            c0, c1, c2, c3 = Pn[0] * Nf[0, 0], Pn[0] * Nf[0, 1], Pn[0] * Nf[0, 2], Pn[0] * Nf[0, 3]
            for j in range(nvp):
                td[j] = fd[j] + c0 * gd[0, 0, j] + c1 * gd[0, 1, j] + c2 * gd[0, 2, j] + c3 * gd[0, 3, j]
                tr[j] = fr[j] + c0 * gr[0, 0, j] + c1 * gr[0, 1, j] + c2 * gr[0, 2, j] + c3 * gr[0, 3, j]
            for a in range(1, nax):
                c0, c1, c2, c3 = Pn[a] * Nf[a, 0], Pn[a] * Nf[a, 1], Pn[a] * Nf[a, 2], Pn[a] * Nf[a, 3]
                for j in range(nvp):
                    td[j] = td[j] + c0 * gd[a, 0, j] + c1 * gd[a, 1, j] + c2 * gd[a, 2, j] + c3 * gd[a, 3, j]
                    tr[j] = tr[j] + c0 * gr[a, 0, j] + c1 * gr[a, 1, j] + c2 * gr[a, 2, j] + c3 * gr[a, 3, j]
            if not tl:
                for j in range(nvp):
                    v = Cv0[j] * td[j] + hv[j]
                    vn[j] = v
                    Rf[j] = wKb[j] * v + (wkbd[j] - wcb[j] * y2[j])
                rounds = 1
                break
            # their ballast states against the solution, in the same pass: a quick check
            # (without branches: it vectorises) flags the nodes that may change (any resting one;
            # in contact: lifted or pulling; free: pressed), the rest of the check runs on those only
            nflag = 0
            for j in range(nvp):
                v = Cv0[j] * td[j] + hv[j]
                vn[j] = v
                R = wKb[j] * v + (wkbd[j] - wcb[j] * y2[j])
                Rf[j] = R
                dv = wd[j] + v
                s_ = st[j]
                f_ = ((s_ == RESTING) | ((s_ == CONTACT) & ((dv <= 0.0) | (R < -tol)))
                      | ((s_ == FREE) & (dv > 0.0) & (R > tol)))
                fl[j] = f_
                nflag += f_
                # the law's max(0, .): forces within the tolerance below zero count as zero
                Rb[j] = max(R, 0.0) * (s_ != FREE)
            if nflag > 0:
                nflag = 0
                for j in range(nw):
                    if fl[j]:
                        flag[nflag] = j
                        nflag += 1
            changed = False
            for m in range(nflag):
                j = flag[m]
                g_ = start + j
                v = vn[j]
                R = Rf[j]
                if st[j] == RESTING:
                    R = (rb0[g_] - ms[g_] * (a0c * v - y1[j]) - Kp[g_] * (v - td[j])
                         + cp[g_] * (y2[j] - Zd[j + 1]))
                    Rb[j] = max(R, 0.0)
                jump = cb[g_] * (-a1c * d[g_] - y2[j])  # the damper's force at touchdown
                new = st[j]
                if st[j] == CONTACT:
                    if d[g_] + v <= 0.0:
                        new = RESTING if jump > tol else FREE
                    elif R < -tol:
                        new = FREE
                elif st[j] == FREE:
                    # touched, and not leaving faster than the spring relaxes (else it stays free)
                    if d[g_] + v > 0.0 and R > tol:
                        new = CONTACT
                else:
                    if R < -tol:
                        new = FREE
                    elif R > max(jump, 0.0) + tol:
                        new = CONTACT
                if new != st[j]:
                    if new == RESTING:
                        resting_events += 1
                    st[j] = new
                    a_old = a00[j]
                    _coefficients(j, g_, new, kb, cb, kp, cp, ms, d, rb0, a1c, a0c, a_rail[0], S)
                    h_ = (Cv1[j] * y1[j] + Cv2[j] * y2[j]) + (Cv3[j] * Zd[j + 1] + Cv4[j])
                    e_new = wKp[j] * h_ + wcp[j] * (Zd[j + 1] - y2[j])
                    rd[j] += e_new - es[j]
                    es[j] = e_new
                    hv[j] = h_
                    if a00[j] != a_old:
                        factored = False
                        if lo_c < 0:
                            lo_c, hi_c = j, j
                        else:
                            lo_c, hi_c = min(lo_c, j), max(hi_c, j)
                    changed = True
            rounds += 1
            if not changed:
                break
            if rounds > MAX_ACTIVE_SET:
                raise RuntimeError("two-layer pass: the ballast states did not settle in a step; reduce dt")
        total_rounds += rounds - 1
        max_rounds = max(max_rounds, rounds - 1)
        rb = Rb if tl else Rf
        # --- the accepted step: vehicle, rail, sleepers, forces
        for i in range(nbd):
            zn = zfree[i]
            for a in range(nax):
                zn += Pn[a] * zu[i, a]
            an = a0c * (zn - z[i]) - a2c * zdv[i] - a3c * zdd[i]
            zdv[i] = zdv[i] + dt * ((1.0 - gamma) * zdd[i] + gamma * an)
            zdd[i] = an
            z[i] = zn
        # the pad force and the sleeper's deflection (their peaks), then the sleepers' and the
        # rail's update in their Newmark predictors alone (as in window.single_window_kernel:
        # with a3 = a4 = 1, a5 = 0 and a1 a2 = 2 a0, y2' = 2 a1 v' - y2, y1' = 4 a0 v' - a2 y2 - y1,
        # and the rail's Y' = (4 a0 + 2 p a1) u' - Y - a2 Z, Z' = 2 a1 u' - Z)
        # (+ 0.0: a peak stored back as max(p, x) compiles to a masked store, slow on x86; with
        # it, to a max instruction. The values are the same, -0.0 read as 0.0.)
        for j in range(nvp):
            v = vn[j]
            yo = y2[j]
            pkp[j] = max(pkp[j], wpad[j] + wKp[j] * (td[j] - v) - wcp[j] * (Zd[j + 1] - yo)) + 0.0
            pky[j] = max(pky[j], wy0[j] + v) + 0.0
            y2[j] = c2z * v - yo
            y1[j] = (4.0 * a0c * v - y1[j]) - a2c * yo
        _predictor_update(td, Yd, Zd, nvp, nm, p, False, td, td, td, td)
        _predictor_update(tr, Yr, Zr, nvp, nm, p, False, tr, tr, tr, tr)
        _sleeper_loads(S, Zd, hv, es, nvp)  # the next step's (redone there if the window moves)
        # a node's force is attributed to the nearest axle of the window
        if nax == 1:
            for j in range(nvp):
                pkb[0, j] = max(pkb[0, j], rb[j]) + 0.0
        else:
            _nearest_axle_peaks(pkb, rb, sax, start, 0, nax, nw, 0, cut)
        scale = 0.0
        for a in range(nax):
            P[n, a] = Pn[a]
            zw[n, a] = z[wdof[a]]
            scale = max(scale, abs(td[jbr[a]]), abs(td[jbr[a] + 1]))
        widest = max(widest, start + nw - 1 - ebay[0], ebay[nax - 1] - start)
        sum_nodes += nw
        for m in range(nh):
            g_ = hist_nodes[m]
            hist[n, m] = rb[g_ - start] if start <= g_ < start + nw else rb0[g_]
    for j in range(nw):
        for a in range(nax):
            peak_ax[a, start + j] = max(peak_ax[a, start + j], pkb[a, j])
        peak_pad[start + j] = max(peak_pad[start + j], pkp[j])
        peak_y[start + j] = max(peak_y[start + j], pky[j])
    stats = np.array([total_rounds, max_rounds, resting_events, n_gs, widest, sum_nodes], np.int64)
    return P, zw, peak_ax, peak_pad, peak_y, hist, stats
