"""Implicit Newmark time integration of one vehicle pass over the track (docs/theory.md,
"Time integration: Newmark", "Coupling the vehicle and the track", "Moving window").

Vehicle and track are two linear subsystems coupled by the nonlinear Hertz contact force ``P``.
Both use average-acceleration Newmark (beta = 1/4, gamma = 1/2). Two couplings are offered:

``"condensed"`` (default)
    Within a step both subsystems are linear, so their response is a free response plus ``P``
    times a unit-load response; the indentation is ``delta_free - f P`` and the step reduces to
    one scalar equation in ``P`` solved exactly (:func:`railvti.contact.solve_condensed`).
``"cross"``
    The paper's (Lei's) cross-iteration: guess ``P``, solve the vehicle with ``-P`` and the track
    with ``+P``, update ``P`` from Hertz, repeat until ``|dP| < tol * P_static``.

Moving window. Far from the wheel the rail stays at its static unloaded state ``a0`` (self-weight
and heights). The integrator solves only for the wheel-induced perturbation ``u = a - a0``, which
satisfies ``M u'' + C u' + K u = P N(x)`` and decays like ``exp(-beta |x - x_w|)`` away from the
wheel; it is computed on a window of ``window`` sleepers behind and ahead of the wheel's bay
(the principal block of the whole track's matrices), with ``u = 0`` outside. The window moves
with the wheel, so the cost of a step does not depend on the track length and a pass costs
O(track length). ``window=None`` solves the whole padded track at every step with the same
solver (O(track length) per step): the reference for the window's truncation error.

The step. Within the window the rail is block tridiagonal (2x2 blocks per node: deflection and
rotation). Each step forms the Newmark effective load with a three-node stencil, solves the
window's effective matrix with a twisted block factorisation (eliminated from both ends at once,
so the two dependent chains of the substitution run side by side), solves the contact exactly
from the precomputed response to a unit load at the wheel, and updates the state. The
factorisation and the unit responses change only when the window moves on by a node. No step
allocates memory.

Cost (benchmarks/bench_pass.py, docs/benchmarks.md; 2 shared vCPUs, numba 0.68): about 160 ns per
step with the default window on track without USP, i.e. 0.06 s per km at dt = 1e-4 s and
100 km/h; 0.075 s per km on USP track, whose window is wider. About 100 ns of a step do not
depend on the window (vehicle, contact, the fixed cost of each loop over the window).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numba as nb
import numpy as np
from scipy.linalg import solveh_banded

from ._plausible import check as check_plausible
from ._validate import check_positive
from .banded import FAST, twisted_factor, twisted_solve, twisted_update
from .contact import hertz_coefficient, solve_condensed
from .supports import solve_static, support_force
from .track import (Rail, Track, assemble_rail_band, element_mass, element_stiffness, hermite,
                    STATIC_PADDING, padded, padding_nodes, static_load_response, unloaded_state,
                    winkler_parameters)
from .vehicle import Train, Vehicle, _static_wheel_loads
from .window import (CAR_LANES, _newmark_update, general_kernel, newmark_constants, shift,
                     single_window_kernel)

NEWMARK_BETA = 0.25
NEWMARK_GAMMA = 0.5


@dataclass
class PassResult:
    """Result of one vehicle pass.

    Attributes
    ----------
    time : ndarray
        Time of each step [s], 0 at the start of the lead-in.
    position : ndarray
        Wheel position [m]; 0 is the first sleeper of the section (negative on the lead-in).
    contact_force : ndarray
        Wheel-rail contact force ``P`` [N] (exactly 0 while the wheel is in the air).
    peak_sleeper_force : ndarray, shape (N,)
        ``F_i = max_t (k_i (w_i + h_i) + c_i w_i')`` per section sleeper [N], rail self-weight
        included; this is what drives settlement.
    static_sleeper_force : ndarray, shape (N,)
        Sleeper force of the unloaded track (self-weight and heights only) [N].
    sleeper_positions : ndarray, shape (N,)
    sleeper_force_history : ndarray or None
        ``(n_steps, len(history_sleepers))`` sleeper forces [N] if requested.
    history_sleepers : ndarray or None
        Section indices of the recorded histories.
    wheel_displacement : ndarray
        Wheel displacement ``z_w`` [m], positive down; shape ``(steps, axles)`` for more than
        one axle, like ``contact_force``.
    axle_peak_sleeper_force : ndarray, shape (axles, N)
        Peak of each sleeper's force as each axle passes [N]: the load cycles a settlement law
        counts. At every step a sleeper's force is attributed to the nearest axle of its
        moving window (:mod:`railvti.window`); ``peak_sleeper_force`` is the maximum over axles.
    axle_offsets : ndarray, shape (axles,)
        Distance of each axle behind the leading axle [m].
    axle_loads : ndarray, shape (axles,)
        Static wheel load of each axle [N] (on this rail).
    peak_pad_force : ndarray or None, shape (N,)
        Two-layer supports (``Track(two_layer=...)``): peak rail seat load, the force in the
        rail pad [N] (compression positive); ``peak_sleeper_force`` is then the force under the
        sleeper, and ``peak_sleeper_displacement`` [m] the largest sleeper deflection (positive
        down). None for the single layer.
    info : dict
        Settings and solver statistics (window, padding, coupling, iterations, ``kernel``:
        ``"paper"``, ``"general"`` or ``"single-window"``; for the last two also the
        active-set rounds of tensionless supports and ``gauss_seidel_steps``, the steps whose
        contact forces of several wheels the Jacobi sweeps left to Gauss-Seidel). For a train,
        ``train_reduction``: what was simulated and repeated (see :func:`simulate_pass`).
    contact_axles : ndarray or None
        For a train reduced by ``train_reduction="auto"``: the vehicle's axle that each column of
        ``contact_force`` and ``wheel_displacement`` is (the columns are the simulated train's
        axles, timed as in the simulated train); None when every axle was simulated.
    """

    time: np.ndarray
    position: np.ndarray
    contact_force: np.ndarray
    peak_sleeper_force: np.ndarray
    static_sleeper_force: np.ndarray
    sleeper_positions: np.ndarray
    wheel_displacement: np.ndarray
    sleeper_force_history: np.ndarray | None = None
    history_sleepers: np.ndarray | None = None
    axle_peak_sleeper_force: np.ndarray | None = None
    axle_offsets: np.ndarray | None = None
    axle_loads: np.ndarray | None = None
    peak_pad_force: np.ndarray | None = None
    peak_sleeper_displacement: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    contact_axles: np.ndarray | None = None

    @property
    def column_offsets(self) -> np.ndarray:
        """Distance behind the leading axle of the axle of each column of ``contact_force`` [m]
        (the simulated train's, for a reduced train)."""
        red = self.info.get("train_reduction", {})
        return np.asarray(red.get("simulated_offsets", self.axle_offsets), float)

    @property
    def axle_peak_contact_force(self) -> np.ndarray:
        """Largest contact force of each axle of the vehicle while it is on the section (first to
        last sleeper) [N], shape (axles,); for a train reduced by ``train_reduction="auto"`` each
        repeated axle has that of the axle simulated for it
        (``info["train_reduction"]["axle_source"]``). The lead-in, where the start-up transient
        of the vehicle's suspension runs, is left out."""
        P = self.contact_force if self.contact_force.ndim == 2 else self.contact_force[:, None]
        # positions increase with the step, so each column is on the section over one range of
        # steps (a mask over all steps and axles cost a freight train's pass 4 %)
        off = self.column_offsets
        lo = np.searchsorted(self.position, self.sleeper_positions[0] + off, side="left")
        hi = np.searchsorted(self.position, self.sleeper_positions[-1] + off, side="right")
        # the steps where every column is on the section, reduced row-wise (contiguous: a column
        # at a time over its strided range cost 3 times as long), then each column's own ends
        a, b = int(lo.max()), int(hi.min())
        peak = P[a:b].max(axis=0) if b > a else np.full(P.shape[1], -np.inf)
        for col, (i, j) in enumerate(zip(lo, hi)):
            for e0, e1 in ((i, min(j, a)), (max(i, b), j)):
                if e1 > e0:
                    peak[col] = max(peak[col], P[e0:e1, col].max())
        source = self.info.get("train_reduction", {}).get("axle_source")
        return peak if source is None else peak[source]

    def section_steps(self) -> slice:
        """The steps with the (leading) wheel between the first and last sleeper (positions
        increase with the step, so they are one range)."""
        return slice(int(np.searchsorted(self.position, self.sleeper_positions[0], side="left")),
                     int(np.searchsorted(self.position, self.sleeper_positions[-1], side="right")))

    def on_section(self) -> np.ndarray:
        """Boolean mask of the steps with the (leading) wheel between the first and last sleeper."""
        mask = np.zeros(self.position.shape, bool)
        mask[self.section_steps()] = True
        return mask


def default_window(track: Track, load: float = 103e3) -> int:
    """Sleepers kept on either side of the wheel's bay by the moving window.

    Linear supports: the static influence of a point load decays as ``exp(-beta x)``, with
    ``beta`` the Winkler parameter of the support (docs/theory.md). The window spans ``5 / beta``
    metres either side, ``beta`` taken at the 10th percentile of the stiffness so soft stretches
    get a wider window. Measured truncation error against the whole-track solution
    (tests/test_integrator.py): below 1e-4 on peak sleeper forces and 3e-4 on the contact force.
    At least 6 sleepers.

    That bound holds for the paper's damping (rail ``p = 0.5 1/s``, ``q = 2e-4 s``, supports
    5e4 N s/m). With less damping the waves the moving wheel and the window's own edges send
    along the rail die out more slowly, and the window grows by the factor by which the
    least-damped free wave of the damped beam on a damped foundation decays more slowly than
    with the paper's damping, over the band 0-1000 Hz that a time step of 1e-4 s resolves
    (:func:`_least_wave_decay`; without rail damping this is a factor 2.7-2.9, and the bound
    holds again, tests/test_integrator.py). More damping never shrinks the window.

    Tensionless supports: the rail lifts off the supports in the uplift zones ahead of and behind
    the wheel, and where supports hang it spans further, so the load reaches further than on
    linear supports (on uniform track its influence falls below 1e-4 only 15-20 sleepers away,
    against 10-13 on linear supports). The window is the largest *reach* of the static wheel load
    along the track (:func:`railvti.track.static_load_response`: the distance beyond which the
    static deflection stays below 1e-4 of the one under the load), sampled at every third
    sleeper and at every hanging sleeper and its neighbours, and at least the linear window.
    Measured truncation error (tests/test_window.py): below 1e-4 on peak sleeper forces.
    ``load`` [N] is the static wheel load (the largest of the vehicle's).
    """
    k10 = float(np.percentile(track.stiffness, 10))
    _, beta = winkler_parameters(k10, track.spacing, track.rail.EI)
    c10 = float(np.percentile(track.damping, 10))
    rail = track.rail
    # the same rail with the paper's damping is the reference: the paper's rails and supports
    # keep their window exactly
    paper_damped = replace(rail, p=Rail.p, q=Rail.q)
    slower = (_least_wave_decay(k10, 5e4, paper_damped, track.spacing)
              / _least_wave_decay(k10, c10, rail, track.spacing))
    linear = max(6, int(np.ceil(5.0 / (beta * track.spacing) * max(1.0, slower))))
    if not track.tensionless:
        return linear
    npad = padding_nodes(STATIC_PADDING, track.spacing)
    k, _, h = padded(track, npad, npad)
    a0 = unloaded_state(k, h, track.rail, track.spacing, supports="tensionless")
    hanging = np.flatnonzero(a0[0::2][npad:npad + track.n_sleepers] + track.height <= 0.0)
    sample = np.union1d(np.arange(0, track.n_sleepers, 3),
                        np.clip(np.concatenate([hanging - 1, hanging, hanging + 1]), 0, track.n_sleepers - 1))
    _, _, reach = static_load_response(k, h, track.rail, track.spacing, sample + npad,
                                       load, "tensionless", a0,
                                       reach_tol=1e-4)
    return max(linear, int(reach.max()))


def _least_wave_decay(k, c, rail, spacing, f_max=1000.0):
    """Smallest spatial decay rate [1/m] of the free waves of a damped beam on a damped
    foundation between 0 and ``f_max`` Hz.

    The rail smeared over its supports: ``EI (1 + i w q) g^4 = m w^2 - k_f - i w (c_f + p m)``
    for waves ``exp(i (w t - g x))``, with ``k_f = k / l``, ``c_f = c / l`` and the rail's
    Rayleigh damping ``p``, ``q``; the decay rate of a wave is ``|Im g|``, the least over the four
    roots and the frequencies is returned.
    """
    w = np.linspace(1.0, 2.0 * np.pi * f_max, 2000)
    m = rail.mass_per_length
    g4 = (m * w * w - k / spacing - 1j * w * (c / spacing + rail.p * m)) / (rail.EI * (1.0 + 1j * w * rail.q))
    roots = g4[:, None] ** 0.25 * np.exp(0.5j * np.pi * np.arange(4))[None, :]
    return float(np.min(np.abs(roots.imag)))


def _window_rail_stiffness(n_nodes, rail, spacing):
    """Rail stiffness (lower band form) of a window of ``n_nodes`` nodes inside a longer track.

    The principal submatrix of the whole track's (the nodes just outside are held at
    ``u = 0``), so the edge nodes keep the stiffness of the elements that reach beyond the
    window. Used for the static start of a pass.
    """
    nd = 2 * n_nodes
    ab = assemble_rail_band(element_stiffness(rail.EI, spacing), n_nodes + 2)[:, 2:2 + nd].copy()
    for d in range(1, ab.shape[0]):
        ab[d, nd - d:] = 0.0  # couplings to the DOFs beyond the window
    return ab


def node_blocks(rail, spacing, a0c, a1c):
    """Node blocks of the rail matrices, the same at every node of the (padded, uniform) rail.

    Returns ``(Mg, Mc, Kg, Kc, a_rail, B, p, q)``: the mass and rail-stiffness diagonal blocks as
    ``(00, 01, 11)`` and their couplings from a node to the next (row-major 2x2); the rail part of
    the effective matrix ``K + a0 M + a1 (p M + q K)``, diagonal block and coupling ``B``; and the
    Rayleigh factors ``p, q``. The supports ``k_i + a1 c_i`` are added per node in the kernel.
    """
    Ke = element_stiffness(rail.EI, spacing)
    Me = element_mass(rail.mass_per_length, spacing)
    Ee = Ke + a0c * Me + a1c * (rail.p * Me + rail.q * Ke)

    def diag(A):
        D = A[0:2, 0:2] + A[2:4, 2:4]
        return np.array([D[0, 0], D[0, 1], D[1, 1]])

    def coupling(A):
        return A[0:2, 2:4].ravel().copy()

    return (diag(Me), coupling(Me), diag(Ke), coupling(Ke), diag(Ee), coupling(Ee),
            float(rail.p), float(rail.q))


def response_reach(rail: Rail, spacing: float, dt: float, tol: float = 1e-10) -> int:
    """Nodes either side of a loaded bay beyond which the rail's response within one time step
    stays below ``tol`` of its peak.

    The response of a step to a unit load solves ``(K + a0 M + a1 C) u = N`` (docs/theory.md,
    "Time integration: Newmark"); the rail's inertia ``a0 M`` dominates the matrix, so ``u``
    decays about a decade per 0.6 m bay at dt = 1e-4 s (slower for longer steps). Computed on
    the rail without supports, whose decay is the slowest (supports add stiffness to the
    diagonal and speed it up), from the responses to unit loads on a node's deflection and
    rotation: the last node, counted from the loaded one, where either response exceeds ``tol``
    of its own peak, plus one. The general kernel keeps each axle's unit responses on this reach
    (:func:`railvti.window._axle_responses`), so that a long window costs each axle a fixed
    amount of work.

    Parameters
    ----------
    rail : Rail
    spacing : float
        Sleeper spacing [m].
    dt : float
        Time step [s].
    tol : float
        Relative size below which a response counts as zero. The default 1e-10 (11 nodes at
        dt = 1e-4 s, 0.6 m) moves a freight train's and a coach train's contact forces by 2-3e-11
        of the largest against a reach of 1e-18 (19 nodes) or the whole window, the same as the
        kernels' own rounding differences (the single-window kernel against the general one),
        and saves 10-15 % of such a pass.

    Returns
    -------
    int
        The reach [nodes].

    References
    ----------
    .. [1] docs/theory.md, "Moving window" ("Several wheels").
    """
    return _response_reach(float(rail.EI), float(rail.mass_per_length), float(rail.p), float(rail.q),
                           float(rail.E), float(spacing), float(dt), float(tol), rail)


@lru_cache(maxsize=64)
def _response_reach(EI, mass, p, q, E, spacing, dt, tol, rail):
    b, gm = NEWMARK_BETA, NEWMARK_GAMMA
    _, _, _, _, a_rail, Bc, _, _ = node_blocks(rail, spacing, 1.0 / (b * dt * dt), gm / (b * dt))
    n = 128
    while True:
        sinv, qr = np.zeros((3, n)), np.zeros((4, n))
        twisted_factor(np.full(n, a_rail[0]), a_rail[1], a_rail[2], Bc.reshape(2, 2), sinv, qr)
        far = 0
        for dof in range(2):
            r = np.zeros((2, n))
            r[dof, n // 2] = 1.0
            x = np.zeros((2, n))
            twisted_solve(sinv, qr, r[0], r[1], x[0], x[1], n)
            for comp in x:
                above = np.flatnonzero(np.abs(comp) > tol * np.max(np.abs(comp)))
                far = max(far, int(np.max(np.abs(above - n // 2))))
        if far < n // 2 - 2:
            return far + 1
        n *= 2


#: agreement of consecutive cars that accepts ``train_reduction="auto"`` (relative)
TRAIN_TOL = 1e-3
#: track before the first sleeper the last axle starts at, beyond the vehicle's length [m]
LEAD_IN_CLEAR = 30.0
#: track after the last sleeper the last axle ends at [m]
LEAD_OUT = 6.0


def axle_span(vehicle) -> float:
    """Distance from the first to the last axle of a vehicle [m] (0 for the 1/8 car)."""
    return float(np.max(vehicle.axle_offsets)) if hasattr(vehicle, "axle_offsets") else 0.0


def wheel_range(length: float, span: float = 0.0, lead_in: float | None = None,
                lead_out: float = LEAD_OUT) -> tuple:
    """Rail positions a wheel of a pass of :func:`simulate_pass` touches [m].

    Parameters
    ----------
    length : float
        Section length, first to last sleeper [m].
    span : float
        Distance from the first to the last axle of the vehicle [m] (:func:`axle_span`).
    lead_in, lead_out : float
        As in :func:`simulate_pass` (default lead-in ``LEAD_IN_CLEAR + span``).

    Returns
    -------
    (start, end) : tuple of float
        From the last axle's start, ``lead_in`` before the first sleeper, to the leading axle's
        end, ``lead_out + span`` after the last sleeper [m]: the range a rail irregularity must
        cover.
    """
    if lead_in is None:
        lead_in = LEAD_IN_CLEAR + span
    return -float(lead_in), float(length) + lead_out + span


def simulate_pass(track: Track, vehicle, speed: float, dt: float = 1e-4,
                  roughness=None, *, coupling: str = "condensed", window: int | None | str = "auto",
                  lead_in: float | None = None, lead_out: float = LEAD_OUT, tol: float = 1e-9,
                  history_sleepers=None, train_reduction: str | float = "auto") -> PassResult:
    """Run one vehicle pass at constant speed over the track.

    The paper's model (the 1/8-car :class:`~railvti.Vehicle` on linear supports) runs on the
    kernel of this module; tensionless supports (``Track(supports="tensionless")``) and vehicles
    with several wheels run on the general kernel of :mod:`railvti.window`, which for the
    paper's model agrees with this one to rounding (a single car on linear supports on that
    module's single-window kernel, the general kernel's results to rounding; ``info["kernel"]``
    says which ran).

    Parameters
    ----------
    track : Track
        Its ``rail_irregularity`` (if any) is seen by every wheel.
    vehicle : Vehicle
    speed : float
        Vehicle speed [m/s], towards increasing position.
    dt : float
        Time step [s] (1e-4 s in the paper; results are converged from 2e-4 to 5e-5 s).
    roughness : callable or None
        A further rail-surface height ``r(x)`` [m] at wheel position ``x`` [m], positive up (a
        dip is negative), for this pass only; added to the track's rail irregularity. Called once
        with the array of all positions of all wheels (it must accept an array, e.g. built from
        numpy functions or :func:`numpy.interp`); a
        :class:`~railvti.RailIrregularity` can be given.
    coupling : {"condensed", "cross"}
        Exact condensed contact solve (default, faster) or the paper's cross-iteration (the
        paper's model only).
    window : int, None or "auto"
        Sleepers kept either side of the wheel (see module notes); ``"auto"`` uses
        :func:`default_window`. ``None`` integrates the whole padded track every step (a cost
        per step proportional to the track length): a reference for short tracks.
    lead_in, lead_out : float
        Track before the first and after the last sleeper [m]. The vehicle starts on the lead-in
        in static equilibrium, its last axle ``lead_in`` before the first sleeper (so the whole
        vehicle stands on the lead-in, and a vehicle longer than the lead-in is refused), and
        the pass ends when its last axle is ``lead_out`` past the last sleeper. Default lead-in:
        30 m plus the distance between the first and the last axle (30 m for the 1/8 car), so
        the start-up transient (a small one, from the missing dynamic part) dies out before the
        section. The track is padded by repeating the end sleepers over these lengths plus the
        window.
    tol : float
        Cross-iteration tolerance on ``|dP| / P_static`` (the condensed solve is exact).
    history_sleepers : array_like of int, optional
        Section sleeper indices whose full force history is recorded.
    train_reduction : {"auto", "off"} or float
        ``"auto"``: identical cars of a :class:`~railvti.Train` are computed once
        (docs/theory.md, "Moving window", "Identical cars"). In the longest row of identical
        cars (same car, same gaps) every interior car meets each point of the track in the same
        configuration, so its forces repeat. The pass runs a shorter train, with the row cut to
        ``K`` cars (3, then 4, 5, ...): the leading car, one repeated car and the tail; it is
        accepted when the bogies of the repeated car's neighbours that face it (the rear one of
        the car ahead, the front one of the car behind) agree with the repeated car's own to
        ``1e-3`` (each axle's peak sleeper forces, relative to the mean peak sleeper force, and
        its largest contact force on the section, relative to itself). The repeated car then
        stands for all interior cars of the row: ``axle_peak_sleeper_force`` (and so the load
        cycles a settlement law counts), ``axle_offsets`` and ``axle_loads`` have a row for
        every axle of the train, the repeated ones copies of the simulated car's;
        ``contact_force`` and ``wheel_displacement`` are the simulated train's
        (``contact_axles``). Lead-in and lead-out are those of the simulated train (a given
        ``lead_in`` keeps its clearance beyond the train). Rows of fewer than five
        cars, a history request or no agreement up to the whole row run every axle.
        ``info["train_reduction"]`` says what was simulated, what was repeated and how often,
        the agreement reached and the attempts. ``"off"``: every axle simulated. A number in
        (0, 0.1): ``"auto"`` with that agreement in place of 1e-3.

    Returns
    -------
    PassResult

    References
    ----------
    .. [1] docs/theory.md, "Time integration: Newmark", "Coupling the vehicle and the track",
       "Moving window" and "Supports".
    .. [2] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE Part F
       (2021), DOI 10.1177/09544097211024803, eqs. (1)-(18).
    .. [3] N. M. Newmark, "A method of computation for structural dynamics", J. Eng. Mech. Div.
       ASCE 85 (1959) 67-94, DOI 10.1061/JMCEA3.0000098.
    """
    train_tol = TRAIN_TOL
    if isinstance(train_reduction, (float, np.floating)) and not isinstance(train_reduction, bool):
        if not (np.isfinite(train_reduction) and 0.0 < train_reduction < 0.1):
            raise ValueError(f"train_reduction = {train_reduction!r}: a number must be in (0, 0.1) (the "
                             "relative agreement of the bogies next to the repeated car that accepts "
                             "the reduction)")
        train_tol, train_reduction = float(train_reduction), "auto"
    elif train_reduction not in ("auto", "off"):
        raise ValueError(f"train_reduction = {train_reduction!r}: allowed are 'auto', 'off' or a number in "
                         "(0, 0.1) (the agreement of consecutive cars)")
    check_positive("speed", speed, unit="m/s")
    check_positive("dt", dt, unit="s")
    check_plausible("speed", "speed", speed)
    if coupling not in ("condensed", "cross"):
        raise ValueError(f"coupling = {coupling!r}: allowed are 'condensed' and 'cross'")
    span = axle_span(vehicle)
    if lead_in is None:
        lead_in = LEAD_IN_CLEAR + span
    if not (np.isfinite(lead_in) and lead_in >= 0 and np.isfinite(lead_out) and lead_out >= 0):
        raise ValueError(f"lead_in = {lead_in!r}, lead_out = {lead_out!r}: must be finite and >= 0 m")
    if lead_in < span:
        raise ValueError(f"lead_in = {lead_in!r} m: the vehicle is {span:g} m long from its first to its last "
                         f"axle and must start on the lead-in; give lead_in >= {span:g} m (default {span + LEAD_IN_CLEAR:g} m)")
    l = track.spacing
    if speed * dt > 0.5 * l:
        raise ValueError(f"speed * dt = {speed * dt:.3g} m: the wheel must move less than half a sleeper "
                         f"spacing ({0.5 * l} m) per step; reduce dt")
    check_plausible("dt", "dt", dt)
    if window == "auto" and track.two_layer is not None:
        from .twolayer import two_layer_window
        window = two_layer_window(track)
    elif window == "auto":
        window = default_window(track, _largest_wheel_load(vehicle)) if track.tensionless else default_window(track)
    elif window is not None:
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 2:
            raise ValueError(f"window = {window!r}: must be an integer >= 2 (sleepers either side of "
                             "the wheel), None (whole track) or 'auto'")
        window = int(window)
    hist_idx = None
    if history_sleepers is not None:
        hist_idx = np.asarray(history_sleepers, dtype=np.int64).ravel()
        if hist_idx.size and (hist_idx.min() < 0 or hist_idx.max() >= track.n_sleepers):
            raise ValueError(f"history_sleepers: indices must be in 0..{track.n_sleepers - 1}, got "
                             f"{hist_idx.min()}..{hist_idx.max()}")
    offsets = np.asarray(vehicle.axle_offsets, float)
    if offsets.size > 1 and np.min(np.diff(offsets)) < l:
        i = int(np.argmin(np.diff(offsets)))
        raise ValueError(f"axle_offsets: axles {i} and {i + 1} are {offsets[i + 1] - offsets[i]:.3g} m apart, "
                         f"less than a sleeper bay ({l} m); the model needs them at least one sleeper "
                         f"spacing apart")
    paper_model = isinstance(vehicle, Vehicle) and not track.tensionless
    if not paper_model and coupling == "cross":
        raise ValueError("coupling = 'cross': the paper's cross-iteration is implemented for its own "
                         "model (the 1/8 car on linear supports); use coupling='condensed'")
    args = (track, vehicle, speed, dt, roughness, window, lead_in, lead_out, hist_idx)
    if track.two_layer is not None:
        from .twolayer import two_layer_pass
        if coupling == "cross":
            raise ValueError("coupling = 'cross': two-layer supports use the condensed contact solve")
        return two_layer_pass(*args)
    if paper_model:
        return _paper_pass(*args, coupling=coupling, tol=tol)
    if isinstance(vehicle, Train):
        why = ("off" if train_reduction == "off" else
               "history_sleepers requested (histories need every axle)" if hist_idx is not None else None)
        res = None
        if not why:
            res, why = _reduced_train_pass(track, vehicle, speed, dt, roughness, window, lead_in, lead_out,
                                           train_tol)
        if res is not None:
            return res
        res = _general_pass(*args)
        res.info["train_reduction"] = dict(mode=train_reduction, cars=len(vehicle.cars),
                                           simulated_cars=len(vehicle.cars), reason=why)
        return res
    return _general_pass(*args)


def _identical_run(train):
    """``(first, stop)``: the longest row of identical cars of a train with equal gaps."""
    cars, gaps = train.cars, train.gaps
    best, i = (0, 1), 0
    while i < len(cars):
        j = i + 1
        while j < len(cars) and cars[j] == cars[i] and (j == i + 1 or gaps[j - 1] == gaps[i]):
            j += 1
        if j - i > best[1] - best[0]:
            best = (i, j)
        i = j
    return best


def _car_axles(train):
    """First axle index of each car of a train, and the total."""
    return np.cumsum([0] + [len(c.axle_offsets) for c in train.cars])


def _reduced_train_pass(track, train, speed, dt, roughness, window, lead_in, lead_out, train_tol):
    """The pass of a train with its identical interior cars computed once (see
    :func:`simulate_pass`, ``train_reduction``) and None, or None and why no reduction holds."""
    i, j = _identical_run(train)
    n_run = j - i
    span = axle_span(train)
    attempts = []
    K = 3
    while n_run >= K + 2:
        cars = train.cars[:i] + train.cars[i:i + K] + train.cars[j:]
        gaps = train.gaps[:i + K - 1] + train.gaps[j - 1:]
        sim = Train(cars, gaps, name=train.name)
        sim_span = axle_span(sim)
        li = LEAD_IN_CLEAR + sim_span if lead_in is None else lead_in - span + sim_span
        res = _general_pass(track, sim, speed, dt, roughness, window, li, lead_out, None)
        rep = i + K - 2  # the repeated car, in the simulated train, between two cars of the row
        first = _car_axles(sim)
        agree = _facing_agreement(res, first, rep)
        attempts.append(dict(row_cars=K, agreement=agree))
        if agree <= train_tol:
            break
        K += 1
    else:
        return None, (f"no agreement to train_tol = {train_tol:g} before the whole row ({attempts})"
                      if attempts else "no row of 5 identical cars")
    # every car of the train -> the simulated car that stands for it
    source_car = [c if c < rep else rep if c < j - 1 else c - (n_run - K) for c in range(len(train.cars))]
    first_full = _car_axles(train)
    axle_source = np.concatenate([np.arange(first[sc], first[sc + 1]) for sc in source_car])
    contact_axles = np.array([int(np.flatnonzero(axle_source == col)[0]) for col in range(first[-1])])
    info = dict(res.info)
    info["train_reduction"] = dict(
        mode="auto", cars=len(train.cars), simulated_cars=len(sim.cars), row=(i, j),
        repeated_cars=(rep, j - 2), multiplicity=n_run - K + 1, compared_cars=(rep - 1, rep + 1),
        agreement=attempts[-1]["agreement"], train_tol=train_tol, attempts=attempts,
        axle_source=axle_source, simulated_axles=int(first[-1]), axles=int(first_full[-1]),
        simulated_offsets=np.asarray(sim.axle_offsets, float), simulated_axle_loads=res.axle_loads)
    return replace(res, axle_peak_sleeper_force=res.axle_peak_sleeper_force[axle_source],
                   axle_offsets=np.asarray(train.axle_offsets, float), axle_loads=res.axle_loads[axle_source],
                   contact_axles=contact_axles, info=info), None


def _facing_agreement(res, first, rep):
    """How far the repeated car ``rep`` of a reduced train's pass is from an interior car: the
    largest difference between the bogie of each neighbour that faces it and the same bogie of
    ``rep``.

    The neighbours' facing bogies (the rear one of the car ahead, the front one of the car
    behind) couple to ``rep`` through the rail across its couplings; each is moved by the car
    beyond its neighbour only through its own car body. Where those bogies agree with ``rep``'s
    own, the neighbours move like interior cars at ``rep``, and so does ``rep``. Per axle: the
    peak sleeper forces relative to the mean peak sleeper force, and the largest contact force
    relative to itself."""
    n = first[rep + 1] - first[rep]
    half = (n + 1) // 2  # the leading (trailing) bogie's axles: the first (last) half of the car's
    F, P = res.axle_peak_sleeper_force, res.axle_peak_contact_force
    mean_peak = float(np.mean(res.peak_sleeper_force))
    worst = 0.0
    for other, own in ((first[rep] - half, first[rep + 1] - half),  # rear bogies: the car ahead's, rep's
                       (first[rep + 1], first[rep])):  # front bogies: the car behind's, rep's
        a, b = np.arange(other, other + half), np.arange(own, own + half)
        worst = max(worst, float(np.max(np.abs(F[a] - F[b]))) / mean_peak,
                    float(np.max(np.abs(P[a] - P[b]) / P[b])))
    return worst


def _largest_wheel_load(vehicle) -> float:
    """The largest static wheel load of a vehicle [N]."""
    if isinstance(vehicle, Vehicle):
        return vehicle.static_wheel_load
    return float(np.max(vehicle.static_wheel_loads))


def _irregularity(track, roughness, x):
    """Rail-surface height [m] at the wheel positions ``x``: the track's rail irregularity plus
    the pass's ``roughness`` (either may be absent)."""
    irr = track.rail_irregularity
    if irr is None and roughness is None:
        return np.zeros(x.shape)
    if irr is not None:
        irr.check_covers(float(np.min(x)), float(np.max(x)), what="the pass (lead-in to lead-out)")
        r = np.asarray(irr(x), dtype=float)
        if roughness is not None:
            r = r + _evaluate_roughness(roughness, x)
        return r
    return _evaluate_roughness(roughness, x)


def _newmark_vehicle(M, C, K, F, dt):
    """A vehicle block's Newmark step free of contact forces, ``z_free = zc + Az z + Av z' +
    Aa z''``, and the inverse effective matrix (its columns are the responses to unit loads)."""
    b, gm = NEWMARK_BETA, NEWMARK_GAMMA
    a0c, a1c, a2c = 1.0 / (b * dt * dt), gm / (b * dt), 1.0 / (b * dt)
    a3c, a4c, a5c = 1.0 / (2.0 * b) - 1.0, gm / b - 1.0, dt / 2.0 * (gm / b - 2.0)
    inv = np.linalg.inv(K + a0c * M + a1c * C)
    return inv @ F, inv @ (a0c * M + a1c * C), inv @ (a2c * M + a4c * C), inv @ (a3c * M + a5c * C), inv


def _paper_pass(track, vehicle, speed, dt, roughness, window, lead_in, lead_out, hist_idx, *,
                coupling, tol):
    """The paper's model: one wheel of the 1/8 car on linear supports (:func:`_pass_kernel`)."""
    l = track.spacing
    # Padding: the wheel's whole window must stay on track while the wheel travels the lead-in
    # and lead-out, and the static state needs continuous track beyond the window as well.
    extra = (window if window is not None else 0) + padding_nodes(10.0, l) + 2
    n_before = padding_nodes(lead_in, l) + extra
    n_after = padding_nodes(lead_out, l) + extra
    k, c, h = padded(track, n_before, n_after)
    n_nodes = k.size
    rail = track.rail
    a0 = unloaded_state(k, h, rail, l)
    static_force = k * (a0[0::2] + h)

    # time grid: wheel from -lead_in to the last sleeper + lead_out
    x_start = -lead_in
    x_end = track.length + lead_out
    n_steps = int(np.floor((x_end - x_start) / (speed * dt) + 1e-9))
    rough = _irregularity(track, roughness, x_start + speed * dt * np.arange(n_steps + 1))

    # vehicle Newmark step as z_free = zc + Az z + Av z' + Aa z'' (free of the contact force),
    # plus P zu for the contact force P (it acts upward on the wheel)
    mv, cv, kv = vehicle.matrices()
    b, gm = NEWMARK_BETA, NEWMARK_GAMMA
    a0c, a1c = 1.0 / (b * dt * dt), gm / (b * dt)
    zc, Az, Av, Aa, kv_eff_inv = _newmark_vehicle(mv, cv, kv, vehicle.gravity_load(), dt)
    zu = -kv_eff_inv[:, 2].copy()
    Gc = hertz_coefficient(vehicle.wheel_radius)
    P0 = vehicle.static_wheel_load

    # window geometry: free nodes [start, start + nw) with the wheel's bay at offset `window`
    x_nodes0 = -n_before * l  # position of padded node 0
    e0 = int(np.floor((x_start - x_nodes0) / l + 1e-12))
    if window is None:
        start0, nw = 0, n_nodes
    else:
        start0, nw = e0 - window, 2 * window + 2

    # initial static equilibrium with the wheel at x_start (window clamped outside)
    xi0 = (x_start - x_nodes0) / l - e0
    Kst = _window_rail_stiffness(nw, rail, l)
    Kst[0, 0::2] += k[start0:start0 + nw]
    f = np.zeros(2 * nw)
    loc = 2 * (e0 - start0)
    f[loc:loc + 4] = P0 * hermite(xi0, l)
    u0 = solveh_banded(Kst, f, lower=True)
    wr0 = hermite(xi0, l) @ (a0[2 * e0:2 * e0 + 4] + u0[loc:loc + 4])
    zw0 = wr0 - rough[0] + Gc * P0 ** (2.0 / 3.0)
    z0 = vehicle.static_offsets() + zw0

    hist_nodes = np.zeros(0, np.int64) if hist_idx is None else hist_idx + n_before
    out = _pass_kernel(
        (k, c, static_force, a0, node_blocks(rail, l, a0c, a1c)),
        (l, x_nodes0, dt, speed, x_start, n_steps),
        (window is not None, start0, nw, u0[0::2].copy(), u0[1::2].copy()),
        (z0, zc, Az, Av, Aa, zu, Gc, P0),
        (rough, coupling == "cross", tol, hist_nodes))
    P, zw, peak, hist, iters, position, time = out
    sec = slice(n_before, n_before + track.n_sleepers)
    return PassResult(
        time=time, position=position, contact_force=P,
        peak_sleeper_force=peak[sec].copy(), static_sleeper_force=static_force[sec].copy(),
        sleeper_positions=track.positions, wheel_displacement=zw,
        sleeper_force_history=hist if hist_idx is not None else None,
        history_sleepers=hist_idx,
        axle_peak_sleeper_force=peak[None, sec].copy(), axle_offsets=np.zeros(1), axle_loads=np.array([P0]),
        info=dict(window=window, padding=(n_before, n_after), coupling=coupling, dt=dt, speed=speed,
                  n_steps=n_steps, iterations=int(iters), lead_in=lead_in, lead_out=lead_out,
                  newmark=(b, gm), kernel="paper", supports=track.supports))


def axle_clusters(offsets, window: int, spacing: float) -> list:
    """Group axles into clusters that share one moving window (see :mod:`railvti.window`).

    ``offsets``: distances behind the leading axle [m], increasing. Neighbouring axles closer
    than ``(2 window + 4)`` sleeper spacings share a window: their windows of ``window``
    sleepers either side would otherwise come within two sleepers of each other, and windows
    must never overlap (the margin covers the rounding of positions to bays). Returns a list of
    ``(first, stop)`` axle index ranges.
    """
    o = np.asarray(offsets, float)
    gap = (2 * window + 4) * spacing
    clusters, first = [], 0
    for a in range(1, o.size):
        if o[a] - o[a - 1] >= gap:
            clusters.append((first, a))
            first = a
    clusters.append((first, o.size))
    return clusters


def _general_pass(track, vehicle, speed, dt, roughness, window, lead_in, lead_out, hist_idx):
    """Tensionless supports and/or several wheels: the kernel of :mod:`railvti.window`."""
    l = track.spacing
    rail = track.rail
    blocks = vehicle.blocks()
    offsets = np.concatenate([np.asarray(bk[5], float) for bk in blocks])
    if np.any(np.diff(offsets) <= 0):
        raise ValueError(f"axle offsets {offsets.tolist()} m: must be increasing (axles behind the "
                         "leading one)")
    n_ax = offsets.size
    o_last = float(offsets[-1])
    W = window if window is not None else 0
    extra = W + padding_nodes(10.0, l) + 2
    n_before = padding_nodes(lead_in, l) + extra
    n_after = padding_nodes(lead_out + o_last, l) + extra
    k, c, h = padded(track, n_before, n_after)
    n_nodes = k.size
    a0 = unloaded_state(k, h, rail, l, supports=track.supports)
    d = a0[0::2] + h
    static_force = support_force(k, d, track.supports)

    x_start = o_last - lead_in  # the leading axle; the last one starts lead_in before the section
    x_end = track.length + lead_out + o_last  # the last axle leaves the section by lead_out
    n_steps = int(np.floor((x_end - x_start) / (speed * dt) + 1e-9))
    if track.rail_irregularity is None and roughness is None:
        rough = np.zeros((1, n_ax))  # a smooth rail: one row for every step (saves 8 B per axle-step)
    else:
        x_lead = x_start + speed * dt * np.arange(n_steps + 1)
        rough = _irregularity(track, roughness, x_lead[:, None] - offsets[None, :])

    # vehicle blocks: Newmark matrices, wheels, static wheel loads
    nbd = max(bk[0].shape[0] for bk in blocks)
    nblk = len(blocks)
    z0 = np.zeros((nblk, nbd))
    zc = np.zeros((nblk, nbd))
    Az = np.zeros((nblk, nbd, nbd))
    Av = np.zeros((nblk, nbd, nbd))
    Aa = np.zeros((nblk, nbd, nbd))
    nwb = max(len(bk[4]) for bk in blocks)
    zu = np.zeros((nblk, nbd, nwb))
    blk = np.zeros(n_ax, np.int64)
    wdof = np.zeros(n_ax, np.int64)
    loc = np.zeros(n_ax, np.int64)
    bax = np.zeros((nblk, nwb), np.int64)
    nbax = np.zeros(nblk, np.int64)
    Gc = np.zeros(n_ax)
    P0 = np.zeros(n_ax)
    a = 0
    statics = []
    for b, (M, Cv, K, F, wdofs, _, radii) in enumerate(blocks):
        nb_ = M.shape[0]
        zc[b, :nb_], Az[b, :nb_, :nb_], Av[b, :nb_, :nb_], Aa[b, :nb_, :nb_], inv = _newmark_vehicle(M, Cv, K, F, dt)
        wd = np.asarray(wdofs, np.int64)
        free = np.setdiff1d(np.arange(nb_), wd)
        Pw = _static_wheel_loads(M, Cv, K, F, wd)
        statics.append((free, wd, K, F))
        for i, dof in enumerate(wd):
            blk[a], wdof[a], loc[a] = b, dof, i
            bax[b, i] = a
            zu[b, :nb_, i] = -inv[:, dof]
            Gc[a] = hertz_coefficient(radii[i])
            P0[a] = Pw[i]
            a += 1
        nbax[b] = wd.size
    if np.any(P0 <= 0):
        raise ValueError(f"static wheel loads {np.round(P0, 1).tolist()} N: every wheel must carry load")

    # windows: clusters of axles, each window from W nodes behind its last axle's bay to W ahead
    # of its first axle's bay (+1 node for the bay itself)
    x_nodes0 = -n_before * l
    if window is None:
        clusters = [(0, n_ax)]
    else:
        clusters = axle_clusters(offsets, W, l)
    nwin = len(clusters)
    wstart = np.zeros(nwin, np.int64)
    wn = np.zeros(nwin, np.int64)
    wspan = np.zeros(nwin, np.int64)
    wax0 = np.array([cl[0] for cl in clusters], np.int64)
    wax1 = np.array([cl[1] for cl in clusters], np.int64)
    for w, (a0_, a1_) in enumerate(clusters):
        if window is None:
            wstart[w], wn[w], wspan[w] = 0, n_nodes, 0
        else:
            span = int(np.ceil((offsets[a1_ - 1] - offsets[a0_]) / l - 1e-9))
            e_lead = int(np.floor((x_start - offsets[a0_] - x_nodes0) / l + 1e-12))
            wspan[w] = span
            wstart[w] = e_lead - W - span
            wn[w] = 2 * W + 2 + span
    W_kernel = W if window is not None else n_nodes  # the whole track never moves
    nmax = int(wn.max())
    vmax = (nmax + 7) // 8 * 8
    u0d = np.zeros((nwin, vmax))
    u0r = np.zeros((nwin, vmax))

    # static equilibrium of track and vehicle with the wheels at their start (windows held
    # at the unloaded state beyond their ends)
    rail_band = assemble_rail_band(element_stiffness(rail.EI, l), n_nodes)
    zw0 = np.zeros(n_ax)
    for w in range(nwin):
        lo, nw = int(wstart[w]), int(wn[w])
        ab = rail_band[:, 2 * lo:2 * (lo + nw)].copy()
        for dd in range(1, ab.shape[0]):
            ab[dd, 2 * nw - dd:] = 0.0
        f = np.zeros(2 * nw)
        for a in range(wax0[w], wax1[w]):
            sa = (x_start - offsets[a] - x_nodes0) / l
            e = int(np.floor(sa + 1e-12))
            f[2 * (e - lo):2 * (e - lo) + 4] += P0[a] * hermite(sa - e, l)
        if track.tensionless:
            u, _ = solve_static(ab, k[lo:lo + nw], d[lo:lo + nw], static_force[lo:lo + nw], f)
        else:
            ab[0, 0::2] += k[lo:lo + nw]
            u = solveh_banded(ab, f, lower=True)
        u0d[w, :nw], u0r[w, :nw] = u[0::2], u[1::2]
        for a in range(wax0[w], wax1[w]):
            sa = (x_start - offsets[a] - x_nodes0) / l
            e = int(np.floor(sa + 1e-12))
            N = hermite(sa - e, l)
            wr0 = N @ (a0[2 * e:2 * e + 4] + u[2 * (e - lo):2 * (e - lo) + 4])
            zw0[a] = wr0 - rough[0, a] + Gc[a] * P0[a] ** (2.0 / 3.0)
    for b, (free, wd, K, F) in enumerate(statics):
        zwb = zw0[bax[b, :nbax[b]]]
        z0[b, wd] = zwb
        z0[b, free] = np.linalg.solve(K[np.ix_(free, free)], F[free] - K[np.ix_(free, wd)] @ zwb)

    b_, gm = NEWMARK_BETA, NEWMARK_GAMMA
    a0c, a1c = 1.0 / (b_ * dt * dt), gm / (b_ * dt)
    hist_nodes = np.zeros(0, np.int64) if hist_idx is None else hist_idx + n_before
    # several wheels in one window on one vehicle, linear supports (a single car): the same
    # step, written for that case (window.single_window_kernel, the general kernel's results
    # to rounding); one wheel on linear supports is the paper's model, on its own kernel
    single_window = (not track.tensionless and n_ax > 1 and nwin == 1 and nblk == 1
                     and nbd <= CAR_LANES)
    kernel = single_window_kernel if single_window else general_kernel
    # The kernel's outputs as views of one buffer, so that malloc serves the next pass from the
    # memory this one frees: separate arrays of 3-12 MB were mapped afresh for each pass of a
    # car and faulted in page by page (4 % of its cost). The buffer comes from numba's
    # allocator, not numpy's: numpy advises the kernel to back arrays over 4 MB with huge
    # pages, and where the kernel compacts memory to find them (defrag=madvise) that cost a
    # ten-car train more system time than the faults it saves (3 %).
    ns = n_steps + 1
    widths = np.cumsum([0, n_ax, n_ax, hist_nodes.size, 1, 1]) * ns
    buf = _empty(int(widths[-1]))
    out = tuple(buf[lo:hi].reshape(ns, -1) for lo, hi in zip(widths[:3], widths[1:4]))
    out += (buf[widths[3]:widths[4]], buf[widths[4]:])
    P, zw, peak_ax, hist, stats, position, time = kernel(
        (k, c, static_force, d, a0), node_blocks(rail, l, a0c, a1c),
        (l, x_nodes0, dt, speed, x_start, n_steps, W_kernel),
        (wstart, wn, wspan, wax0, wax1, u0d, u0r),
        (offsets, rough, Gc, P0),
        (z0, zc, np.ascontiguousarray(Az.transpose(0, 2, 1)), np.ascontiguousarray(Av.transpose(0, 2, 1)),
         np.ascontiguousarray(Aa.transpose(0, 2, 1)), zu, blk, wdof, loc, bax, nbax),
        (track.tensionless, hist_nodes, response_reach(rail, l, dt)), out)
    sec = slice(n_before, n_before + track.n_sleepers)
    axle_peak = peak_ax[:, sec].copy()
    single = n_ax == 1
    return PassResult(
        time=time, position=position, contact_force=P[:, 0].copy() if single else P,
        peak_sleeper_force=axle_peak.max(axis=0), static_sleeper_force=static_force[sec].copy(),
        sleeper_positions=track.positions, wheel_displacement=zw[:, 0].copy() if single else zw,
        sleeper_force_history=hist if hist_idx is not None else None, history_sleepers=hist_idx,
        axle_peak_sleeper_force=axle_peak, axle_offsets=offsets, axle_loads=P0,
        info=dict(window=window, padding=(n_before, n_after), coupling="condensed", dt=dt, speed=speed,
                  n_steps=n_steps, iterations=int(stats[3]), lead_in=lead_in, lead_out=lead_out,
                  newmark=(b_, gm), kernel=kernel.__name__.removesuffix("_kernel").replace("_", "-"),
                  supports=track.supports, windows=nwin,
                  active_set_rounds=int(stats[0]), max_rounds_per_step=int(stats[1]),
                  resting_events=int(stats[2]), gauss_seidel_steps=int(stats[4])))


@nb.njit(cache=True)
def _empty(n):
    """``np.empty(n)`` from numba's allocator (plain malloc, no huge-page advice)."""
    return np.empty(n)


def _evaluate_roughness(roughness, position):
    if not callable(roughness):
        raise TypeError("roughness must be a callable r(x) returning the rail surface height [m]")
    r = np.asarray(roughness(position), dtype=float)
    if r.shape != position.shape:
        raise ValueError(f"roughness(x) returned shape {r.shape} for positions of shape {position.shape}: "
                         "it must accept an array of positions and return one height per position")
    bad = ~np.isfinite(r)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"roughness({position[i]:.3f} m) = {r[i]!r}: must be finite")
    return r


# ----------------------------------------------------------------------------- kernel
# Fused multiply-add only (no reassociation, banded.FAST): the step is a chain of dependent sums,
# and an FMA halves its latency while keeping results independent of the compiler's
# vectorisation choices. The step's helpers are inlined by numba itself (inline="always"): LLVM then optimises the step
# as one piece (15-20 % faster), and the compiled step is the same whether or not the helpers'
# own compiled code was found in numba's cache.
_FAST = FAST
# The window's state is stored node-wise (displacement and rotation in separate arrays) with one
# always-zero node on either side, so the three-node stencils of the predictor need no boundary
# branches and the loops over nodes vectorise.


@nb.njit(cache=True, nogil=True)
def _factor_window(a_rail, B, k, c, a1c, start, a00, sinv, qr):
    """Factorise the window's effective matrix ``K + a0 M + a1 C`` with its first node at ``start``."""
    for j in range(a00.shape[0]):
        a00[j] = a_rail[0] + k[start + j] + a1c * c[start + j]
    twisted_factor(a00, a_rail[1], a_rail[2], B, sinv, qr)


@nb.njit(cache=True, nogil=True)
def _unit_responses(sinv, qr, jb, gd, gr, rd, rr, gb):
    """Window response to unit loads on the four DOFs of the wheel's bay (nodes ``jb``, ``jb+1``):
    ``gd[m], gr[m]`` node-wise, and ``gb[m, m']`` its value at the bay's DOF ``m'``."""
    n = sinv.shape[1]
    for m in range(4):
        for j in range(n):
            rd[j] = 0.0
            rr[j] = 0.0
        node = jb + m // 2
        if m % 2 == 0:
            rd[node] = 1.0
        else:
            rr[node] = 1.0
        twisted_solve(sinv, qr, rd, rr, gd[m], gr[m], n)
    for m in range(4):
        gb[m, 0] = gd[m, jb]
        gb[m, 1] = gr[m, jb]
        gb[m, 2] = gd[m, jb + 1]
        gb[m, 3] = gr[m, jb + 1]


@nb.njit(cache=True, nogil=True, fastmath=_FAST)
def _pass_kernel(track, geometry, window, vehicle, options):
    """One pass of the paper's model (module notes): the 1/8 car's wheel on linear supports.

    Arguments, grouped:

    ``track = (k, c, static_force, a0, blocks)``
        padded support stiffness [N/m] and damping [N s/m], the unloaded support force [N]
        and DOF vector ``a0`` [m, rad], the rail's node blocks (:func:`node_blocks`);
    ``geometry = (l, x_nodes0, dt, speed, x_start, n_steps)``
        sleeper spacing [m], position of padded node 0 [m], time step [s], speed [m/s], the
        wheel's start [m], number of steps;
    ``window = (windowed, start, nw, u0d, u0r)``
        whether the window moves, its first node and node count, and the static perturbation
        (deflection, rotation) of its nodes at the start;
    ``vehicle = (z0, zc, Az, Av, Aa, zu, Gc, P0)``
        initial state, the Newmark matrices of the free vehicle step (``z_free = zc + Az z +
        Av z' + Aa z''``) and its response ``zu`` to a unit contact force, Hertz coefficient,
        static wheel load [N];
    ``options = (rough, cross, tol, hist_nodes)``
        rail irregularity at each step [m], cross-iteration instead of the condensed solve and
        its tolerance, padded nodes whose force history is recorded.

    Returns ``(P, z_w, peak, hist, iterations, position, time)``.
    """
    k, c, static_force, a0, blocks = track
    l, x_nodes0, dt, speed, x_start, n_steps = geometry
    windowed, start, nw, u0d, u0r = window
    z0, zc, Az, Av, Aa, zu, Gc, P0 = vehicle
    rough, cross, tol, hist_nodes = options
    gamma = NEWMARK_GAMMA
    a0c, a1c, a2c, a3c, a4c, a5c = newmark_constants(dt)
    window = (nw - 2) // 2  # offset of the wheel's bay inside the window (when windowed)

    # constant node blocks (see simulate_pass): mass and rail-stiffness diagonal blocks
    # (00, 01, 11) and couplings to the next node (row-major), the effective matrix's rail
    # diagonal block and coupling, Rayleigh factors
    Mg, Mc, Kg, Kc, a_rail, Bc, p, q = blocks
    B = Bc.reshape(2, 2)

    # Node-wise window state, one always-zero node either side: index j + 1 is window node j.
    # Y, Z: the node parts of the next step's effective load (see _newmark_update).
    # The vectorised loops run over nv >= nw nodes, a multiple of the vector width: the extra
    # nodes have no stiffness, no load and no unit response, so they stay exactly zero.
    nv = (nw + 7) // 8 * 8
    npd = nv + 2
    ud = np.zeros(npd)
    ur = np.zeros(npd)
    ud[1:nw + 1] = u0d
    ur[1:nw + 1] = u0r
    vd = np.zeros(npd)
    vr = np.zeros(npd)
    ad = np.zeros(npd)
    ar = np.zeros(npd)
    Yd = np.zeros(npd)
    Yr = np.zeros(npd)
    Zd = np.zeros(npd)
    Zr = np.zeros(npd)
    # the window's supports and sleeper-force peaks, copied so the hot loops index contiguously
    kw = np.zeros(nv)
    cw = np.zeros(nv)
    sw = np.zeros(nv)
    kw[:nw] = k[start:start + nw]
    cw[:nw] = c[start:start + nw]
    sw[:nw] = static_force[start:start + nw]
    peak = static_force.copy()
    pw = sw.copy()
    rd = np.zeros(nv)   # effective load
    rr = np.zeros(nv)
    fd = np.zeros(nv)   # free response (no contact force)
    fr = np.zeros(nv)
    td = np.zeros(nv)   # new displacement
    tr = np.zeros(nv)
    sd = np.zeros(nv)   # cross-iteration: trial load
    sr = np.zeros(nv)
    a00 = np.empty(nw)
    sinv = np.empty((3, nw))
    qr = np.empty((4, nw))
    gd = np.zeros((4, nv))
    gr = np.zeros((4, nv))
    gb = np.zeros((4, 4))
    _factor_window(a_rail, B, k, c, a1c, start, a00, sinv, qr)
    jb_resp = -1  # bay whose unit responses gd, gr hold

    z = z0.copy()
    zd = np.zeros(3)
    zdd = np.zeros(3)
    zfree = np.empty(3)

    P = np.empty(n_steps + 1)
    position = np.empty(n_steps + 1)  # filled here rather than by numpy: a pass's fixed cost
    time = np.empty(n_steps + 1)
    zw_hist = np.empty(n_steps + 1)
    P[0] = P0
    position[0] = x_start
    time[0] = 0.0
    zw_hist[0] = z[2]
    nh = hist_nodes.shape[0]
    hist = np.empty((n_steps + 1, nh))
    total_iter = 0

    for j in range(nw):
        pw[j] = max(pw[j], sw[j] + kw[j] * ud[j + 1]) + 0.0
    for m in range(nh):
        g = hist_nodes[m]
        if g >= start and g < start + nw:
            hist[0, m] = static_force[g] + k[g] * ud[g - start + 1]
        else:
            hist[0, m] = static_force[g]

    Pn = P0
    tn = np.sqrt(Gc * P0 ** (2.0 / 3.0) / Gc)  # sqrt(delta / G) of the static contact
    tn_prev = tn
    tn_prev2 = tn
    # the initial state's load parts (the state is static: v = a = 0)
    for j in range(1, nw + 1):
        Zd[j] = a1c * ud[j]
        Zr[j] = a1c * ur[j]
        Yd[j] = a0c * ud[j] + p * Zd[j]
        Yr[j] = a0c * ur[j] + p * Zr[j]
    for n in range(1, n_steps + 1):
        x = x_start + speed * dt * n
        s = (x - x_nodes0) / l
        e = int(s + 1e-12)  # s > 0: truncation is floor
        xi = s - e
        if windowed and start < e - window:
            while start < e - window:
                # drop the node behind the wheel, append an unloaded (clamped) node ahead
                peak[start] = max(peak[start], pw[0]) + 0.0
                for x_ in (ud, ur, vd, vr, ad, ar, Yd, Yr, Zd, Zr):
                    shift(x_, nw)
                for j in range(nw - 1):
                    kw[j] = kw[j + 1]
                    cw[j] = cw[j + 1]
                    sw[j] = sw[j + 1]
                    pw[j] = pw[j + 1]
                start += 1
                g = start + nw - 1
                kw[nw - 1] = k[g]
                cw[nw - 1] = c[g]
                sw[nw - 1] = static_force[g]
                pw[nw - 1] = peak[g]
            _factor_window(a_rail, B, k, c, a1c, start, a00, sinv, qr)
            jb_resp = -1
        jb = e - start  # window node at the start of the wheel's bay
        if jb != jb_resp:
            _unit_responses(sinv, qr, jb, gd, gr, sd, sr, gb)
            jb_resp = jb
        xi2 = xi * xi
        xi3 = xi2 * xi
        N0 = 1.0 - 3.0 * xi2 + 2.0 * xi3
        N1 = l * (xi - 2.0 * xi2 + xi3)
        N2 = 3.0 * xi2 - 2.0 * xi3
        N3 = l * (-xi2 + xi3)

        # Newmark effective load M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a), with
        # C = p M + q Kr + diag(c), i.e. M Y + q Kr Z + c Z
        for j in range(nv):
            i = j + 1
            rd[j] = (((Mg[0] * Yd[i] + Mg[1] * Yr[i]) + (Mc[0] * (Yd[i + 1] + Yd[i - 1])
                      + (Mc[1] * Yr[i + 1] + Mc[2] * Yr[i - 1])))
                     + q * ((Kg[0] * Zd[i] + Kg[1] * Zr[i]) + (Kc[0] * (Zd[i + 1] + Zd[i - 1])
                            + (Kc[1] * Zr[i + 1] + Kc[2] * Zr[i - 1])))
                     + cw[j] * Zd[i])
            rr[j] = (((Mg[1] * Yd[i] + Mg[2] * Yr[i]) + (Mc[3] * (Yr[i + 1] + Yr[i - 1])
                      + (Mc[2] * Yd[i + 1] + Mc[1] * Yd[i - 1])))
                     + q * ((Kg[1] * Zd[i] + Kg[2] * Zr[i]) + (Kc[3] * (Zr[i + 1] + Zr[i - 1])
                            + (Kc[2] * Zd[i + 1] + Kc[1] * Zd[i - 1]))))
        for i in range(3):
            zfree[i] = (zc[i] + (Az[i, 0] * z[0] + Az[i, 1] * z[1] + Az[i, 2] * z[2])
                        + (Av[i, 0] * zd[0] + Av[i, 1] * zd[1] + Av[i, 2] * zd[2])
                        + (Aa[i, 0] * zdd[0] + Aa[i, 1] * zdd[1] + Aa[i, 2] * zdd[2]))
        ie = 2 * e
        wa = N0 * a0[ie] + N1 * a0[ie + 1] + N2 * a0[ie + 2] + N3 * a0[ie + 3]  # unloaded rail
        if not cross:
            twisted_solve(sinv, qr, rd, rr, fd, fr, nw)
            delta_free = zfree[2] - (wa + (N0 * fd[jb] + N1 * fr[jb]) + (N2 * fd[jb + 1] + N3 * fr[jb + 1])) + rough[n]
            ft = (N0 * (gb[0, 0] * N0 + gb[0, 1] * N1 + gb[0, 2] * N2 + gb[0, 3] * N3)
                  + N1 * (gb[1, 0] * N0 + gb[1, 1] * N1 + gb[1, 2] * N2 + gb[1, 3] * N3)
                  + N2 * (gb[2, 0] * N0 + gb[2, 1] * N1 + gb[2, 2] * N2 + gb[2, 3] * N3)
                  + N3 * (gb[3, 0] * N0 + gb[3, 1] * N1 + gb[3, 2] * N2 + gb[3, 3] * N3))
            # Newton's start: t extrapolated from the last three steps (on smooth contact this
            # is close enough for a single iteration), the last value after a loss of contact
            if tn_prev2 > 0.0:
                t_guess = 3.0 * (tn - tn_prev) + tn_prev2
            else:
                t_guess = tn
            tn_prev2 = tn_prev
            tn_prev = tn
            Pn, tn = solve_condensed(delta_free, ft - zu[2], Gc, t_guess)
            c0, c1, c2, c3 = Pn * N0, Pn * N1, Pn * N2, Pn * N3
            for j in range(nv):
                td[j] = fd[j] + ((c0 * gd[0, j] + c1 * gd[1, j]) + (c2 * gd[2, j] + c3 * gd[3, j]))
                tr[j] = fr[j] + ((c0 * gr[0, j] + c1 * gr[1, j]) + (c2 * gr[2, j] + c3 * gr[3, j]))
            total_iter += 1
        else:
            # Lei's cross-iteration: every iteration solves both subsystems with the trial force
            Ptrial = Pn
            omega = 1.0
            prev_err = 1e300
            converged = False
            for it in range(201):
                for j in range(nw):
                    sd[j] = rd[j]
                    sr[j] = rr[j]
                sd[jb] += Ptrial * N0
                sr[jb] += Ptrial * N1
                sd[jb + 1] += Ptrial * N2
                sr[jb + 1] += Ptrial * N3
                twisted_solve(sinv, qr, sd, sr, td, tr, nw)
                if converged:
                    break  # td, tr: the track under the converged force
                if it == 200:
                    raise RuntimeError("cross-iteration did not converge in 200 iterations; reduce dt")
                zw_t = zfree[2] + Ptrial * zu[2]
                wr_t = wa + (N0 * td[jb] + N1 * tr[jb]) + (N2 * td[jb + 1] + N3 * tr[jb + 1])
                d = zw_t - wr_t + rough[n]
                Pnew = (d / Gc) ** 1.5 if d > 0.0 else 0.0
                err = abs(Pnew - Ptrial)
                total_iter += 1
                if err <= tol * P0:
                    converged = True
                    Ptrial = Pnew
                    continue
                if err > prev_err:
                    omega *= 0.5  # the fixed-point iteration diverges: under-relax
                prev_err = err
                Ptrial = Ptrial + omega * (Pnew - Ptrial)
            Pn = Ptrial

        _newmark_update(td, ud, vd, ad, Yd, Zd, nv, (a0c, a1c, a2c, a3c, a4c, a5c), p, dt)
        _newmark_update(tr, ur, vr, ar, Yr, Zr, nv, (a0c, a1c, a2c, a3c, a4c, a5c), p, dt)
        for j in range(nv):
            # "+ 0.0" (the same value, -0.0 aside) keeps LLVM from turning the max into a
            # conditional (masked) store, slow on x86: 0.93 x the pass (found with perf in the
            # two-layer kernel)
            pw[j] = max(pw[j], sw[j] + (kw[j] * ud[j + 1] + cw[j] * vd[j + 1])) + 0.0

        for i in range(3):
            znew = zfree[i] + Pn * zu[i]
            an = a0c * (znew - z[i]) - a2c * zd[i] - a3c * zdd[i]
            zd[i] = zd[i] + dt * ((1.0 - gamma) * zdd[i] + gamma * an)
            zdd[i] = an
            z[i] = znew

        P[n] = Pn
        position[n] = x
        time[n] = dt * n
        zw_hist[n] = z[2]
        for m in range(nh):
            g = hist_nodes[m]
            if g >= start and g < start + nw:
                i = g - start + 1
                hist[n, m] = static_force[g] + k[g] * ud[i] + c[g] * vd[i]
            else:
                hist[n, m] = static_force[g]

    for j in range(nw):
        peak[start + j] = max(peak[start + j], pw[j]) + 0.0
    return P, zw_hist, peak, hist, total_iter, position, time
