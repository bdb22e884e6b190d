"""The moving-window pass kernel for several axles and either support model.

:mod:`railvti.integrator` runs the paper's model (one wheel of the 1/8 car on linear supports) on
its own kernel, unchanged and bit for bit reproducible. This kernel runs the rest: tensionless
supports (:mod:`railvti.supports`), vehicles with several wheels on the rail, or both. For one
wheel on linear supports it agrees with the paper's kernel to rounding (tests/test_window.py).

Windows. The axles are grouped into *clusters*: neighbouring axles whose windows (``W`` sleepers
behind the last and ahead of the first axle of a cluster, as in the paper's kernel) would come
closer than four sleepers share one window. Windows therefore never overlap: every rail node
belongs to at most one window, outside the windows the rail stays at its unloaded static state,
and each window moves on by one node when its leading axle crosses a sleeper. Within a window
the axles couple through the rail exactly; windows couple through the vehicle only (the rail
between them is at rest to the window's truncation error). The cost of a step is the sum of the
windows' sizes plus a fixed amount per axle, not the track length. Where a train's bogies chain
into one long window (freight wagons, close across each coupling), each axle's unit responses are
kept on its *reach* (:func:`_axle_responses`, below 1e-10 of their peak beyond it), and its
superposition, couplings and peaks work on that reach: the work per axle does not grow with the
number of cars (docs/theory.md, "Moving window", "Long windows").

One step, solved exactly (all within a window's factorisation, see :mod:`railvti.banded`):

1. the Newmark effective load of each window (three-node stencil plus the supports' terms);
2. its free response (no contact forces) and, when an axle has moved to a new bay or the
   window's matrix changed, the responses to unit loads on that bay's four DOFs;
3. the contact forces of all wheels: with the free indentations ``delta_free`` and the combined
   compliance ``C`` of vehicle and rail (symmetric positive definite), ``P_j = H(delta_free_j -
   sum_m C_jm P_m)`` with the Hertz law ``H`` (zero for no indentation). This is the minimum of a
   strictly convex function; one wheel is the scalar cubic of
   :func:`railvti.contact.solve_condensed`, several are solved by exact coordinate descent
   (Gauss-Seidel with that scalar solve per wheel, :func:`_contact_gauss_seidel`), which
   converges for such problems. Because the coupling within one time step is weak (the rail's
   and the wheels' inertia dominate a step's compliance), Jacobi sweeps converge too and are
   tried first: the wheels' scalar solves are then independent, and started from the
   extrapolated forces two sweeps are the rule (the second confirms the first; 2.0 per step
   measured for trains). Couplings below the rounding of a wheel's own
   compliance (between bogies) are not formed (:func:`_pair_blocks`);
4. tensionless supports: the support law makes each step nonlinear in the rail too. Every
   support node is in one of three states -- *free* (no force), *in contact* (``k delta + c
   delta'``) or *resting* (``delta = 0`` exactly, force between 0 and the damper's jump
   ``c delta'`` at touchdown: the maximal monotone closure of the law, needed because a
   spring-damper that is touched again with ``delta' > 0`` carries ``c delta'`` at once and a
   step can then have no solution with the support either free or in contact). From the
   previous step's states, the step is solved (1-3, with resting nodes as linear constraints
   ``u = -d``, their forces as Lagrange multipliers), every node's state is checked against the
   solution, the nodes that violate theirs change state, only the window blocks between a
   changed node and the middle are re-factorised (:func:`railvti.banded.twisted_update`), and
   the step is solved again until no node changes. This is the primal-dual active-set method,
   a semismooth Newton method for the step's monotone equations: it ends with the exact
   solution of the step (complementarity holds to rounding) after one extra solve per change of
   contact, of which there are a few per sleeper bay. Forces within 1e-9 of the static wheel
   load of zero count as zero (rounding).
5. the Newmark update, support forces and their peaks (per axle: a node's force is attributed
   to the nearest axle of its window, so each sleeper gets one load cycle per axle even where
   the force of two close axles merges into one hump).

A single car on linear supports (one window, one vehicle block) runs on
:func:`single_window_kernel`: the same step, written for that case without the general kernel's
window, block and support-state bookkeeping, and with the rail's Newmark update kept in the
effective load's predictor parts alone. It agrees with the general kernel to rounding (1e-11
of the forces over a pass) and costs about two thirds of its step.

References
----------
.. [1] M. Hintermüller, K. Ito, K. Kunisch, "The primal-dual active set strategy as a semismooth
   Newton method", SIAM J. Optim. 13 (2002) 865-888, doi:10.1137/S1052623401383558.
.. [2] P. Tseng, "Convergence of a block coordinate descent method for nondifferentiable
   minimization", J. Optim. Theory Appl. 109 (2001) 475-494, doi:10.1023/A:1017501703105.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from .banded import FAST, twisted_factor, twisted_solve, twisted_update
from .contact import solve_condensed

#: support states of the tensionless model
FREE, CONTACT, RESTING = 0, 1, 2

#: largest number of active-set rounds in one step before the kernel gives up
MAX_ACTIVE_SET = 60
#: largest number of resting supports in one window at one step
MAX_RESTING = 8
#: Gauss-Seidel sweeps allowed for the contact forces of several wheels
MAX_SWEEPS = 200
#: Jacobi sweeps for them before Gauss-Seidel takes over (see general_kernel)
JACOBI_SWEEPS = 8


@nb.njit(cache=True, nogil=True, inline="always")
def newmark_constants(dt):
    """The average-acceleration Newmark constants ``a0 .. a5`` (beta = 1/4, gamma = 1/2) of a
    step ``dt``: ``a0 = 1/(beta dt^2)``, ``a1 = gamma/(beta dt)``, ``a2 = 1/(beta dt)``,
    ``a3 = 1/(2 beta) - 1``, ``a4 = gamma/beta - 1``, ``a5 = dt/2 (gamma/beta - 2)``."""
    beta, gamma = 0.25, 0.5
    return (1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt), 1.0 / (2.0 * beta) - 1.0,
            gamma / beta - 1.0, dt / 2.0 * (gamma / beta - 2.0))


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _newmark_update(t, u, v, a, Y, Z, n, nm, p, dt):
    """Newmark update of one DOF family of a window (displacements ``t`` new, ``u`` old), and
    its parts of the next step's effective load: ``Y = y1 + p y2`` (times M) and ``Z = y2``
    (times ``q Kr`` and the dampers), with ``y1 = a0 u + a2 v + a3 a``, ``y2 = a1 u + a4 v + a5 a``;
    ``nm = (a0, .., a5)`` from :func:`newmark_constants` (gamma = 1/2).
    Two loops, each writing few arrays, so that both vectorise (the compiler gives up on a loop
    whose arrays would need too many run-time overlap checks)."""
    a0c, a1c, a2c, a3c, a4c, a5c = nm
    gamma = 0.5
    for j in range(n):
        i = j + 1
        un = t[j]
        an = a0c * (un - u[i]) - a2c * v[i] - a3c * a[i]
        v[i] = v[i] + dt * ((1.0 - gamma) * a[i] + gamma * an)
        a[i] = an
        u[i] = un
    for i in range(1, n + 1):
        y2 = a1c * u[i] + a4c * v[i] + a5c * a[i]
        Y[i] = (a0c * u[i] + a2c * v[i]) + (a3c * a[i] + p * y2)
        Z[i] = y2


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _predictor_update(t, Y, Z, n, nm, p, forces, R, s, k, c):
    """Newmark update of one DOF family of a window carried in the predictor parts of the next
    effective load alone (docs/theory.md, "Time integration: Newmark"): with the
    average-acceleration constants (a3 = a4 = 1, a5 = 0, a1 a2 = 2 a0) Newmark's
    ``v' = a1 u' - y2`` and ``a' = a0 u' - y1``, so ``y2' = 2 a1 u' - y2`` and
    ``y1' = 4 a0 u' - a2 y2 - y1``, and with ``Y = y1 + p y2``, ``Z = y2``:
    ``Y' = (4 a0 + 2 p a1) u' - Y - a2 Z``. ``t``: the new displacements (``u'``, index ``j``
    for node ``j``; ``Y, Z`` with the always-zero node first); ``nm`` from
    :func:`newmark_constants`. With ``forces`` (the deflections on linear supports) the
    supports' forces ``R = s + k u' + c v'`` are formed in the same loop. Displacements,
    velocities and accelerations need not be stored: one loop writing two or three arrays
    instead of :func:`_newmark_update`'s two loops writing five."""
    a0c, a1c, a2c = nm[0], nm[1], nm[2]
    c2z = 2.0 * a1c
    cyu = 4.0 * a0c + 2.0 * p * a1c
    for j in range(n):
        i = j + 1
        u = t[j]
        zo = Z[i]
        Z[i] = c2z * u - zo
        Y[i] = (cyu * u - Y[i]) - a2c * zo
        if forces:
            R[j] = s[j] + (k[j] * u + c[j] * (a1c * u - zo))


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _vehicle_update(z, zdv, zdd, zn, n, nm, dt):
    """Newmark update (gamma = 1/2) of ``n`` vehicle DOFs to the new displacements ``zn``:
    velocities ``zdv`` and accelerations ``zdd`` in place, ``z`` becomes ``zn``."""
    a0c, a2c, a3c = nm[0], nm[2], nm[3]
    gamma = 0.5
    for i in range(n):
        znew = zn[i]
        an = a0c * (znew - z[i]) - a2c * zdv[i] - a3c * zdd[i]
        zdv[i] = zdv[i] + dt * ((1.0 - gamma) * zdd[i] + gamma * an)
        zdd[i] = an
        z[i] = znew


@nb.njit(cache=True, nogil=True)
def shift(x, n):
    """Move a node-wise window array on by one node (index 1 .. n are the window's nodes)."""
    for j in range(1, n):
        x[j] = x[j + 1]
    x[n] = 0.0


@nb.njit(cache=True, nogil=True)
def _unit_load_response(sinv, qr, n, node, dof, xd, xr, rd, rr):
    """Response ``(xd, xr)`` of an ``n``-node window to a unit load on one DOF of ``node``
    (0: deflection, 1: rotation)."""
    for j in range(n):
        rd[j] = 0.0
        rr[j] = 0.0
    if dof == 0:
        rd[node] = 1.0
    else:
        rr[node] = 1.0
    twisted_solve(sinv, qr, rd, rr, xd, xr, n)


@nb.njit(cache=True, nogil=True, inline="always")
def _support_terms(state, k, c, s, d, a1c, a_rail0):
    """A node's share of the effective matrix diagonal, its damper term and constant load, by
    state: in contact ``(k + a1 c, c, s - k d)``, free or resting ``(0, 0, s)``."""
    if state == CONTACT:
        return a_rail0 + k + a1c * c, c, s - k * d
    return a_rail0, 0.0, s


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _window_load(Mg, Mc, Kg, Kc, q, Yd, Yr, Zd, Zr, cs, es, rd, rr, nv):
    """Effective load of one window: the rail's ``M Y + q Kr Z`` over each node and its two
    neighbours (sums written as trees: they are on the critical path of the step) plus the
    supports' damper and constant terms (``cs`` times the damper part ``Z``, plus ``es``, zero
    for linear supports)."""
    m0, m1, m2 = Mg[0], Mg[1], Mg[2]
    c0, c1, c2, c3 = Mc[0], Mc[1], Mc[2], Mc[3]
    k0, k1, k2 = Kg[0], Kg[1], Kg[2]
    d0, d1, d2, d3 = Kc[0], Kc[1], Kc[2], Kc[3]
    for j in range(nv):
        i = j + 1
        rd[j] = ((((m0 * Yd[i] + m1 * Yr[i]) + (c0 * (Yd[i + 1] + Yd[i - 1]) + (c1 * Yr[i + 1] + c2 * Yr[i - 1])))
                  + q * ((k0 * Zd[i] + k1 * Zr[i]) + (d0 * (Zd[i + 1] + Zd[i - 1]) + (d1 * Zr[i + 1] + d2 * Zr[i - 1]))))
                 + (cs[j] * Zd[i] + es[j]))
        rr[j] = (((m1 * Yd[i] + m2 * Yr[i]) + (c3 * (Yr[i + 1] + Yr[i - 1]) + (c2 * Yd[i + 1] + c1 * Yd[i - 1])))
                 + q * ((k1 * Zd[i] + k2 * Zr[i]) + (d3 * (Zr[i + 1] + Zr[i - 1]) + (d2 * Zd[i + 1] + d1 * Zd[i - 1]))))


@nb.njit(cache=True, nogil=True, inline="always")
def _unit_at(gd, Nf, a, i, n):
    """Deflection at entry ``i`` of axle ``a``'s reach (``n`` entries; zero beyond it) under a
    unit contact force at the axle."""
    if i < 0 or i >= n:
        return 0.0
    return (Nf[a, 0] * gd[a, 0, i] + Nf[a, 1] * gd[a, 1, i]) + (Nf[a, 2] * gd[a, 2, i] + Nf[a, 3] * gd[a, 3, i])


@nb.njit(cache=True, nogil=True)
def _rest_system(rgd, rnode, m, G):
    """``G[r1, r2]``: deflection at resting node ``r1`` under a unit load at resting node ``r2``."""
    for r1 in range(m):
        for r2 in range(m):
            G[r1, r2] = rgd[r2, rnode[r1]]


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _contact_gauss_seidel(dfree, Cn, nbc, nbi, Gc, tguess, Pn, tn):
    """Contact forces of several wheels, ``P_a = H(dfree_a - sum_m C_am P_m)``.

    The step's contact problem is the minimum of a strictly convex function of the forces
    (``C``, the compliance of vehicle and rail, is symmetric positive definite), solved by exact
    coordinate descent: Gauss-Seidel sweeps, each wheel's force from the exact scalar solve
    (:func:`railvti.contact.solve_condensed`) with the others' current forces, which converges
    for such problems (Tseng 2001). The wheels start from their extrapolated forces, so the first
    sweep is already accurate to the coupling (a few per cent within a time step) times the
    extrapolation error; the sweeps end once one changes no force by more than 1e-11 of the
    largest, leaving an error below that times the coupling. Returns the number of sweeps.
    """
    nax = dfree.shape[0]
    for a in range(nax):
        t = tguess[a]
        Pn[a] = t * t * t if t > 0.0 else 0.0
    for sweep in range(1, MAX_SWEEPS + 1):
        change = 0.0
        scale = 0.0
        for a in range(nax):
            df = dfree[a]
            caa = 0.0
            for i in range(nbc[a]):
                m = nbi[a, i]
                if m == a:
                    caa = Cn[a, i]
                else:
                    df -= Cn[a, i] * Pn[m]
            Pa, ta = solve_condensed(df, caa, Gc[a], tn[a] if sweep > 1 else tguess[a])
            change = max(change, abs(Pa - Pn[a]))
            scale = max(scale, Pa)
            Pn[a] = Pa
            tn[a] = ta
        if change <= 1e-11 * scale:
            return sweep
    raise RuntimeError("contact forces of several wheels: no convergence; reduce dt")


@nb.njit(cache=True, nogil=True)
def _pair_blocks(gd, gr, jbr, awin, nbc, nbi, l, Hc, Hon):
    """``Hc[a, i, r, mm]``: the rail's DOF ``r`` of wheel ``a``'s bay (deflection and rotation of
    its two nodes) under a unit load on DOF ``mm`` of the bay of wheel ``nbi[a, i]`` of the same
    window, read off the unit responses. The contact compliance of a step is then a 4 x 4
    contraction with the shape functions.

    ``Hon[a, i]`` is false where that coupling cannot reach the rounding of wheel ``a``'s own
    compliance: within one time step the rail's inertia confines a load's response to a few
    sleepers (on the continuous beam it decays like ``exp(-x (a0 m / 4 EI)^(1/4))``, about
    ``exp(-5.5 x / m)`` at dt = 1e-4; the beam elements of a 0.6 m bay, longer than that decay
    length, give about a decade per bay), so the coupling between a car's two bogies (11.5 bays
    for the locomotive's inner axles) is about 1e-11 and kept, and beyond about 16 bays it is
    below the rounding. A coupling is dropped when even its largest term, times the largest
    shape-function sum ``(2 + l)^2``, is below 1e-17 of the wheel's smaller nodal
    self-compliance (which the wheel's compliance cannot undercut by
    more than a few per cent within a bay): its share of the free indentation is then below
    1e-17 of the wheel's own term, under the rounding of the sum it enters. The coupling
    through resting supports (tensionless) goes with it: it is a product of two such decaying
    responses, each no longer than the direct one."""
    for a in range(jbr.shape[0]):
        jb = jbr[a]
        for i in range(nbc[a]):
            m2 = nbi[a, i]
            if awin[m2] != awin[a]:
                Hon[a, i] = False
                continue
            for mm in range(4):
                Hc[a, i, 0, mm] = gd[m2, mm, jb]
                Hc[a, i, 1, mm] = gr[m2, mm, jb]
                Hc[a, i, 2, mm] = gd[m2, mm, jb + 1]
                Hc[a, i, 3, mm] = gr[m2, mm, jb + 1]
        self_c = min(gd[a, 0, jb], gd[a, 2, jb + 1])
        for i in range(nbc[a]):
            m2 = nbi[a, i]
            if awin[m2] != awin[a]:
                continue
            Hon[a, i] = m2 == a or _coupled(Hc, a, i, l, self_c)


@nb.njit(cache=True, nogil=True, inline="always")
def _coupled(Hc, a, i, l, self_c):
    """Whether the pair block ``Hc[a, i]`` couples its two wheels above round-off: its largest
    entry, scaled to a force by the bay length ``l``, against 1e-17 of wheel ``a``'s own
    compliance ``self_c`` (see :func:`_pair_blocks`)."""
    big = 0.0
    for r in range(4):
        for mm in range(4):
            big = max(big, abs(Hc[a, i, r, mm]))
    return big * (2.0 + l) ** 2 > 1e-17 * self_c


@nb.njit(cache=True, nogil=True)
def _axle_responses(a, w, start, wn, a00, a_rail, B, sinv, qrf, jbr, reach, rg0, rn, gd, gr, sloc, qloc,
                    tmpd, tmpr):
    """Responses ``gd[a], gr[a]`` of window ``w`` to unit loads on the four DOFs of axle ``a``'s
    bay ``jbr[a]``, on the axle's *reach*: the ``reach`` nodes either side of the bay, clipped to
    the window (``rg0[a]``, ``rn[a]``: its first global node and node count).

    Within one time step a load's response decays by about a decade per bay (the rail's inertia
    dominates the step's stiffness, see :func:`_pair_blocks`); ``reach`` is where it has fallen
    below 1e-10 of its peak on the unsupported rail, which bounds it on any supports
    (:func:`railvti.integrator.response_reach`). The window is therefore clamped at the reach's
    ends and only the reach factorised: the response differs from the whole window's by less
    than 1e-10 of its peak, and a pass's forces by 2-3e-11 of the largest (the size of the
    rounding differences between the kernels). A reach that spans the
    whole window uses the window's own factorisation (the same numbers as before windows were
    cut into reaches)."""
    nw = wn[w]
    jb = jbr[a]
    j0 = max(0, jb - reach)
    j1 = min(nw, jb + 2 + reach)
    rg0[a] = start[w] + j0
    rn[a] = j1 - j0
    if j0 == 0 and j1 == nw:
        for mm in range(4):
            _unit_load_response(sinv[w], qrf[w], nw, jb + mm // 2, mm % 2, gd[a, mm], gr[a, mm], tmpd, tmpr)
    else:
        twisted_factor(a00[w, j0:j1], a_rail[1], a_rail[2], B, sloc, qloc)
        for mm in range(4):
            _unit_load_response(sloc, qloc, j1 - j0, jb - j0 + mm // 2, mm % 2, gd[a, mm], gr[a, mm],
                                tmpd, tmpr)


@nb.njit(cache=True, nogil=True)
def _pair_rows(gd, gr, jbr, rg0, rn, start, awin, nbc, nbi, l, Hc, Hon, dirty):
    """:func:`_pair_blocks` for the wheels whose responses changed (``dirty`` 1) and the wheels
    coupled to them, with the responses held on each axle's reach (zero beyond it). The work is
    proportional to the changed wheels, not to all wheels of the train."""
    nax = jbr.shape[0]
    for m in range(nax):
        if dirty[m] == 1:
            for i in range(nbc[m]):
                a = nbi[m, i]
                if dirty[a] == 0:
                    dirty[a] = 2  # coupled to a changed wheel: its row is redone, nothing more
    for a in range(nax):
        if dirty[a] == 0:
            continue
        dirty[a] = 0
        ga = start[awin[a]] + jbr[a]
        for i in range(nbc[a]):
            m2 = nbi[a, i]
            if awin[m2] != awin[a]:
                Hon[a, i] = False
                continue
            for t in range(2):
                o = ga + t - rg0[m2]
                inside = 0 <= o < rn[m2]
                for mm in range(4):
                    Hc[a, i, 2 * t, mm] = gd[m2, mm, o] if inside else 0.0
                    Hc[a, i, 2 * t + 1, mm] = gr[m2, mm, o] if inside else 0.0
        oa = ga - rg0[a]
        self_c = min(gd[a, 0, oa], gd[a, 2, oa + 1])
        for i in range(nbc[a]):
            m2 = nbi[a, i]
            if awin[m2] != awin[a]:
                continue
            Hon[a, i] = m2 == a or _coupled(Hc, a, i, l, self_c)


@nb.njit(cache=True, nogil=True)
def _solve_small(A, b, m):
    """Solve the ``m x m`` symmetric positive definite system ``A x = b`` in place (Cholesky);
    ``b`` becomes ``x``. Used for the few resting supports of a window."""
    for j in range(m):
        s = A[j, j]
        for t in range(j):
            s -= A[j, t] * A[j, t]
        A[j, j] = np.sqrt(s)
        for i in range(j + 1, m):
            s = A[i, j]
            for t in range(j):
                s -= A[i, t] * A[j, t]
            A[i, j] = s / A[j, j]
    for i in range(m):
        s = b[i]
        for t in range(i):
            s -= A[i, t] * b[t]
        b[i] = s / A[i, i]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for t in range(i + 1, m):
            s -= A[t, i] * b[t]
        b[i] = s / A[i, i]


@nb.njit(cache=True, nogil=True)
def _coupling_lists(wax0, wax1, offset, blk, wdof, loc, zu, near):
    """Each wheel's coupled wheels: those of its vehicle block (through the suspension) and of
    its window (through the rail) within ``near`` [m], itself included.

    Wheels of one window couple through the rail only where one's bay is in the other's reach
    (``near`` = reach + 3 bays); the lists stay short however long the window, and so do the
    arrays (a train's nax x nax blocks would not stay in the cache). Returns ``(awin, nbc, nbi,
    cv, mirror)``: per wheel its window, the number and indices of its coupled wheels, the
    vehicle's part of their compliance, and ``mirror[a, i]``, wheel a's place in the list of its
    i-th coupled wheel (the lists are symmetric), so that each pair's compliance is formed once
    (C is symmetric)."""
    nax = offset.shape[0]
    awin = np.zeros(nax, np.int64)
    for w in range(wax0.shape[0]):
        for a in range(wax0[w], wax1[w]):
            awin[a] = w
    nbc = np.zeros(nax, np.int64)
    for a in range(nax):
        for m2 in range(nax):
            if blk[m2] == blk[a] or (awin[m2] == awin[a] and abs(offset[m2] - offset[a]) <= near):
                nbc[a] += 1
    nbw = 1
    for a in range(nax):
        nbw = max(nbw, nbc[a])
    nbi = np.zeros((nax, nbw), np.int64)
    cv = np.zeros((nax, nbw))
    nbc[:] = 0
    for a in range(nax):
        for m2 in range(nax):
            if blk[m2] == blk[a] or (awin[m2] == awin[a] and abs(offset[m2] - offset[a]) <= near):
                nbi[a, nbc[a]] = m2
                cv[a, nbc[a]] = -zu[blk[a], wdof[a], loc[m2]] if blk[m2] == blk[a] else 0.0
                nbc[a] += 1
    mirror = np.zeros((nax, nbw), np.int64)
    for a in range(nax):
        for i in range(nbc[a]):
            m2 = nbi[a, i]
            for i2 in range(nbc[m2]):
                if nbi[m2, i2] == a:
                    mirror[a, i] = i2
    return awin, nbc, nbi, cv, mirror


@nb.njit(cache=True, nogil=True, inline="always")
def _nearest_axle_peaks(peak, force, sax, start, a_first, na, n, offset, cut):
    """Raise each axle's peak support forces ``peak[a, offset + j]`` by the window's node forces
    ``force[j]`` (``j < n``), a node attributed to the nearest of the window's axles ``a_first ..
    a_first + na - 1`` (axle positions ``sax`` in nodes, window's first node ``start``): the
    peaks of one pass are then those each axle caused (docs/theory.md, "Long windows")."""
    if na == 1:
        for j in range(n):
            # "+ 0.0" (the same value: forces are not -0.0) keeps LLVM from turning the max
            # into a conditional (masked) store, slow on x86 (found with perf in the two-layer
            # kernel)
            peak[a_first, offset + j] = max(peak[a_first, offset + j], force[j]) + 0.0
        return
    # cut[i] is the first node of the i-th axle's part, counted from the window's rear
    cut[0] = 0
    for i in range(1, na):
        ab = a_first + na - i  # the axle behind the midpoint
        mid = 0.5 * (sax[ab] + sax[ab - 1]) - start
        cut[i] = min(max(int(np.floor(mid)) + 1, 0), n)
    cut[na] = n
    for i in range(na):
        ab = a_first + na - 1 - i
        for j in range(cut[i], cut[i + 1]):
            peak[ab, offset + j] = max(peak[ab, offset + j], force[j]) + 0.0


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def general_kernel(track, rail, geometry, windows, axles, vehicle, options, out):
    """Run one pass (see the module notes). Arguments are grouped:

    ``track = (k, c, s, d, a0)``: padded support stiffness [N/m], damping [N s/m], unloaded
    support force [N] and compression [m] per node, and the unloaded DOF vector ``a0``.
    ``rail = (Mg, Mc, Kg, Kc, a_rail, Bc, p, q)``: the rail's node blocks
    (:func:`railvti.integrator.node_blocks`). ``geometry = (l, x_nodes0, dt, speed, x_start,
    n_steps, W)``. ``windows = (start, n_nodes, span, first_axle, last_axle, u0d, u0r)``:
    per window its first node, node count, the node span of its axles, its axle range and the
    initial static displacements. ``axles = (offset, rough, G, P0)``: per axle its distance
    behind the leading axle [m], rail irregularity per step [m] (shape ``(steps + 1, axles)``, or
    ``(1, axles)``: the same for every step, as for a smooth rail), Hertz coefficient and static
    load [N]. ``vehicle = (z0, zc, Az, Av, Aa, zu, block, wdof, local, block_axles, n_block_axles)``:
    per vehicle block (car) its initial state, the (transposed) Newmark matrices of its free step
    and its response ``zu`` to unit contact forces; per axle its block, wheel DOF and index within the
    block; per block its axles.
    ``options = (tensionless, hist_nodes, reach)``: the support model, the padded nodes whose force
    histories are kept and the reach of an axle's unit responses (:func:`_axle_responses`). ``out = (P, zw, hist, position, time)``: arrays the
    kernel fills, of shapes ``(steps + 1, axles)`` twice, ``(steps + 1, len(hist_nodes))`` and
    ``(steps + 1,)`` twice, allocated by the caller (as views of one buffer, which malloc
    serves from the previous pass's memory: see ``integrator._general_pass``).

    Returns ``(P, zw, peak_axle, hist, stats, position, time)``: contact force and wheel
    displacement per step and axle, the peak support force per axle and padded node, the force
    histories of ``hist_nodes``, and solver statistics ``(active-set rounds, largest rounds in
    a step, resting events, contact sweeps, contact solves finished by Gauss-Seidel)``.
    """
    k, c, s, d, a0 = track
    Mg, Mc, Kg, Kc, a_rail, Bc, p, q = rail
    l, x_nodes0, dt, speed, x_start, n_steps, W = geometry
    start_in, wn, wspan, wax0, wax1, u0d, u0r = windows
    offset, rough, Gc, P0 = axles
    z0, zc, Az, Av, Aa, zu, blk, wdof, loc, bax, nbax = vehicle
    tensionless, hist_nodes, reach = options
    B = Bc.reshape(2, 2)
    inv_l = 1.0 / l
    nm = newmark_constants(dt)
    a0c, a1c, a2c, a3c, a4c, a5c = nm

    nwin = wn.shape[0]
    nax = offset.shape[0]
    nblk = z0.shape[0]
    nbd = z0.shape[1]
    nmax = 0
    for w in range(nwin):
        nmax = max(nmax, wn[w])
    vmax = (nmax + 7) // 8 * 8
    wv = np.empty(nwin, np.int64)
    for w in range(nwin):
        wv[w] = (wn[w] + 7) // 8 * 8
    start = start_in.copy()
    n_nodes = k.shape[0]
    fscale = 0.0
    for a in range(nax):
        fscale = max(fscale, P0[a])
    ftol = 1e-9 * fscale

    # node-wise window state with one always-zero node either side (index j + 1 is node j):
    # the predictor parts Y, Z of the effective load only (see the rail's update below)
    Yd = np.zeros((nwin, vmax + 2))
    Yr = np.zeros((nwin, vmax + 2))
    Zd = np.zeros((nwin, vmax + 2))
    Zr = np.zeros((nwin, vmax + 2))
    # window copies of the supports, their state and the terms that depend on it
    kw = np.zeros((nwin, vmax))
    cw = np.zeros((nwin, vmax))
    sw = np.zeros((nwin, vmax))
    dw = np.zeros((nwin, vmax))
    st = np.zeros((nwin, vmax), np.int64)
    cs = np.zeros((nwin, vmax))   # damper coefficient in the effective load
    es = np.zeros((nwin, vmax))   # constant support term of the effective load
    Rw = np.zeros((nwin, vmax))   # support force of the current step
    rd = np.zeros((nwin, vmax))
    rr = np.zeros((nwin, vmax))
    fd = np.zeros((nwin, vmax))
    fr = np.zeros((nwin, vmax))
    td = np.zeros((nwin, vmax))
    tr = np.zeros((nwin, vmax))
    tmpd = np.zeros(vmax)
    tmpr = np.zeros(vmax)
    # factors of each window, stored flat and seen through exactly sized (contiguous) views
    a00 = np.zeros((nwin, nmax))
    sinv = np.zeros((nwin, 3, nmax))
    qrf = np.zeros((nwin, 4, nmax))
    # resting supports: per window count, nodes, unit responses and multipliers
    nrest = np.zeros(nwin, np.int64)
    rnode = np.zeros((nwin, MAX_RESTING), np.int64)
    rgd = np.zeros((nwin, MAX_RESTING, vmax))
    rgr = np.zeros((nwin, MAX_RESTING, vmax))
    lam0 = np.zeros((nwin, MAX_RESTING))
    lam1 = np.zeros((nwin, MAX_RESTING, nax))
    lam = np.zeros((nwin, MAX_RESTING))
    Gm = np.zeros((MAX_RESTING, MAX_RESTING))
    rhs = np.zeros(MAX_RESTING)
    # per axle: bay, shape functions, unit responses of its bay, peaks. The unit responses of
    # an axle are kept on its *reach*, the ``reach`` nodes either side of its bay (clipped to the
    # window), beyond which they are below 1e-10 of their peak: a long window (a freight train's
    # bogies chain into one) then costs each axle a fixed amount of work, not one proportional to
    # the window (see _axle_responses).
    ebay = np.zeros(nax, np.int64)
    sax = np.zeros(nax)             # position in bays
    gbay = np.full(nax, -1, np.int64)  # global bay of the responses held (-1: none)
    jbr = np.zeros(nax, np.int64)      # that bay, counted in the window
    rlen = min(vmax, 2 * reach + 2)
    rg0 = np.zeros(nax, np.int64)      # global node of the responses' first entry
    rn = np.zeros(nax, np.int64)       # number of nodes of the responses
    Nf = np.zeros((nax, 4))
    gd = np.zeros((nax, 4, rlen))
    gr = np.zeros((nax, 4, rlen))
    sloc = np.zeros((3, rlen))
    qloc = np.zeros((4, rlen))
    peak_ax = np.empty((nax, n_nodes))
    for a in range(nax):
        for g in range(n_nodes):
            peak_ax[a, g] = s[g]
    cut = np.zeros(nax + 1, np.int64)
    dirty = np.zeros(nax, np.int64)  # 1: the axle's responses changed (see _pair_rows)

    for w in range(nwin):
        n = wn[w]
        for j in range(n):
            g = start[w] + j
            kw[w, j] = k[g]
            cw[w, j] = c[g]
            sw[w, j] = s[g]
            dw[w, j] = d[g]
            if tensionless:
                st[w, j] = CONTACT if d[g] + u0d[w, j] > 0.0 else FREE
            else:
                st[w, j] = CONTACT
            a00[w, j], cs[w, j], es[w, j] = _support_terms(st[w, j], kw[w, j], cw[w, j], sw[w, j],
                                                           dw[w, j], a1c, a_rail[0])
            if tensionless:
                Rw[w, j] = kw[w, j] * max(0.0, dw[w, j] + u0d[w, j]) if st[w, j] == CONTACT else 0.0
            else:
                Rw[w, j] = sw[w, j] + kw[w, j] * u0d[w, j]
            # at rest: y1 = a0 u, y2 = a1 u
            Zd[w, j + 1] = a1c * u0d[w, j]
            Zr[w, j + 1] = a1c * u0r[w, j]
            Yd[w, j + 1] = a0c * u0d[w, j] + p * Zd[w, j + 1]
            Yr[w, j + 1] = a0c * u0r[w, j] + p * Zr[w, j + 1]
        twisted_factor(a00[w, :n], a_rail[1], a_rail[2], B, sinv[w], qrf[w])
        for a in range(wax0[w], wax1[w]):
            for j in range(n):
                peak_ax[a, start[w] + j] = max(peak_ax[a, start[w] + j], Rw[w, j])

    z = z0.copy()
    zdv = np.zeros((nblk, nbd))
    zdd = np.zeros((nblk, nbd))
    zfree = np.zeros((nblk, nbd))
    # flat views of the vehicle state, and each block's unit responses row by row of its axles
    nz = nblk * nbd
    zf, zdvf, zddf, zfl = z.reshape(nz), zdv.reshape(nz), zdd.reshape(nz), zfree.reshape(nz)
    zub = np.zeros((nblk, bax.shape[1], nbd))
    for b in range(nblk):
        for r in range(nbax[b]):
            for i in range(nbd):
                zub[b, r, i] = zu[b, i, loc[bax[b, r]]]
    P, zw, hist, position, time = out
    nh = hist_nodes.shape[0]
    Pn = P0.copy()
    tn = np.empty(nax)
    tp1 = np.empty(nax)
    tp2 = np.empty(nax)
    tj = np.empty(nax)
    Pj = np.empty(nax)
    dfn = np.empty(nax)
    caa = np.empty(nax)
    for a in range(nax):
        P[0, a] = P0[a]
        zw[0, a] = z[blk[a], wdof[a]]
        tn[a] = np.sqrt(Gc[a] * P0[a] ** (2.0 / 3.0) / Gc[a])
        tp1[a] = tn[a]
        tp2[a] = tn[a]
    position[0] = x_start
    time[0] = 0.0
    dfree = np.zeros(nax)
    wa = np.zeros(nax)
    tguess = np.zeros(nax)
    n_rounds = 0
    max_rounds = 0
    n_rest_events = 0
    n_sweeps = 0
    n_gs = 0

    for m in range(nh):
        hist[0, m] = s[hist_nodes[m]]
        for w in range(nwin):
            if start[w] <= hist_nodes[m] < start[w] + wn[w]:
                hist[0, m] = Rw[w, hist_nodes[m] - start[w]]

    awin, nbc, nbi, cv, mirror = _coupling_lists(wax0, wax1, offset, blk, wdof, loc, zu, (reach + 3) * l)
    nbw = nbi.shape[1]
    Cn = np.zeros((nax, nbw))
    # Hc[a, i, :, mm]: the rail at wheel a's bay DOFs under a unit load on DOF mm of the bay of
    # its i-th coupled wheel; refreshed when a bay or a factorisation changes, not every step
    Hc = np.zeros((nax, nbw, 4, 4))
    Hon = np.zeros((nax, nbw), np.bool_)
    stale = True

    rough_step = 1 if rough.shape[0] > 1 else 0  # one row: a smooth rail, the same every step
    for n in range(1, n_steps + 1):
        x = x_start + speed * dt * n
        nr = n * rough_step
        # --- windows follow their leading axle
        for w in range(nwin):
            a = wax0[w]
            e = int((x - offset[a] - x_nodes0) * inv_l + 1e-12)
            target = e - W - wspan[w]
            if start[w] < target:
                nw = wn[w]
                old_start = start[w]
                while start[w] < target:
                    for arr in (Yd, Yr, Zd, Zr):
                        shift(arr[w], nw)
                    for j in range(nw - 1):
                        kw[w, j] = kw[w, j + 1]
                        cw[w, j] = cw[w, j + 1]
                        sw[w, j] = sw[w, j + 1]
                        dw[w, j] = dw[w, j + 1]
                        st[w, j] = st[w, j + 1]
                        cs[w, j] = cs[w, j + 1]
                        es[w, j] = es[w, j + 1]
                        a00[w, j] = a00[w, j + 1]
                    start[w] += 1
                    g = start[w] + nw - 1
                    j = nw - 1
                    kw[w, j] = k[g]
                    cw[w, j] = c[g]
                    sw[w, j] = s[g]
                    dw[w, j] = d[g]
                    st[w, j] = CONTACT if (not tensionless or d[g] > 0.0) else FREE
                    a00[w, j], cs[w, j], es[w, j] = _support_terms(st[w, j], k[g], c[g], s[g], d[g],
                                                                   a1c, a_rail[0])
                    # resting nodes move with the window (one that leaves it is dropped)
                    m2 = 0
                    for r in range(nrest[w]):
                        if rnode[w, r] > 0:
                            rnode[w, m2] = rnode[w, r] - 1
                            m2 += 1
                    nrest[w] = m2
                twisted_factor(a00[w, :nw], a_rail[1], a_rail[2], B, sinv[w], qrf[w])
                # responses that met the window's old ends, or that its new rear end cuts, change
                # with the window; the others are the same (the matrix of their reach is)
                for b in range(wax0[w], wax1[w]):
                    if rg0[b] < start[w] or rg0[b] == old_start or rg0[b] + rn[b] == old_start + nw:
                        gbay[b] = -1
        # --- axles: bay, shape functions, unit responses of the bay
        for a in range(nax):
            sa = (x - offset[a] - x_nodes0) * inv_l
            sax[a] = sa
            e = int(sa + 1e-12)
            xi = sa - e
            xi2 = xi * xi
            xi3 = xi2 * xi
            Nf[a, 0] = 1.0 - 3.0 * xi2 + 2.0 * xi3
            Nf[a, 1] = l * (xi - 2.0 * xi2 + xi3)
            Nf[a, 2] = 3.0 * xi2 - 2.0 * xi3
            Nf[a, 3] = l * (-xi2 + xi3)
            ebay[a] = e
        for w in range(nwin):
            for a in range(wax0[w], wax1[w]):
                jbr[a] = ebay[a] - start[w]
                if ebay[a] != gbay[a]:
                    _axle_responses(a, w, start, wn, a00, a_rail, B, sinv, qrf, jbr, reach, rg0, rn,
                                    gd, gr, sloc, qloc, tmpd, tmpr)
                    gbay[a] = ebay[a]
                    dirty[a] = 1
                    stale = True
        if stale:
            _pair_rows(gd, gr, jbr, rg0, rn, start, awin, nbc, nbi, l, Hc, Hon, dirty)
            stale = False
        # --- effective loads, vehicle free response, unloaded rail under each wheel
        for w in range(nwin):
            _window_load(Mg, Mc, Kg, Kc, q, Yd[w], Yr[w], Zd[w], Zr[w], cs[w], es[w], rd[w], rr[w], wv[w])
        for b in range(nblk):
            # z_free = zc + Az z + Av z' + Aa z'', column by column (the matrices are stored
            # transposed) so that the products vectorise
            for i in range(nbd):
                zfree[b, i] = zc[b, i]
            for m2 in range(nbd):
                cz, cvel, cacc = z[b, m2], zdv[b, m2], zdd[b, m2]
                for i in range(nbd):
                    zfree[b, i] += (cz * Az[b, m2, i] + cvel * Av[b, m2, i]) + cacc * Aa[b, m2, i]
        for a in range(nax):
            ie = 2 * ebay[a]
            wa[a] = (Nf[a, 0] * a0[ie] + Nf[a, 1] * a0[ie + 1]) + (Nf[a, 2] * a0[ie + 2] + Nf[a, 3] * a0[ie + 3])
            if tp2[a] > 0.0:
                tguess[a] = 3.0 * (tn[a] - tp1[a]) + tp2[a]
            else:
                tguess[a] = tn[a]
            tp2[a] = tp1[a]
            tp1[a] = tn[a]

        rounds = 0
        while True:
            # free responses and the constraints of resting supports
            for w in range(nwin):
                nw = wn[w]
                # views made here, not shared with the branch below: a view that a call in a
                # branch keeps alive costs two atomic reference counts every step
                twisted_solve(sinv[w], qrf[w], rd[w], rr[w], fd[w], fr[w], nw)
                mr = nrest[w]
                if mr > 0:
                    sv = sinv[w]
                    qv = qrf[w]
                    # u_t = -d_t at each resting node t, with its support force lam_t as the
                    # multiplier: G lam = f_T + d_T + sum_m P_m gP_m(T), lam = lam0 + sum_m P_m lam1_m
                    for r in range(mr):
                        _unit_load_response(sv, qv, nw, rnode[w, r], 0, rgd[w, r], rgr[w, r], tmpd, tmpr)
                    _rest_system(rgd[w], rnode[w], mr, Gm)
                    for r in range(mr):
                        rhs[r] = fd[w, rnode[w, r]] + dw[w, rnode[w, r]]
                    _solve_small(Gm, rhs, mr)
                    for r in range(mr):
                        lam0[w, r] = rhs[r]
                    for a in range(wax0[w], wax1[w]):
                        _rest_system(rgd[w], rnode[w], mr, Gm)
                        for r in range(mr):
                            rhs[r] = _unit_at(gd, Nf, a, rnode[w, r] + start[w] - rg0[a], rn[a])
                        _solve_small(Gm, rhs, mr)
                        for r in range(mr):
                            lam1[w, r, a] = rhs[r]
            # contact: free indentation and compliance of every wheel
            for a in range(nax):
                w = awin[a]
                jb = jbr[a]
                N0, N1, N2, N3 = Nf[a, 0], Nf[a, 1], Nf[a, 2], Nf[a, 3]
                wr = wa[a] + ((N0 * fd[w, jb] + N1 * fr[w, jb]) + (N2 * fd[w, jb + 1] + N3 * fr[w, jb + 1]))
                dfree[a] = zfree[blk[a], wdof[a]] - wr + rough[nr, a]
                for r in range(nrest[w]):
                    dfree[a] += lam0[w, r] * _unit_at(gd, Nf, a, rnode[w, r] + start[w] - rg0[a], rn[a])
                # each pair once, from the row of its first wheel: the rail's compliance is
                # symmetric (reciprocity; the two rows' reaches differ by 1e-10 of the response)
                for i in range(nbc[a]):
                    m2 = nbi[a, i]
                    if m2 < a:
                        continue
                    rs = 0.0
                    if Hon[a, i]:
                        # the rail under wheel a under a unit force at wheel m2
                        v0 = (N0 * Hc[a, i, 0, 0] + N1 * Hc[a, i, 1, 0]) + (N2 * Hc[a, i, 2, 0] + N3 * Hc[a, i, 3, 0])
                        v1 = (N0 * Hc[a, i, 0, 1] + N1 * Hc[a, i, 1, 1]) + (N2 * Hc[a, i, 2, 1] + N3 * Hc[a, i, 3, 1])
                        v2 = (N0 * Hc[a, i, 0, 2] + N1 * Hc[a, i, 1, 2]) + (N2 * Hc[a, i, 2, 2] + N3 * Hc[a, i, 3, 2])
                        v3 = (N0 * Hc[a, i, 0, 3] + N1 * Hc[a, i, 1, 3]) + (N2 * Hc[a, i, 2, 3] + N3 * Hc[a, i, 3, 3])
                        rs = (Nf[m2, 0] * v0 + Nf[m2, 1] * v1) + (Nf[m2, 2] * v2 + Nf[m2, 3] * v3)
                        for r in range(nrest[w]):
                            rs -= lam1[w, r, m2] * _unit_at(gd, Nf, a, rnode[w, r] + start[w] - rg0[a], rn[a])
                    Cn[a, i] = cv[a, i] + rs
                    Cn[m2, mirror[a, i]] = cv[m2, mirror[a, i]] + rs
            if nax == 1:
                Pn[0], tn[0] = solve_condensed(dfree[0], Cn[0, 0], Gc[0], tguess[0])
                n_sweeps += 1
            else:
                # Jacobi sweeps: every wheel's exact scalar solve with the others' forces of the
                # previous sweep (the extrapolated ones in the first), so that the wheels'
                # solves (short chains of dependent divisions) run side by side where
                # Gauss-Seidel chains them. After a sweep, the change the new forces make to
                # each wheel's net free indentation is summed without another solve; the sweeps
                # end once it is below 1e-11 of the largest free indentation (the forces then
                # change by less than about 1.5e-11 of themselves). Within a step the wheels
                # hardly couple (see _pair_blocks), so two sweeps are the rule (the first
                # from the extrapolated forces, the second confirms it). Jacobi is not
                # guaranteed to converge for strong coupling; Gauss-Seidel is, and finishes
                # what JACOBI_SWEEPS sweeps did not. Written out here rather than called: a
                # call that passes arrays costs their atomic reference counts every step.
                dscale = 0.0
                for a in range(nax):
                    t = tguess[a]
                    Pn[a] = t * t * t if t > 0.0 else 0.0
                    tn[a] = t
                    dscale = max(dscale, abs(dfree[a]))
                done = False
                # the net free indentations of the first sweep; each later sweep's are these
                # less the residual r of the convergence check, which is the change the new
                # forces make to them (one pass over the couplings per sweep instead of two)
                for a in range(nax):
                    df = dfree[a]
                    for i in range(nbc[a]):
                        m2 = nbi[a, i]
                        if m2 == a:
                            caa[a] = Cn[a, i]
                        else:
                            df -= Cn[a, i] * Pn[m2]
                    dfn[a] = df
                for sweep in range(1, JACOBI_SWEEPS + 1):
                    for a in range(nax):
                        Pj[a], tj[a] = solve_condensed(dfn[a], caa[a], Gc[a], tn[a])
                    done = True
                    for a in range(nax):
                        r = 0.0
                        for i in range(nbc[a]):
                            m2 = nbi[a, i]
                            if m2 != a:
                                r += Cn[a, i] * (Pj[m2] - Pn[m2])
                        dfn[a] -= r
                        if abs(r) > 1e-11 * dscale:
                            done = False
                    for a in range(nax):
                        Pn[a] = Pj[a]
                        tn[a] = tj[a]
                    n_sweeps += 1
                    if done:
                        break
                if not done:
                    for a in range(nax):
                        tguess[a] = tn[a]
                    n_sweeps += _contact_gauss_seidel(dfree, Cn, nbc, nbi, Gc, tguess, Pn, tn)
                    n_gs += 1
            # displacements of every window: free response plus the wheels' (and the resting
            # supports') unit responses
            for w in range(nwin):
                nv = wv[w]
                tdw, trw, fdw, frw = td[w], tr[w], fd[w], fr[w]
                for j in range(nv):
                    tdw[j] = fdw[j]
                    trw[j] = frw[j]
                # each axle's unit responses over its reach only (zero beyond it to 1e-10)
                for a in range(wax0[w], wax1[w]):
                    c0, c1, c2, c3 = Pn[a] * Nf[a, 0], Pn[a] * Nf[a, 1], Pn[a] * Nf[a, 2], Pn[a] * Nf[a, 3]
                    o = rg0[a] - start[w]
                    for i in range(rn[a]):
                        # an unsigned index (o + i is never negative): a signed one gets numba's
                        # negative-index wrap, which keeps this loop, a sixth of the step, scalar
                        j = nb.uint64(o + i)
                        tdw[j] += (c0 * gd[a, 0, i] + c1 * gd[a, 1, i]) + (c2 * gd[a, 2, i] + c3 * gd[a, 3, i])
                        trw[j] += (c0 * gr[a, 0, i] + c1 * gr[a, 1, i]) + (c2 * gr[a, 2, i] + c3 * gr[a, 3, i])
                for r in range(nrest[w]):
                    lv = lam0[w, r]
                    for a in range(wax0[w], wax1[w]):
                        lv += lam1[w, r, a] * Pn[a]
                    lam[w, r] = lv
                    rg, rh = rgd[w, r], rgr[w, r]
                    for j in range(nv):
                        tdw[j] -= lv * rg[j]
                        trw[j] -= lv * rh[j]
            if not tensionless:
                break
            # tensionless: check every support against the solution; change the violators
            changed = False
            for w in range(nwin):
                nw = wn[w]
                # branch-free first look (it vectorises): the support forces of the nodes in
                # contact, and whether any node violates its state; resting nodes are looked
                # at below
                tdw, dww, kww, cww, Zdw, stw, Rww = td[w], dw[w], kw[w], cw[w], Zd[w], st[w], Rw[w]
                nbad = 0
                for j in range(nw):
                    u = tdw[j]
                    dl = dww[j] + u
                    fl = kww[j] * dl + cww[j] * (a1c * u - Zdw[j + 1])
                    sj = stw[j]
                    isc = sj == CONTACT
                    bad = ((isc & ((fl < -ftol) | (dl < -1e-15)))
                           | ((sj == FREE) & (dl > 1e-15) & (fl > ftol)) | (sj == RESTING))
                    nbad += 1 if bad else 0
                    Rww[j] = max(fl, 0.0) if isc else 0.0
                if nbad == 0:
                    continue
                lo = nw
                hi = -1
                rest_changed = False
                for j in range(nw):
                    u = td[w, j]
                    dl = dw[w, j] + u
                    v = a1c * u - Zd[w, j + 1]
                    fl = kw[w, j] * dl + cw[w, j] * v
                    old = st[w, j]
                    new = old
                    if old == CONTACT:
                        if fl < -ftol:
                            new = FREE
                        elif dl < -1e-15:
                            new = RESTING
                        Rw[w, j] = max(fl, 0.0)
                    elif old == FREE:
                        if dl > 1e-15 and fl > ftol:
                            jump = cw[w, j] * (a1c * (-dw[w, j]) - Zd[w, j + 1])
                            new = RESTING if jump > ftol else CONTACT
                        Rw[w, j] = 0.0
                    else:
                        lv = 0.0
                        for r in range(nrest[w]):
                            if rnode[w, r] == j:
                                lv = lam[w, r]
                        jump = cw[w, j] * (a1c * (-dw[w, j]) - Zd[w, j + 1])
                        if lv < -ftol:
                            new = FREE
                        elif lv > jump + ftol:
                            new = CONTACT
                        Rw[w, j] = max(lv, 0.0)
                    if new != old:
                        changed = True
                        st[w, j] = new
                        if old == CONTACT or new == CONTACT:
                            lo = min(lo, j)
                            hi = max(hi, j)
                        if old == RESTING or new == RESTING:
                            rest_changed = True
                        a00[w, j], cs[w, j], es[w, j] = _support_terms(new, kw[w, j], cw[w, j], sw[w, j],
                                                                       dw[w, j], a1c, a_rail[0])
                if rest_changed:
                    m2 = 0
                    for j in range(nw):
                        if st[w, j] == RESTING:
                            if m2 == MAX_RESTING:
                                raise RuntimeError("tensionless supports: too many supports resting on "
                                                   "their surface at once; reduce dt")
                            rnode[w, m2] = j
                            m2 += 1
                    if m2 > nrest[w]:
                        n_rest_events += m2 - nrest[w]
                    nrest[w] = m2
                if hi >= 0:
                    twisted_update(a00[w, :nw], a_rail[1], a_rail[2], B, sinv[w], qrf[w], lo, hi)
                    # the responses whose reach holds a changed support
                    for a in range(wax0[w], wax1[w]):
                        o = rg0[a] - start[w]
                        if o <= hi and o + rn[a] > lo:
                            _axle_responses(a, w, start, wn, a00, a_rail, B, sinv, qrf, jbr, reach, rg0, rn,
                                            gd, gr, sloc, qloc, tmpd, tmpr)
                            dirty[a] = 1
                    _pair_rows(gd, gr, jbr, rg0, rn, start, awin, nbc, nbi, l, Hc, Hon, dirty)
                if hi >= 0 or rest_changed:
                    _window_load(Mg, Mc, Kg, Kc, q, Yd[w], Yr[w], Zd[w], Zr[w], cs[w], es[w], rd[w], rr[w], wv[w])
            if not changed:
                break
            rounds += 1
            n_rounds += 1
            if rounds > MAX_ACTIVE_SET:
                raise RuntimeError("tensionless supports: the contact states of a time step did not "
                                   "settle; reduce dt")
        max_rounds = max(max_rounds, rounds)

        # --- Newmark update in the predictor parts alone (three arrays fewer to update and to
        # shift than _newmark_update's), support forces, peaks: the linear supports' forces
        # are formed in the update, the tensionless ones in the check above
        for w in range(nwin):
            nv = wv[w]
            Rww = Rw[w]
            _predictor_update(td[w], Yd[w], Zd[w], nv, nm, p, not tensionless, Rww, sw[w], kw[w], cw[w])
            _predictor_update(tr[w], Yr[w], Zr[w], nv, nm, p, False, Rww, sw[w], kw[w], cw[w])
            _nearest_axle_peaks(peak_ax, Rww, sax, start[w], wax0[w], wax1[w] - wax0[w], wn[w], start[w], cut)

        # the vehicle's new state: the wheels' unit responses added DOF-wise over contiguous
        # rows (gathered DOF by DOF through the axle tables, this was scalar code and 8 % of a
        # train's step), then one Newmark update over the DOFs of all blocks
        for b in range(nblk):
            for r in range(nbax[b]):
                pr = Pn[bax[b, r]]
                for i in range(nbd):
                    zfree[b, i] += pr * zub[b, r, i]
        _vehicle_update(zf, zdvf, zddf, zfl, nz, nm, dt)
        for a in range(nax):
            P[n, a] = Pn[a]
            zw[n, a] = z[blk[a], wdof[a]]
        position[n] = x
        time[n] = dt * n
        for m in range(nh):
            g = hist_nodes[m]
            hist[n, m] = s[g]
            for w in range(nwin):
                if start[w] <= g < start[w] + wn[w]:
                    hist[n, m] = Rw[w, g - start[w]]

    stats = np.array([n_rounds, max_rounds, n_rest_events, n_sweeps, n_gs], np.int64)
    return P, zw, peak_ax, hist, stats, position, time





#: vehicle DOFs of the single-window kernel's vector lanes (the four-axle car has 10)
CAR_LANES = 12


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def single_window_kernel(track, rail, geometry, windows, axles, vehicle, options, out):
    """:func:`general_kernel` for its most common case: one window, one vehicle block of at most
    :data:`CAR_LANES` DOFs (a four-axle car, or any vehicle whose axles share one window) and
    linear supports. Same arguments, the same step and the same results to rounding: the forces
    of a pass agree within about 1e-11 of their size, the contact sweeps in number
    (tests/test_car.py); about two thirds of the general kernel's cost per step.

    The saving is in how the step is written, not in what it computes: the window's state is in
    one-dimensional arrays (no window index in the node loops), there are no support states and
    no active-set loop, the vehicle's free response is summed in twelve scalar accumulators (a
    fixed width the compiler keeps in three vector registers, where the general kernel's loops
    over a run-time number of DOFs run mostly in scalar remainder code), and the wheels'
    compliances, which depend on their positions only, are formed before the window's solve.
    Two changes of arithmetic make the results differ from the general kernel's in the last
    bits: the wheels' unit responses are added as one chain of multiply-adds per node, and the
    rail's Newmark update is carried in the predictor parts ``Y, Z`` of the next effective load
    alone (see the update's comment), without storing displacements, velocities and
    accelerations.
    """
    k, c, s, d, a0 = track
    Mg, Mc, Kg, Kc, a_rail, Bc, p, q = rail
    l, x_nodes0, dt, speed, x_start, n_steps, W = geometry
    start_in, wn, wspan, wax0, wax1, u0d, u0r = windows
    offset, rough, Gc, P0 = axles
    z0, zc, Az, Av, Aa, zu, blk, wdof, loc, bax, nbax = vehicle
    tensionless, hist_nodes, _ = options
    if tensionless or wn.shape[0] != 1 or z0.shape[0] != 1 or z0.shape[1] > CAR_LANES:
        raise ValueError("single_window_kernel: one window, one vehicle block of at most "
                         "CAR_LANES DOFs and linear supports only")
    B = Bc.reshape(2, 2)
    inv_l = 1.0 / l
    nm = newmark_constants(dt)
    a0c, a1c, a2c, a3c, a4c, a5c = nm
    nax = offset.shape[0]
    nbd = z0.shape[1]
    nw = wn[0]
    nv = (nw + 7) // 8 * 8
    start = start_in[0]
    span = wspan[0]
    n_nodes = k.shape[0]

    # node-wise window state with one always-zero node either side (index j + 1 is node j):
    # the predictor parts Y, Z of the effective load only (see the rail's update below)
    Yd = np.zeros(nv + 2)
    Yr = np.zeros(nv + 2)
    Zd = np.zeros(nv + 2)
    Zr = np.zeros(nv + 2)
    kw = np.zeros(nv)
    cw = np.zeros(nv)
    sw = np.zeros(nv)
    es = np.zeros(nv)
    Rw = np.zeros(nv)
    rd = np.zeros(nv)
    rr = np.zeros(nv)
    fd = np.zeros(nv)
    fr = np.zeros(nv)
    td = np.zeros(nv)
    tr = np.zeros(nv)
    tmpd = np.zeros(nv)
    tmpr = np.zeros(nv)
    a00 = np.zeros(nw)
    sinv = np.zeros((3, nw))
    qrf = np.zeros((4, nw))
    ebay = np.zeros(nax, np.int64)
    sax = np.zeros(nax)
    jbr = np.full(nax, -1, np.int64)
    Nf = np.zeros((nax, 4))
    gd = np.zeros((nax, 4, nv))
    gr = np.zeros((nax, 4, nv))
    peak_ax = np.empty((nax, n_nodes))
    for a in range(nax):
        for g in range(n_nodes):
            peak_ax[a, g] = s[g]
    pwa = np.zeros((nax, nv))
    cut = np.zeros(nax + 1, np.int64)
    for j in range(nw):
        g = start + j
        kw[j] = k[g]
        cw[j] = c[g]
        sw[j] = s[g]
        a00[j], _, es[j] = _support_terms(CONTACT, k[g], c[g], s[g], d[g], a1c, a_rail[0])
        Rw[j] = sw[j] + kw[j] * u0d[0, j]
        # at rest: y1 = a0 u, y2 = a1 u
        Zd[j + 1] = a1c * u0d[0, j]
        Zr[j + 1] = a1c * u0r[0, j]
        Yd[j + 1] = a0c * u0d[0, j] + p * Zd[j + 1]
        Yr[j + 1] = a0c * u0r[0, j] + p * Zr[j + 1]
    twisted_factor(a00, a_rail[1], a_rail[2], B, sinv, qrf)
    for a in range(nax):
        for j in range(nw):
            pwa[a, j] = Rw[j]

    # the vehicle in CAR_LANES lanes: state, free-step matrices and unit responses, zero-padded
    L = CAR_LANES
    z = np.zeros(L)
    zdv = np.zeros(L)
    zdd = np.zeros(L)
    zfree = np.zeros(L)
    zn = np.zeros(L)
    zcp = np.zeros(L)
    Azp = np.zeros((nbd, L))
    Avp = np.zeros((nbd, L))
    Aap = np.zeros((nbd, L))
    zup = np.zeros((nax, L))
    for m2 in range(nbd):
        z[m2] = z0[0, m2]
        zcp[m2] = zc[0, m2]
        for i in range(nbd):
            Azp[m2, i] = Az[0, m2, i]
            Avp[m2, i] = Av[0, m2, i]
            Aap[m2, i] = Aa[0, m2, i]
    for r in range(nbax[0]):
        m2 = bax[0, r]
        for i in range(nbd):
            zup[r, i] = zu[0, i, loc[m2]]

    P, zw, hist, position, time = out
    nh = hist_nodes.shape[0]
    Pn = P0.copy()
    tn = np.empty(nax)
    tp1 = np.empty(nax)
    tp2 = np.empty(nax)
    tj = np.empty(nax)
    Pj = np.empty(nax)
    dfn = np.empty(nax)
    for a in range(nax):
        P[0, a] = P0[a]
        zw[0, a] = z[wdof[a]]
        tn[a] = np.sqrt(Gc[a] * P0[a] ** (2.0 / 3.0) / Gc[a])
        tp1[a] = tn[a]
        tp2[a] = tn[a]
    position[0] = x_start
    time[0] = 0.0
    for m in range(nh):
        g = hist_nodes[m]
        hist[0, m] = Rw[g - start] if start <= g < start + nw else s[g]
    dfree = np.zeros(nax)
    wa = np.zeros(nax)
    tguess = np.zeros(nax)
    # every wheel couples with every other (one window, one vehicle): the layout of
    # general_kernel's coupling lists with all wheels listed in order
    awin = np.zeros(nax, np.int64)
    nbc = np.full(nax, nax, np.int64)
    nbi = np.zeros((nax, nax), np.int64)
    cv = np.zeros((nax, nax))
    for a in range(nax):
        for m2 in range(nax):
            nbi[a, m2] = m2
            cv[a, m2] = -zu[0, wdof[a], loc[m2]]
    Cn = np.zeros((nax, nax))
    Hc = np.zeros((nax, nax, 4, 4))
    Hon = np.zeros((nax, nax), np.bool_)
    stale = True
    n_sweeps = 0
    n_gs = 0

    rough_step = 1 if rough.shape[0] > 1 else 0  # one row: a smooth rail, the same every step
    for n in range(1, n_steps + 1):
        x = x_start + speed * dt * n
        nr = n * rough_step
        # --- the window follows the leading axle
        e = int((x - offset[0] - x_nodes0) * inv_l + 1e-12)
        target = e - W - span
        if start < target:
            while start < target:
                for b in range(nax):
                    peak_ax[b, start] = max(peak_ax[b, start], pwa[b, 0])
                for arr in (Yd, Yr, Zd, Zr):
                    shift(arr, nw)
                for j in range(nw - 1):
                    kw[j] = kw[j + 1]
                    cw[j] = cw[j + 1]
                    sw[j] = sw[j + 1]
                    es[j] = es[j + 1]
                    a00[j] = a00[j + 1]
                    for b in range(nax):
                        pwa[b, j] = pwa[b, j + 1]
                start += 1
                g = start + nw - 1
                j = nw - 1
                kw[j] = k[g]
                cw[j] = c[g]
                sw[j] = s[g]
                a00[j], _, es[j] = _support_terms(CONTACT, k[g], c[g], s[g], d[g], a1c, a_rail[0])
                for b in range(nax):
                    pwa[b, j] = peak_ax[b, g]
            twisted_factor(a00, a_rail[1], a_rail[2], B, sinv, qrf)
            for b in range(nax):
                jbr[b] = -1
        # --- axles: bay, shape functions, unit responses of the bay
        for a in range(nax):
            sa = (x - offset[a] - x_nodes0) * inv_l
            sax[a] = sa
            e = int(sa + 1e-12)
            xi = sa - e
            xi2 = xi * xi
            xi3 = xi2 * xi
            Nf[a, 0] = 1.0 - 3.0 * xi2 + 2.0 * xi3
            Nf[a, 1] = l * (xi - 2.0 * xi2 + xi3)
            Nf[a, 2] = 3.0 * xi2 - 2.0 * xi3
            Nf[a, 3] = l * (-xi2 + xi3)
            ebay[a] = e
            jb = e - start
            if jb != jbr[a]:
                for mm in range(4):
                    _unit_load_response(sinv, qrf, nw, jb + mm // 2, mm % 2, gd[a, mm], gr[a, mm], tmpd, tmpr)
                jbr[a] = jb
                stale = True
        if stale:
            _pair_blocks(gd, gr, jbr, awin, nbc, nbi, l, Hc, Hon)
            stale = False
        # --- the vehicle's free response, z_free = zc + Az z + Av z' + Aa z'' (as general_kernel)
        f0, f1, f2, f3 = zcp[0], zcp[1], zcp[2], zcp[3]
        f4, f5, f6, f7 = zcp[4], zcp[5], zcp[6], zcp[7]
        f8, f9, f10, f11 = zcp[8], zcp[9], zcp[10], zcp[11]
        for m2 in range(nbd):
            cz, cvel, cacc = z[m2], zdv[m2], zdd[m2]
            f0 += (cz * Azp[m2, 0] + cvel * Avp[m2, 0]) + cacc * Aap[m2, 0]
            f1 += (cz * Azp[m2, 1] + cvel * Avp[m2, 1]) + cacc * Aap[m2, 1]
            f2 += (cz * Azp[m2, 2] + cvel * Avp[m2, 2]) + cacc * Aap[m2, 2]
            f3 += (cz * Azp[m2, 3] + cvel * Avp[m2, 3]) + cacc * Aap[m2, 3]
            f4 += (cz * Azp[m2, 4] + cvel * Avp[m2, 4]) + cacc * Aap[m2, 4]
            f5 += (cz * Azp[m2, 5] + cvel * Avp[m2, 5]) + cacc * Aap[m2, 5]
            f6 += (cz * Azp[m2, 6] + cvel * Avp[m2, 6]) + cacc * Aap[m2, 6]
            f7 += (cz * Azp[m2, 7] + cvel * Avp[m2, 7]) + cacc * Aap[m2, 7]
            f8 += (cz * Azp[m2, 8] + cvel * Avp[m2, 8]) + cacc * Aap[m2, 8]
            f9 += (cz * Azp[m2, 9] + cvel * Avp[m2, 9]) + cacc * Aap[m2, 9]
            f10 += (cz * Azp[m2, 10] + cvel * Avp[m2, 10]) + cacc * Aap[m2, 10]
            f11 += (cz * Azp[m2, 11] + cvel * Avp[m2, 11]) + cacc * Aap[m2, 11]
        zfree[0], zfree[1], zfree[2], zfree[3] = f0, f1, f2, f3
        zfree[4], zfree[5], zfree[6], zfree[7] = f4, f5, f6, f7
        zfree[8], zfree[9], zfree[10], zfree[11] = f8, f9, f10, f11
        # --- the wheels' compliances (positions only), unloaded rail, Newton's starts
        for a in range(nax):
            N0, N1, N2, N3 = Nf[a, 0], Nf[a, 1], Nf[a, 2], Nf[a, 3]
            for m2 in range(nax):
                cc = cv[a, m2]
                if Hon[a, m2]:
                    rs = 0.0
                    for mm in range(4):
                        rs += Nf[m2, mm] * ((N0 * Hc[a, m2, 0, mm] + N1 * Hc[a, m2, 1, mm])
                                            + (N2 * Hc[a, m2, 2, mm] + N3 * Hc[a, m2, 3, mm]))
                    cc += rs
                Cn[a, m2] = cc
            ie = 2 * ebay[a]
            wa[a] = (N0 * a0[ie] + N1 * a0[ie + 1]) + (N2 * a0[ie + 2] + N3 * a0[ie + 3])
            if tp2[a] > 0.0:
                tguess[a] = 3.0 * (tn[a] - tp1[a]) + tp2[a]
            else:
                tguess[a] = tn[a]
            tp2[a] = tp1[a]
            tp1[a] = tn[a]
        # --- effective load and free response of the window
        _window_load(Mg, Mc, Kg, Kc, q, Yd, Yr, Zd, Zr, cw, es, rd, rr, nv)
        twisted_solve(sinv, qrf, rd, rr, fd, fr, nw)
        # --- contact forces: Jacobi sweeps, Gauss-Seidel if they do not settle, written out
        # as in general_kernel: the same loops as one inline helper for both kernels made
        # this kernel 17 % and the general one 12 % slower per step (measured, same results)
        dscale = 0.0
        for a in range(nax):
            jb = jbr[a]
            N0, N1, N2, N3 = Nf[a, 0], Nf[a, 1], Nf[a, 2], Nf[a, 3]
            wr = wa[a] + ((N0 * fd[jb] + N1 * fr[jb]) + (N2 * fd[jb + 1] + N3 * fr[jb + 1]))
            dfree[a] = zfree[wdof[a]] - wr + rough[nr, a]
        for a in range(nax):
            t = tguess[a]
            Pn[a] = t * t * t if t > 0.0 else 0.0
            tn[a] = t
            dscale = max(dscale, abs(dfree[a]))
        done = False
        for a in range(nax):  # each later sweep's from the residual, as in general_kernel
            df = dfree[a]
            for m2 in range(nax):
                if m2 != a:
                    df -= Cn[a, m2] * Pn[m2]
            dfn[a] = df
        for sweep in range(1, JACOBI_SWEEPS + 1):
            for a in range(nax):
                Pj[a], tj[a] = solve_condensed(dfn[a], Cn[a, a], Gc[a], tn[a])
            done = True
            for a in range(nax):
                r = 0.0
                for m2 in range(nax):
                    if m2 != a:
                        r += Cn[a, m2] * (Pj[m2] - Pn[m2])
                dfn[a] -= r
                if abs(r) > 1e-11 * dscale:
                    done = False
            for a in range(nax):
                Pn[a] = Pj[a]
                tn[a] = tj[a]
            n_sweeps += 1
            if done:
                break
        if not done:
            for a in range(nax):
                tguess[a] = tn[a]
            n_sweeps += _contact_gauss_seidel(dfree, Cn, nbc, nbi, Gc, tguess, Pn, tn)
            n_gs += 1
        # --- the vehicle's new state
        for i in range(L):
            zn[i] = zfree[i]
        for r in range(nbax[0]):
            pr = Pn[bax[0, r]]
            for i in range(L):
                zn[i] += pr * zup[r, i]
        _vehicle_update(z, zdv, zdd, zn, L, nm, dt)
        # --- the rail: free response plus the wheels' unit responses, Newmark update, peaks
        # summed as one chain of multiply-adds per node (general_kernel sums each wheel's four
        # terms as a tree first): one operation fewer per term, on the step's critical path
        c0, c1, c2, c3 = Pn[0] * Nf[0, 0], Pn[0] * Nf[0, 1], Pn[0] * Nf[0, 2], Pn[0] * Nf[0, 3]
        for j in range(nv):
            td[j] = fd[j] + c0 * gd[0, 0, j] + c1 * gd[0, 1, j] + c2 * gd[0, 2, j] + c3 * gd[0, 3, j]
            tr[j] = fr[j] + c0 * gr[0, 0, j] + c1 * gr[0, 1, j] + c2 * gr[0, 2, j] + c3 * gr[0, 3, j]
        for a in range(1, nax):
            c0, c1, c2, c3 = Pn[a] * Nf[a, 0], Pn[a] * Nf[a, 1], Pn[a] * Nf[a, 2], Pn[a] * Nf[a, 3]
            for j in range(nv):
                td[j] = td[j] + c0 * gd[a, 0, j] + c1 * gd[a, 1, j] + c2 * gd[a, 2, j] + c3 * gd[a, 3, j]
                tr[j] = tr[j] + c0 * gr[a, 0, j] + c1 * gr[a, 1, j] + c2 * gr[a, 2, j] + c3 * gr[a, 3, j]
        # the update in the predictor parts alone: one loop per DOF family instead of
        # _newmark_update's two, 9 % of the step
        _predictor_update(td, Yd, Zd, nv, nm, p, True, Rw, sw, kw, cw)
        _predictor_update(tr, Yr, Zr, nv, nm, p, False, Rw, sw, kw, cw)
        _nearest_axle_peaks(pwa, Rw, sax, start, 0, nax, nw, 0, cut)
        for a in range(nax):
            P[n, a] = Pn[a]
            zw[n, a] = z[wdof[a]]
        position[n] = x
        time[n] = dt * n
        for m in range(nh):
            g = hist_nodes[m]
            hist[n, m] = Rw[g - start] if start <= g < start + nw else s[g]

    for a in range(nax):
        for j in range(nw):
            g = start + j
            peak_ax[a, g] = max(peak_ax[a, g], pwa[a, j])
    stats = np.array([0, 0, 0, n_sweeps, n_gs], np.int64)
    return P, zw, peak_ax, hist, stats, position, time
