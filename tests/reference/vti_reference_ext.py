"""Independent reference implementations of the model's extensions (test-suite only).

Companion of :mod:`vti_reference`, written the same way: from the model's written definition
alone, without looking at the production engine, trading speed for obviousness and using
methods of a different family than an efficient engine would:

1. Static equilibrium on TENSIONLESS supports (``flexibility_static_tensionless``): the
   classical flexibility method on one long simply supported beam (closed-form influence
   functions and self-weight deflection) with the support reactions as unknowns.  The
   complementarity conditions form a linear complementarity problem with a symmetric
   positive definite matrix, solved as a non-negative least-squares problem by the
   Lawson-Hanson algorithm (``scipy.optimize.nnls``).  A second, FE-based solution
   (``reference_static_tensionless``: whole padded track, primal-dual active set) checks it.
2. A dynamic pass of the 1/8-car with tensionless (or linear) supports
   (``reference_pass_tensionless``): whole padded track assembled globally, textbook
   Newmark (beta = 1/4, gamma = 1/2), each step's implicit equations solved exactly by an
   active-set iteration on the supports (including the "resting on the support surface"
   state of a touchdown) around an exact Newton solve of the Hertz contacts.
3. A four-axle car on one rail (``reference_car_pass``) with the same machinery: ten
   vehicle DOFs, four Hertz contacts solved simultaneously by Newton.

Conventions: w, z positive DOWN; support heights h and rail irregularity eta positive UP;
section sleeper i sits at x_i = i * spacing; vehicles run towards +x; node DOFs (w, theta),
global DOF 2j is w of node j.  SI units throughout (N, m, s, kg).

References
----------
N. Kumar, C. Kossmann, S. Scheriau, K. Six (2021), An efficient physical-based method for
predicting the long-term evolution of vertical railway track geometries, Proc IMechE Part F,
doi:10.1177/09544097211024803 (the linear model these functions extend).
N. M. Newmark (1959), A method of computation for structural dynamics, J. Eng. Mech. Div.
ASCE 85(EM3), 67-94.
C. L. Lawson, R. J. Hanson (1974), Solving Least Squares Problems, Prentice-Hall, ch. 23
(NNLS); reprinted SIAM 1995, doi:10.1137/1.9781611971217.
M. Hintermueller, K. Ito, K. Kunisch (2002), The primal-dual active set strategy as a
semismooth Newton method, SIAM J. Optim. 13(3), 865-888, doi:10.1137/S1052623401383558.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_factor, cho_solve, cholesky, solve_triangular
from scipy.optimize import nnls
from scipy.sparse.linalg import splu

# imported as the package tests/reference (it has an __init__.py; the tests and
# docs/scripts put tests/ on the path)
from .vti_reference import (
    G_GRAV,
    Track,
    _as_section_array,
    _evaluate_roughness,
    _newmark_constants,
    _newmark_update,
    _pad_constant,
    hermite_N,
    hertz_G,
    n_padding_sleepers,
    ss_beam_influence,
)

SUPPORT_LAWS = ("linear", "tensionless")

# support states of the active-set iteration
ZERO = 0  # no force: lifted off (or touched but unloading faster than the spring relaxes)
LINEAR = 1  # force = k delta + c delta' > 0 with delta > 0
RESTING = 2  # delta = 0 exactly, force in [0, c delta'] (touchdown closure)


def _check_supports(supports):
    if supports not in SUPPORT_LAWS:
        raise ValueError(f"supports must be one of {SUPPORT_LAWS}, got {supports!r}")


def _positive(value, name):
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return arr


# ======================================================================================
# 1. static equilibrium on tensionless supports: flexibility method + NNLS
# ======================================================================================
def ss_beam_self_weight(x, L, q, EI):
    """Deflection (down) at x of a simply supported beam [0, L] under a uniform load q (N/m).

    Closed form of Euler-Bernoulli beam theory: w = q x (L^3 - 2 L x^2 + x^3) / (24 EI).
    """
    x = np.asarray(x, dtype=float)
    return q * x * (L**3 - 2.0 * L * x**2 + x**3) / (24.0 * EI)


class FlexibilityModel:
    """Rail on discrete supports by the flexibility method (one long simply supported beam).

    The primary structure is a simply supported Euler-Bernoulli beam whose two pins sit one
    spacing beyond the outermost supports (the section plus ``padding`` metres of supports
    repeating the END sleeper's k and h on each side).  The pins are displaced to the
    far-field position of the padding, w = rho A g l / k_end - h_end (a rigid-body line
    added to the free deflection), so that the uniform padding starts close to its own
    equilibrium; what remains of the pins' influence decays like exp(-beta x) over the
    padding.  With b the deflection of the primary beam under self weight and loads and D
    the closed-form influence matrix of the support points, the support reactions R (up)
    give w = b - D R at the supports.

    Support laws at support i (delta_i = w_i + h_i):

    * linear:       R_i = k_i delta_i            ->  (diag(1/k) + D) R = b + h
    * tensionless:  R_i = k_i max(0, delta_i)    ->  LCP: R >= 0,
      s = (diag(1/k) + D) R - (b + h) >= 0, R . s = 0 (s_i = -delta_i where R_i = 0).

    The LCP matrix Q = diag(1/k) + D is symmetric positive definite, so the LCP is the KKT
    system of min_{R >= 0} 1/2 R^T Q R - (b + h)^T R, and with the Cholesky factor Q = C C^T
    this is the non-negative least-squares problem min_{R >= 0} |C^T R - C^-1 (b + h)|^2,
    solved exactly (active set, finite termination) by Lawson-Hanson NNLS.
    """

    def __init__(self, k, h, spacing, E, I, A, rho, padding=30.0):
        k = _positive(k, "k")
        if k.ndim != 1:
            raise ValueError(f"k must be a 1-D array of section stiffnesses, got shape {k.shape}")
        self.n_section = n_sec = k.size
        h = _as_section_array(h, n_sec, "h")
        self.spacing = l = float(_positive(spacing, "spacing"))
        self.n_pad = n_pad = n_padding_sleepers(padding, l)
        self.k_all = _pad_constant(k, n_pad, n_pad)
        self.h_all = _pad_constant(h, n_pad, n_pad)
        n_all = self.k_all.size
        self.EI = EI = float(E) * float(I)
        # local beam coordinate: pin at 0, first support at l, last at n_all l, pin at L
        self.L = L = (n_all + 1.0) * l
        self.x_local = xs = (np.arange(n_all) + 1.0) * l
        self.offset = (n_pad + 1.0) * l  # local = section coordinate + offset
        self.D = ss_beam_influence(xs[:, None], xs[None, :], L, EI)
        q = float(rho) * float(A) * G_GRAV
        w_left = q * l / self.k_all[0] - self.h_all[0]
        w_right = q * l / self.k_all[-1] - self.h_all[-1]
        self.b_unloaded = ss_beam_self_weight(xs, L, q, EI) + w_left + (w_right - w_left) * xs / L
        Q = self.D + np.diag(1.0 / self.k_all)
        self._chol_lower = cholesky(Q, lower=True)
        self._cho = cho_factor(Q, lower=True)
        self.section = slice(n_pad, n_pad + n_sec)

    def free_deflection(self, loads):
        """Deflection of the primary beam at the supports under self weight + point loads."""
        b = self.b_unloaded.copy()
        for x, P in loads:
            a = float(x) + self.offset
            if not (0.0 < a < self.L):
                raise ValueError(f"load position {x} m lies outside the modelled beam")
            b += float(P) * ss_beam_influence(self.x_local, a, self.L, self.EI)
        return b

    def solve(self, loads=(), supports="tensionless"):
        """Support deflections w (m, down) and reactions R (N, up) at ALL modelled supports.

        ``loads``: iterable of (x, P): point load P (N, down) at section coordinate x (m).
        """
        _check_supports(supports)
        b = self.free_deflection(loads)
        rhs = b + self.h_all
        if supports == "linear":
            R = cho_solve(self._cho, rhs)
        else:
            y = solve_triangular(self._chol_lower, rhs, lower=True)
            R, _ = nnls(self._chol_lower.T, y, maxiter=50 * rhs.size)
        w = b - self.D @ R
        return w, R


def flexibility_static_tensionless(
    k, h, spacing, E, I, A, rho, load, j, padding=30.0, supports="tensionless"
):
    """Static rail on tensionless sleeper supports, load over section sleeper j (flexibility/NNLS).

    Rail: Euler-Bernoulli beam with self weight rho A g; support i at x_i = i spacing with
    force R_i = k_i max(0, w_i + h_i) (never pulls); padding of ``padding`` metres of
    supports repeating the end sleeper's k and h on each side.  See :class:`FlexibilityModel`
    for the method.  ``supports="linear"`` gives the linear springs R_i = k_i (w_i + h_i).

    Parameters
    ----------
    k : (N,) support stiffness (N/m); h : scalar or (N,) support height (m, up);
    spacing (m); E (Pa); I (m^4); A (m^2); rho (kg/m^3); load (N, down); j : sleeper index.

    Returns
    -------
    w_loaded, w_unloaded : (N,) deflections (m, down) at the section sleepers with the load
        over sleeper j, and without it (self weight and heights only).
    R_loaded, R_unloaded : (N,) support forces (N, up, >= 0 for tensionless) in both states.
    """
    model = FlexibilityModel(k, h, spacing, E, I, A, rho, padding)
    if not 0 <= int(j) < model.n_section:
        raise ValueError(f"j must be a section sleeper index in [0, {model.n_section}), got {j}")
    w1, R1 = model.solve([(int(j) * model.spacing, load)], supports)
    w0, R0 = model.solve([], supports)
    s = model.section
    return w1[s], w0[s], R1[s], R0[s]


def static_deflection_tensionless(
    k, h, spacing, E, I, A, rho, load, js=None, padding=30.0, supports="tensionless"
):
    """What a recording car measures: loaded minus unloaded deflection at sleeper j (m, down).

    For each j in ``js`` (default: all section sleepers) the load stands over sleeper j
    alone; the unloaded state (self weight and heights) is the same for all j.  Flexibility
    method with NNLS, see :class:`FlexibilityModel`.
    """
    model = FlexibilityModel(k, h, spacing, E, I, A, rho, padding)
    js = np.arange(model.n_section) if js is None else np.atleast_1d(np.asarray(js, dtype=int))
    w0, _ = model.solve([], supports)
    out = np.empty(js.size)
    for n, j in enumerate(js):
        w1, _ = model.solve([(j * model.spacing, load)], supports)
        out[n] = w1[model.n_pad + j] - w0[model.n_pad + j]
    return out


# ======================================================================================
# FE model: the whole padded track, primal active set on the supports
# ======================================================================================
def _self_weight_vector(track, rho, A):
    """Consistent nodal load of the rail's self weight rho A g on every element."""
    l = track.spacing
    fe = float(rho) * float(A) * G_GRAV * l * np.array([0.5, l / 12.0, 0.5, -l / 12.0])
    F = np.zeros(track.ndof)
    for e in range(track.n_elements):
        F[2 * e : 2 * e + 4] += fe
    return F


def _point_loads_vector(track, loads):
    F = np.zeros(track.ndof)
    for x, P in loads:
        dofs, Nw = track.wheel_dofs(float(x))
        F[dofs] += float(P) * Nw
    return F


class _SupportSystem:
    """Linear systems of the rail with its supports in given states, factorised on demand.

    For a vector of support states the system matrix is A0 (rail without supports) plus
    kappa_i on the w DOF of every LINEAR support; the w DOF of every RESTING support is
    prescribed (w_i = -h_i, row and column replaced by the identity, the column moved to the
    right-hand side).  LU factors (scipy ``splu``) are cached per state vector.
    """

    def __init__(self, A0, w_dofs, kappa, h, cache_size=64):
        self.A0 = sp.csc_matrix(A0)
        self.ndof = self.A0.shape[0]
        self.wd = np.asarray(w_dofs)
        self.kappa = np.asarray(kappa, dtype=float)
        self.h = np.asarray(h, dtype=float)
        self.cache_size = cache_size
        self._cache = {}
        self.n_factorisations = 0

    def factor(self, states):
        key = states.tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        lin = states == LINEAR
        rest = states == RESTING
        diag = np.zeros(self.ndof)
        diag[self.wd[lin]] = self.kappa[lin]
        A = self.A0 + sp.diags(diag)
        rd = self.wd[rest]
        cols = None
        if rd.size:
            keep = np.ones(self.ndof)
            keep[rd] = 0.0
            Dk = sp.diags(keep)
            A = Dk @ A @ Dk + sp.diags(1.0 - keep)
            cols = self.A0[:, rd].toarray()
        entry = (splu(sp.csc_matrix(A)), lin, rest, rd, cols, {})
        if len(self._cache) >= self.cache_size:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = entry
        self.n_factorisations += 1
        return entry

    def _element_columns(self, entry, e):
        """Columns of A^-1 for the 4 DOFs of element e (zero at prescribed DOFs), cached."""
        lu, rd, cache = entry[0], entry[3], entry[5]
        cols = cache.get(e)
        if cols is None:
            E = np.zeros((self.ndof, 4))
            E[2 * e : 2 * e + 4] = np.eye(4)
            E[rd] = 0.0
            cols = cache[e] = lu.solve(E)
        return cols

    def solve(self, states, r, lin_const, elements=(), shapes=()):
        """Free response and unit-load responses for given support states.

        r : right-hand side without supports; lin_const : per support, the constant part of
        the linear support force (R_i = kappa_i w_i + lin_const_i); ``elements``/``shapes``:
        element index and Hermite shape functions of each point load.
        Returns (a_free, U, info) with a = a_free + U P.
        """
        entry = self.factor(states)
        lu, lin, rest, rd, cols = entry[:5]
        rhs = r.copy()
        rhs[self.wd[lin]] -= lin_const[lin]
        if rd.size:
            w_rest = -self.h[rest]
            rhs -= cols @ w_rest
            rhs[rd] = w_rest
        a_free = lu.solve(rhs)
        U = np.zeros((self.ndof, len(elements)))
        for j, (e, N) in enumerate(zip(elements, shapes)):
            U[:, j] = self._element_columns(entry, e) @ N
        return a_free, U, (lin, rest, rd, cols)

    def support_forces(self, states, a, r_loaded, lin_const, info):
        """Support forces (N, up) of the current iterate, state by state.

        LINEAR: kappa delta + const (may be anything: it is checked afterwards); ZERO: 0;
        RESTING: the reaction of the prescribed DOF, (r + B P - A0 a)_i (A0 symmetric).
        """
        lin, rest, rd, cols = info
        w = a[self.wd]
        R = np.zeros(self.wd.size)
        R[lin] = self.kappa[lin] * w[lin] + lin_const[lin]
        if rd.size:
            R[rest] = r_loaded[rd] - cols.T @ a
        return R


def _classify(tau, cb):
    """Support state from tau = R + kappa delta (parametrises the closed support graph).

    For the graph of the closed (maximal monotone) support law, tau is a one-to-one
    parameter (Minty): with t_lo = max(0, -c b) and t_hi = max(0, c b):
    tau <= t_lo: no force (delta <= t_lo / kappa); t_lo < tau <= t_hi: resting on the
    support surface (delta = 0, R = tau); tau > max(t_lo, t_hi): linear branch.
    """
    t_lo = np.maximum(0.0, -cb)
    t_hi = np.maximum(0.0, cb)
    out = np.full(tau.shape, ZERO, dtype=np.int8)
    out[tau > t_lo] = RESTING
    out[tau > np.maximum(t_lo, t_hi)] = LINEAR
    return out


def _violation(states, tau, cb):
    """How far tau lies outside the interval of each support's current state (N)."""
    t_lo = np.maximum(0.0, -cb)
    t_hi = np.maximum(t_lo, np.maximum(0.0, cb))
    v = np.zeros(tau.shape)
    z = states == ZERO
    v[z] = tau[z] - t_lo[z]
    li = states == LINEAR
    v[li] = t_hi[li] - tau[li]
    r = states == RESTING
    v[r] = np.maximum(t_lo[r] - tau[r], tau[r] - t_hi[r])
    return v


def _active_set_loop(solve_states, states, cb, max_iter=200):
    """Primal-dual active set iteration on the support states.

    ``solve_states(states)`` solves the (linear in the supports) step for given states and
    returns (payload, R, delta, kappa).  All violated states are switched at once
    (semismooth Newton); should a state vector repeat (a cycle), only the most violated
    support is switched from then on.  Returns (payload, R, delta, states, iterations).
    """
    seen = set()
    single = False
    for it in range(1, max_iter + 1):
        payload, R, delta, kappa = solve_states(states)
        tau = R + kappa * delta
        new = _classify(tau, cb)
        if np.array_equal(new, states):
            return payload, R, delta, states, it
        seen.add(states.tobytes())
        if not single and new.tobytes() in seen:
            single = True
        if single:
            viol = _violation(states, tau, cb)
            i = int(np.argmax(viol))
            new = states.copy()
            new[i] = _classify(tau[i : i + 1], cb[i : i + 1])[0]
        states = new
    raise RuntimeError(f"support active-set iteration did not converge in {max_iter} iterations")


def fe_static_equilibrium(track, rho, A, loads, supports="tensionless"):
    """Static equilibrium of the FE track (self weight, heights, point loads).

    K_rail a + S^T R = F_weight + F_loads, R_i = k_i max(0, w_i + h_i) (tensionless) or
    k_i (w_i + h_i) (linear).  Tensionless: active-set iteration with delta > 0 <=> loaded.

    Returns (a, R): all DOFs (m, rad) and the support forces (N) of all modelled supports.
    """
    _check_supports(supports)
    wd = 2 * np.arange(track.n_nodes)
    system = _SupportSystem(track.K_rail, wd, track.k_nodes, track.h_nodes)
    F = _self_weight_vector(track, rho, A) + _point_loads_vector(track, loads)
    lin_const = track.k_nodes * track.h_nodes
    cb = np.zeros(track.n_nodes)

    def solve_states(states):
        a, _, info = system.solve(states, F, lin_const)
        R = system.support_forces(states, a, F, lin_const, info)
        return a, R, a[wd] + track.h_nodes, track.k_nodes

    states = np.full(track.n_nodes, LINEAR, dtype=np.int8)
    if supports == "linear":
        a, R, _, _ = solve_states(states)
        return a, R
    a, R, _, _, _ = _active_set_loop(solve_states, states, cb)
    return a, R


def reference_static_tensionless(
    k, h, spacing, E, I, A, rho, load, j, padding=30.0, supports="tensionless"
):
    """FE counterpart of :func:`flexibility_static_tensionless` (same signature and returns).

    Whole padded track (free ends, full k at the end nodes, as the linear reference), rail
    self weight as consistent nodal loads, load on the w DOF of sleeper j, supports solved
    by the active-set iteration of :func:`fe_static_equilibrium`.
    """
    k = _positive(k, "k")
    n_sec = k.size
    n_pad = n_padding_sleepers(padding, spacing)
    track = Track(k, 0.0, h, spacing, E, I, A, rho, 0.0, 0.0, n_pad, n_pad)
    if not 0 <= int(j) < n_sec:
        raise ValueError(f"j must be a section sleeper index in [0, {n_sec}), got {j}")
    a1, R1 = fe_static_equilibrium(track, rho, A, [(int(j) * spacing, load)], supports)
    a0, R0 = fe_static_equilibrium(track, rho, A, [], supports)
    sec = slice(n_pad, n_pad + n_sec)
    return a1[0::2][sec], a0[0::2][sec], R1[sec], R0[sec]


# ======================================================================================
# vehicles: linear multibody models with their wheels as contact DOFs
# ======================================================================================
class LinearVehicle:
    """Linear vehicle: diagonal mass, spring-dampers along relative-displacement vectors.

    Each spring-damper s has a vector e_s (its compression = e_s . z) and adds k_s e_s e_s^T
    to the stiffness and c_s e_s e_s^T to the damping.  ``wheels`` are the DOF indices of
    the wheels; the contact force P_j acts UP on wheel j.  Equations:
    Mv z'' + Cv z' + Kv z = Fg - E P.
    """

    def __init__(self, masses, springs, gravity_masses, wheels, offsets, names):
        self.M = np.diag(np.asarray(masses, dtype=float))
        n = self.M.shape[0]
        self.K = np.zeros((n, n))
        self.C = np.zeros((n, n))
        for e, ks, cs in springs:
            e = np.asarray(e, dtype=float)
            self.K += ks * np.outer(e, e)
            self.C += cs * np.outer(e, e)
        self.Fg = G_GRAV * np.asarray(gravity_masses, dtype=float)
        self.wheels = np.asarray(wheels, dtype=int)
        self.offsets = np.asarray(offsets, dtype=float)
        self.names = tuple(names)
        self.body = np.setdiff1d(np.arange(n), self.wheels)
        self.n = n

    def static_axle_loads(self):
        """Static contact forces from the vehicle's own equilibrium (wheels held).

        The body rows K_bb z_b + K_bw z_w = Fg_b fix the bodies for any wheel positions;
        the wheel rows give P = Fg_w - K_wb z_b - K_ww z_w.  For a statically determinate
        vehicle this does not depend on z_w; it is evaluated with z_w = 0.
        """
        b, w = self.body, self.wheels
        zb = np.linalg.solve(self.K[np.ix_(b, b)], self.Fg[b])
        return self.Fg[w] - self.K[np.ix_(w, b)] @ zb

    def static_state(self, z_wheels):
        """Vehicle displacements in static equilibrium for given wheel displacements."""
        b, w = self.body, self.wheels
        z = np.zeros(self.n)
        z[w] = z_wheels
        z[b] = np.linalg.solve(
            self.K[np.ix_(b, b)], self.Fg[b] - self.K[np.ix_(b, w)] @ z[w]
        )
        return z


def eighth_car(m_c, m_b, m_w, k_p, c_p, k_s, c_s):
    """The 1/8-car: DOFs (z_c, z_b, z_w), secondary k_s, c_s and primary k_p, c_p."""
    return LinearVehicle(
        masses=[m_c, m_b, m_w],
        springs=[([1.0, -1.0, 0.0], k_s, c_s), ([0.0, 1.0, -1.0], k_p, c_p)],
        gravity_masses=[m_c, m_b, m_w],
        wheels=[2],
        offsets=[0.0],
        names=("z_c", "z_b", "z_w"),
    )


def _check_axle_offsets(axle_offsets):
    o = np.asarray(axle_offsets, dtype=float)
    if o.shape != (4,) or not np.all(np.isfinite(o)):
        raise ValueError(f"axle_offsets must be 4 finite distances (m), got {axle_offsets!r}")
    if o[0] != 0.0 or not np.all(np.diff(o) > 0.0):
        raise ValueError(
            "axle_offsets must start at 0 (leading axle) and increase strictly "
            f"(o_1 = 0 < o_2 < o_3 < o_4), got {axle_offsets!r}"
        )
    return o


def four_axle_car(m_c, I_c, m_b, I_b, m_w, k_p, c_p, k_s, c_s, axle_offsets):
    """Half of a four-axle car (the side running on one rail), 10 DOFs.

    DOFs (down +, pitch + = rear goes down): z_c, th_c, z_b1, th_b1, z_b2, th_b2,
    z_w1..z_w4.  A point at offset s behind a body's centre moves by z + s th.  Bogie 1
    carries axles 1, 2, bogie 2 axles 3, 4; o_bi = mean of its axles' offsets, o_c = mean of
    the bogie centres.  Secondary i: compression z_c + (o_bi - o_c) th_c - z_bi (k_s, c_s);
    primary j on bogie i: z_bi + (o_j - o_bi) th_bi - z_wj (k_p, c_p).  The equations
        m_c z_c'' + sum F_si = m_c g,      I_c th_c'' + sum (o_bi - o_c) F_si = 0,
        m_b z_bi'' - F_si + sum F_pj = m_b g, I_b th_bi'' + sum (o_j - o_bi) F_pj = 0,
        m_w z_wj'' - F_pj = m_w g - P_j
    are exactly Mv z'' + Cv z' + Kv z = Fg - E P with Kv = sum k e e^T.
    """
    o = _check_axle_offsets(axle_offsets)
    ob = np.array([0.5 * (o[0] + o[1]), 0.5 * (o[2] + o[3])])
    oc = 0.5 * (ob[0] + ob[1])
    springs = []
    for i in range(2):
        e = np.zeros(10)
        e[0], e[1], e[2 + 2 * i] = 1.0, ob[i] - oc, -1.0
        springs.append((e, k_s, c_s))
    for j in range(4):
        i = 0 if j < 2 else 1
        e = np.zeros(10)
        e[2 + 2 * i], e[3 + 2 * i], e[6 + j] = 1.0, o[j] - ob[i], -1.0
        springs.append((e, k_p, c_p))
    return LinearVehicle(
        masses=[m_c, I_c, m_b, I_b, m_b, I_b, m_w, m_w, m_w, m_w],
        springs=springs,
        gravity_masses=[m_c, 0.0, m_b, 0.0, m_b, 0.0, m_w, m_w, m_w, m_w],
        wheels=[6, 7, 8, 9],
        offsets=o,
        names=("z_c", "th_c", "z_b1", "th_b1", "z_b2", "th_b2", "z_w1", "z_w2", "z_w3", "z_w4"),
    )


def car_static_axle_loads(m_c, m_b, m_w, axle_offsets, I_c=1.0, I_b=1.0, k_p=1e6, k_s=1e6):
    """Static axle loads (N) of the four-axle car on one rail, from its own equilibrium.

    Statically determinate: the spring stiffnesses and inertias do not change the result
    (they are arguments only to build the model).
    """
    car = four_axle_car(m_c, I_c, m_b, I_b, m_w, k_p, 0.0, k_s, 0.0, axle_offsets)
    return car.static_axle_loads()


# ======================================================================================
# the dynamic pass: whole padded track, textbook Newmark, exact per-step solve
# ======================================================================================
def _time_grid(x0, x_end, speed, dt):
    """x_n = x0 + speed n dt for n = 0 .. last with x_n <= x_end (same rule as reference_pass)."""
    step = speed * dt
    n_last = int(math.floor((x_end - x0) / step))
    while x0 + speed * (n_last + 1) * dt <= x_end:
        n_last += 1
    while n_last > 0 and x0 + speed * n_last * dt > x_end:
        n_last -= 1
    steps = np.arange(n_last + 1)
    return x0 + speed * steps * dt, steps * dt


def _solve_contacts(d, F, G, tol, max_sweeps=100):
    """Exact coupled Hertz contacts of one step; returns the contact forces P (N).

    With the subsystems linear for fixed support states, the approaches are
    delta = d - F P with P_j = H(delta_j) = (max(delta_j, 0) / G)^(3/2) and F the (SPD)
    combined compliance of vehicle and rail: Phi(delta) = delta - d + F H(delta) = 0.
    H is C1, convex and non-decreasing, so loss of contact (delta <= 0, P = 0) needs no
    special case.  Each wheel's scalar equation (the other forces held) is solved by Newton:
    Phi_j is convex and increasing in delta_j, so started where Phi_j >= 0 the iterates
    decrease monotonically to the root.  Sweeps over the wheels (nonlinear Gauss-Seidel,
    convergent for this strictly monotone gradient system; one sweep for a single wheel)
    repeat until the whole residual max_j |Phi_j| <= tol (m).
    """
    n = d.size
    G15 = G**1.5
    d = d.tolist()
    Fl = F.tolist()
    x = list(d)
    H = [0.0] * n
    for _ in range(max_sweeps):
        for j in range(n):
            dj = d[j]
            for m in range(n):
                if m != j:
                    dj -= Fl[j][m] * H[m]
            f = Fl[j][j]
            xj = dj  # Phi_j(dj) = f H(dj) >= 0
            Hx = 0.0
            if dj > 0.0:
                for _ in range(100):
                    Hx = xj**1.5 / G15 if xj > 0.0 else 0.0
                    r = xj - dj + f * Hx
                    if r <= tol:
                        break
                    xj -= r / (1.0 + f * 1.5 * math.sqrt(xj) / G15)
                else:
                    raise RuntimeError("contact Newton did not converge")
            x[j], H[j] = xj, Hx
        if n == 1:
            return np.array(H)
        res = 0.0
        for j in range(n):
            rj = x[j] - d[j]
            for m in range(n):
                rj += Fl[j][m] * H[m]
            res = max(res, abs(rj))
        if res <= tol:
            return np.array(H)
    raise RuntimeError("contact Gauss-Seidel sweeps did not converge")


def _locate_all(track, x):
    """Element index and Hermite shape functions of every wheel at every step (as Track.locate)."""
    l = track.spacing
    x_first, x_last = track.x_nodes[0], track.x_nodes[-1]
    tol = 1e-9 * l
    bad = (x < x_first - tol) | (x > x_last + tol)
    if np.any(bad):
        raise ValueError(
            f"wheel position {x[bad][0]} outside the modelled rail [{x_first}, {x_last}]"
        )
    e = np.clip(np.floor((x - x_first) / l).astype(int), 0, track.n_elements - 1)
    xi = np.clip((x - track.x_nodes[e]) / l, 0.0, 1.0)
    return e, np.moveaxis(hermite_N(xi, l), 0, -1)


def _run_pass(
    track,
    rho,
    A,
    p,
    q,
    vehicle,
    G,
    x_lead0,
    x_lead_end,
    speed,
    dt,
    roughness,
    supports,
    store_sleepers,
    return_states,
):
    """Time loop shared by the 1/8-car and the four-axle car (see the public functions)."""
    _check_supports(supports)
    speed = float(_positive(speed, "speed"))
    dt = float(_positive(dt, "dt"))
    n_nodes, ndof = track.n_nodes, track.ndof
    wd = 2 * np.arange(n_nodes)
    kn, cn, hn = track.k_nodes, track.c_nodes, track.h_nodes
    sec_nodes = track.n_before + np.arange(track.n_section)
    offsets = vehicle.offsets
    n_a = offsets.size

    positions, times = _time_grid(x_lead0, x_lead_end, speed, dt)
    n_steps = positions.size
    x_wheels = positions[:, None] - offsets[None, :]
    eta = _evaluate_roughness(roughness, x_wheels.ravel()).reshape(x_wheels.shape)

    # ---- initial state: static equilibrium of vehicle and track -------------------------
    P_stat = vehicle.static_axle_loads()
    if np.any(P_stat <= 0.0):
        raise ValueError(f"static axle loads must be > 0, got {P_stat}")
    a, R_all = fe_static_equilibrium(
        track, rho, A, list(zip(x_wheels[0], P_stat)), supports
    )
    v = np.zeros(ndof)
    acc = np.zeros(ndof)
    elem, shape = _locate_all(track, x_wheels)
    wr = np.array([shape[0, j] @ a[2 * elem[0, j] : 2 * elem[0, j] + 4] for j in range(n_a)])
    z = vehicle.static_state(wr - eta[0] + G * P_stat ** (2.0 / 3.0))
    zd = np.zeros(vehicle.n)
    zacc = np.zeros(vehicle.n)

    # ---- Newmark operators ---------------------------------------------------------------
    a0, a1, a2, a3, a4, a5 = _newmark_constants(dt)
    M = track.M
    C_rail = (p * track.M + q * track.K_rail).tocsc()
    A0 = (track.K_rail + a0 * M + a1 * C_rail).tocsc()
    kappa = kn + a1 * cn
    system = _SupportSystem(A0, wd, kappa, hn)
    F_weight = _self_weight_vector(track, rho, A)
    Mv, Cv = vehicle.M, vehicle.C
    Kv_eff_inv = np.linalg.inv(vehicle.K + a0 * Mv + a1 * Cv)
    wh = vehicle.wheels
    Fv = Kv_eff_inv[np.ix_(wh, wh)]  # z_w = z_w,free - Fv P  (P acts up on the wheels)
    tol_contact = 1e-12 * G * float(np.max(P_stat)) ** (2.0 / 3.0)

    # ---- outputs -------------------------------------------------------------------------
    P_hist = np.zeros((n_steps, n_a))
    z_hist = np.zeros((n_steps, vehicle.n))
    zd_hist = np.zeros((n_steps, vehicle.n))
    zdd_hist = np.zeros((n_steps, vehicle.n))
    wr_hist = np.zeros((n_steps, n_a))
    n_contact = np.zeros(n_steps, dtype=int)
    n_resting = np.zeros(n_steps, dtype=int)
    iterations = np.zeros(n_steps, dtype=int)
    store_sleepers = np.asarray(store_sleepers, dtype=int)
    R_hist = np.zeros((n_steps, store_sleepers.size))
    if return_states:
        a_hist = np.zeros((n_steps, ndof))
        v_hist = np.zeros((n_steps, ndof))
        acc_hist = np.zeros((n_steps, ndof))
        Rall_hist = np.zeros((n_steps, n_nodes))
        state_hist = np.zeros((n_steps, n_nodes), dtype=np.int8)

    def record(n, a_, v_, acc_, R_, P_, states_):
        P_hist[n] = P_
        z_hist[n] = z
        zd_hist[n] = zd
        zdd_hist[n] = zacc
        wr_hist[n] = wr
        n_contact[n] = int(np.count_nonzero(R_ > 0.0))
        n_resting[n] = int(np.count_nonzero(states_ == RESTING))
        R_hist[n] = R_[sec_nodes[store_sleepers]]
        if return_states:
            a_hist[n], v_hist[n], acc_hist[n], Rall_hist[n] = a_, v_, acc_, R_
            state_hist[n] = states_

    delta0 = a[wd] + hn
    states = np.where(delta0 > 0.0, LINEAR, ZERO).astype(np.int8)
    if supports == "linear":
        states[:] = LINEAR
    record(0, a, v, acc, R_all, P_stat, states)
    peak = R_all[sec_nodes].copy()

    for n in range(n_steps - 1):
        # wheel loads on the rail at x_{n+1}: Hermite shape functions of the element
        elements = elem[n + 1]
        shapes = shape[n + 1]
        wheel_dofs = [(slice(2 * e, 2 * e + 4), Nw) for e, Nw in zip(elements, shapes)]
        # history parts of the Newmark right-hand sides
        r = F_weight + M @ (a0 * a + a2 * v + a3 * acc) + C_rail @ (a1 * a + a4 * v + a5 * acc)
        z_free = Kv_eff_inv @ (
            vehicle.Fg + Mv @ (a0 * z + a2 * zd + a3 * zacc) + Cv @ (a1 * z + a4 * zd + a5 * zacc)
        )
        # support velocity w'_{n+1} = a1 w_{n+1} + beta_i (Newmark), delta' = a1 delta + b_i
        beta_s = -(a1 * a[wd] + a4 * v[wd] + a5 * acc[wd])
        cb = cn * (beta_s - a1 * hn)
        lin_const = kn * hn + cn * beta_s  # linear law: R = kappa w + lin_const
        eta1 = eta[n + 1]

        def solve_states(st):
            a_free, U, info = system.solve(st, r, lin_const, elements, shapes)
            d = z_free[wh] + eta1
            Fr = np.empty((n_a, n_a))
            for j, (dofs, Nw) in enumerate(wheel_dofs):
                d[j] -= Nw @ a_free[dofs]
                Fr[j] = Nw @ U[dofs]
            P_ = _solve_contacts(d, Fv + Fr, G, tol_contact)
            a_ = a_free + U @ P_
            r_loaded = r
            if info[2].size:  # resting supports: their reaction needs the loaded rhs
                r_loaded = r.copy()
                for (dofs, Nw), Pj in zip(wheel_dofs, P_):
                    r_loaded[dofs] += Pj * Nw
            R_ = system.support_forces(st, a_, r_loaded, lin_const, info)
            return (a_, P_), R_, a_[wd] + hn, kappa

        if supports == "linear":
            (a_new, P), R_all, _, _ = solve_states(states)
            iterations[n + 1] = 1
        else:
            (a_new, P), R_all, _, states, it = _active_set_loop(solve_states, states, cb)
            iterations[n + 1] = it

        v, acc = _newmark_update(a_new, a, v, acc, dt, a0, a2, a3)
        a = a_new
        z_new = z_free - Kv_eff_inv[:, wh] @ P
        zd, zacc = _newmark_update(z_new, z, zd, zacc, dt, a0, a2, a3)
        z = z_new
        for j, (dofs, Nw) in enumerate(wheel_dofs):
            wr[j] = Nw @ a[dofs]
        record(n + 1, a, v, acc, R_all, P, states)
        np.maximum(peak, R_all[sec_nodes], out=peak)

    out = {
        "position": positions,
        "time": times,
        "wheel_position": x_wheels,
        "contact_force": P_hist,
        "static_axle_loads": P_stat,
        "peak_sleeper_force": peak,
        "z": z_hist,
        "zdot": zd_hist,
        "zddot": zdd_hist,
        "rail_deflection": wr_hist,
        "roughness": eta,
        "n_supports_in_contact": n_contact,
        "n_supports_resting": n_resting,
        "iterations": iterations,
        "n_factorisations": system.n_factorisations,
        "n_before": track.n_before,
        "n_after": track.n_after,
        "n_nodes": n_nodes,
        "sleepers": store_sleepers,
        "sleeper_force": R_hist,
    }
    if return_states:
        out.update(
            a=a_hist, v=v_hist, acc=acc_hist, support_force=Rall_hist, support_state=state_hist,
            x_nodes=track.x_nodes, k_nodes=kn, c_nodes=cn, h_nodes=hn,
        )
    return out


def _sleepers_to_store(sleepers, store_all, n_sec):
    if store_all:
        return np.arange(n_sec)
    if sleepers is None:
        return np.zeros(0, dtype=int)
    s = np.atleast_1d(np.asarray(sleepers, dtype=int))
    if np.any(s < 0) or np.any(s >= n_sec):
        raise ValueError(
            f"sleepers must be section sleeper indices in [0, {n_sec}), got {sleepers!r}"
        )
    return s


def reference_pass_tensionless(
    k,
    c,
    h,
    spacing,
    E,
    I,
    A,
    rho,
    p,
    q,
    m_c,
    m_b,
    m_w,
    k_p,
    c_p,
    k_s,
    c_s,
    R,
    speed,
    dt,
    roughness=None,
    lead_in=40.0,
    lead_out=20.0,
    supports="tensionless",
    store_sleeper_forces=False,
    sleepers=None,
    return_states=False,
    n_before=None,
    n_after=None,
):
    """One dynamic pass of the 1/8-car with tensionless (or linear) sleeper supports.

    Model as ``reference_pass`` (1/8-car, Hertz contact with loss of contact, consistent
    rail mass, Rayleigh rail damping p M + q K_rail, whole padded track, average-
    acceleration Newmark, start in static equilibrium at x = -lead_in) except the support
    law.  With delta_i = w_i + h_i (w down, h up) and delta_i' = w_i':

    * ``supports="tensionless"``: R_i = max(0, k_i delta_i + c_i delta_i') while
      delta_i > 0 (touched), R_i = 0 otherwise: it never pulls and the damper does not make
      it stick.  The start is the static equilibrium with R_i = k_i max(0, delta_i).
    * ``supports="linear"``: R_i = k_i delta_i + c_i delta_i' for any sign (the paper's).

    How one step is solved
    ----------------------
    Newmark gives every support's velocity at t_{n+1} as an affine function of its
    deflection, delta' = a1 delta + b_i (a1 = gamma/(beta dt), b_i from the history), so the
    step's support law is R_i = phi_i(delta_i): 0 for delta < 0 and
    max(0, kappa_i delta + c_i b_i) for delta > 0, kappa_i = k_i + a1 c_i.  phi_i is
    non-decreasing; if b_i > 0 (a support being touched again while the rail still moves
    down) it jumps at delta = 0 from 0 to c_i b_i, the damper force of the touchdown
    velocity.  The step can then have no solution with the support either free
    (delta < 0, R = 0) or pressed (delta > 0, R > c_i b_i): the rail comes to rest exactly
    on the support surface.  That is the solution of the maximal monotone closure of phi_i,
    which fills the jump with the vertical segment {delta = 0, 0 <= R <= c_i b_i}.  The rest
    of the step (rail effective matrix K_rail + a0 M + a1 C_rail, SPD; the vehicle's; the
    Hertz laws, monotone) is the gradient of a strictly convex energy, so the closed step
    equations have exactly one solution.  It is found by a primal-dual active-set iteration
    on the support states ZERO (R = 0), LINEAR (R = kappa delta + c b) and RESTING
    (delta = 0, R = the reaction of the prescribed DOF), using tau = R + kappa delta, a
    one-to-one parameter of the closed graph, to pick each support's next state; for each
    trial state vector the rail is linear and the Hertz contact is solved by Newton to
    1e-12 of the static approach (no relaxation, no tolerance on the supports).  The iteration stops when the states
    reproduce themselves, which happens only when every support's (delta, R) lies on its
    closed graph: the step's unique solution.  A repeated state vector switches the
    iteration to one support at a time; a step that does not converge raises.

    Parameters
    ----------
    As ``reference_pass``; additionally ``supports``, ``sleepers`` (section indices whose
    force history is returned), ``return_states`` (rail DOF histories, all support forces
    and states, for checks) and ``n_before``/``n_after`` (padding sleepers; default from
    lead_in/lead_out as in ``reference_pass``).

    Returns
    -------
    dict with ``position``, ``time`` (m, s), ``contact_force`` (n_steps, N), ``z``/``zdot``
    (vehicle z_c, z_b, z_w; m, m/s), ``z_wheel`` (m), ``rail_deflection`` (under the wheel, m),
    ``peak_sleeper_force`` (per section sleeper, N, max over all steps incl. t = 0),
    ``sleeper_force`` (n_steps x chosen sleepers, N), ``n_supports_in_contact`` (supports
    of the whole modelled track carrying a force > 0, per step), ``n_supports_resting``
    (supports resting on their surface with delta = 0, per step), ``iterations`` (active
    set iterations per step), ``static_axle_loads`` and the padding sizes.
    """
    k = _positive(k, "k")
    n_sec = k.size
    nb = n_padding_sleepers(lead_in, spacing) if n_before is None else int(n_before)
    na = n_padding_sleepers(lead_out, spacing) if n_after is None else int(n_after)
    track = Track(k, c, h, spacing, E, I, A, rho, p, q, nb, na)
    vehicle = eighth_car(m_c, m_b, m_w, k_p, c_p, k_s, c_s)
    out = _run_pass(
        track, rho, A, p, q, vehicle, hertz_G(R),
        -float(lead_in), (n_sec - 1) * spacing + lead_out, speed, dt, roughness, supports,
        _sleepers_to_store(sleepers, store_sleeper_forces, n_sec), return_states,
    )
    out["contact_force"] = out["contact_force"][:, 0]
    out["z_wheel"] = out["z"][:, 2]
    out["rail_deflection"] = out["rail_deflection"][:, 0]
    out["roughness"] = out["roughness"][:, 0]
    return out


def reference_car_pass(
    k,
    c,
    h,
    spacing,
    E,
    I,
    A,
    rho,
    p,
    q,
    m_c,
    I_c,
    m_b,
    I_b,
    m_w,
    k_p,
    c_p,
    k_s,
    c_s,
    R,
    axle_offsets,
    speed,
    dt,
    roughness=None,
    supports="linear",
    lead_in=20.0,
    lead_out=20.0,
    sleepers=None,
    store_sleeper_forces=False,
    return_states=False,
    n_before=None,
    n_after=None,
):
    """One dynamic pass of a four-axle car (the half on one rail) over the padded section.

    Vehicle: :func:`four_axle_car` (car body bounce/pitch, two bogies bounce/pitch, four
    wheels; m_c, I_c, m_b, I_b, m_w in kg and kg m^2; k_p, k_s in N/m; c_p, c_s in N s/m;
    axle_offsets o_j (m) behind the leading axle, o_1 = 0 < o_2 < o_3 < o_4).  Wheel j sits
    at x_j = x_lead - o_j; P_j = ((z_wj - w_rail(x_j) + eta(x_j)) / G)^(3/2) or 0 (loss of
    contact), G = 4.57e-8 R^-0.149; the rail carries every P_j through the Hermite shape
    functions of its element.  Track, supports and integration as
    :func:`reference_pass_tensionless` (``supports`` "linear" or "tensionless"); the four
    contacts are solved together, exactly, each step (nonlinear Gauss-Seidel over the
    wheels with a monotone Newton solve per wheel, on the approaches with the combined 4 x 4
    compliance of vehicle and rail, to a residual of 1e-12 of the static approach; inside
    the support active-set iteration).

    Travel: the leading axle runs from x = -lead_in to (N-1) spacing + lead_out + o_4, so
    every axle starts at least lead_in before the section and ends at least lead_out past
    it; the rail is padded by ceil((lead_in + o_4)/spacing) sleepers before and
    ceil((lead_out + o_4)/spacing) after (the rear axle starts, and the leading axle ends,
    near a free rail end, as the single wheel of ``reference_pass`` does); ``n_before`` /
    ``n_after`` override these padding sleeper counts.  The car starts in static
    equilibrium (vehicle and track, all wheels loaded).

    Returns
    -------
    dict with ``position`` (leading axle, m), ``time`` (s), ``wheel_position``
    (n_steps x 4, m), ``contact_force`` (n_steps x 4, N), ``z_wheel`` (n_steps x 4, m),
    ``z`` / ``zdot`` (all 10 vehicle DOFs), ``rail_deflection`` (under each wheel, m),
    ``peak_sleeper_force`` (per section sleeper, N), ``sleeper_force`` (n_steps x chosen
    sleepers, N), ``static_axle_loads`` (4, N), ``n_supports_in_contact``,
    ``n_supports_resting``, ``iterations``.
    """
    k = _positive(k, "k")
    n_sec = k.size
    car = four_axle_car(m_c, I_c, m_b, I_b, m_w, k_p, c_p, k_s, c_s, axle_offsets)
    o4 = float(car.offsets[-1])
    nb = n_padding_sleepers(lead_in + o4, spacing) if n_before is None else int(n_before)
    na = n_padding_sleepers(lead_out + o4, spacing) if n_after is None else int(n_after)
    track = Track(k, c, h, spacing, E, I, A, rho, p, q, nb, na)
    out = _run_pass(
        track, rho, A, p, q, car, hertz_G(R),
        -float(lead_in), (n_sec - 1) * spacing + lead_out + o4, speed, dt, roughness, supports,
        _sleepers_to_store(sleepers, store_sleeper_forces, n_sec), return_states,
    )
    out["z_wheel"] = out["z"][:, car.wheels]
    out["axle_offsets"] = car.offsets
    return out
