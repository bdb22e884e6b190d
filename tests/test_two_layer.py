"""Two-layer supports (railvti.sleeper, railvti.twolayer): statics against an independent
flexibility-method solution, the single-layer limit, slow passes against the static envelope.

The independent statics below model every degree of freedom (rail deflection and rotation per
node, and the sleeper's deflection) with their own Hermite beam elements and dense matrices; the
ballast is a linear spring whose tension is cancelled by an upward force ``r >= 0`` where the
sleeper lifts (a linear complementarity problem in ``r`` with the flexibility matrix of the
structure on linear ballast, solved by non-negative least squares). The engine instead eliminates
the sleeper (a series spring, a raised height and the sleeper's weight on the rail) and solves
the rail by a semismooth Newton active set: a different route to the same discrete model, so
both agree to the rounding of the solvers. The 0.5 % bound of the issue is far looser than needed.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import cho_factor, cho_solve, cholesky, solve_triangular
from scipy.optimize import nnls

import railvti as rv
from railvti.sleeper import TwoLayer, in_series, usp_stiffness
from railvti.track import STATIC_PADDING, padding_nodes
from railvti.twolayer import static_solution

G = 9.81
RAIL = rv.Rail.uic60()
LOAD = 103e3


def _independent_statics(kb, h, kp, ms, spacing, loads, positions, tensionless=True):
    """Rail, sleeper deflections and ballast forces of the padded track (see module notes)."""
    n = kb.size
    EI, mr, l = RAIL.E * RAIL.I, RAIL.density * RAIL.A, spacing
    ndof = 3 * n  # per node: rail w, rail theta, sleeper y
    K = np.zeros((ndof, ndof))
    f = np.zeros(ndof)
    ke = EI / l**3 * np.array([[12, 6 * l, -12, 6 * l], [6 * l, 4 * l**2, -6 * l, 2 * l**2],
                               [-12, -6 * l, 12, -6 * l], [6 * l, 2 * l**2, -6 * l, 4 * l**2]])
    fe = mr * G * l * np.array([0.5, l / 12, 0.5, -l / 12])
    for e in range(n - 1):
        idx = [3 * e, 3 * e + 1, 3 * e + 3, 3 * e + 4]
        K[np.ix_(idx, idx)] += ke
        f[idx] += fe
    for i in range(n):
        w, y = 3 * i, 3 * i + 2
        K[np.ix_([w, y], [w, y])] += kp[i] * np.array([[1, -1], [-1, 1]])
        f[y] += ms[i] * G
    for P, x in zip(loads, positions):
        e = int(np.floor(x / l))
        xi = x / l - e
        N = [1 - 3 * xi**2 + 2 * xi**3, l * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, l * (-xi**2 + xi**3)]
        f[[3 * e, 3 * e + 1, 3 * e + 3, 3 * e + 4]] += P * np.array(N)
    ys = 3 * np.arange(n) + 2
    if not tensionless:
        K[ys, ys] += kb
        x = cho_solve(cho_factor(K), f - np.bincount(ys, kb * h, ndof))  # springs held at -h
        return x[0::3], x[ys], kb * (x[ys] + h)
    # flexibility method: the ballast forces R >= 0 are the unknowns, on the structure without
    # ballast (rail, pads, sleepers hanging on them) pinned at its two end nodes at the far-field
    # level of the padding (uniform track there, every sleeper on its ballast); then
    # y = y0 - F R, and R = k_b max(0, y + h) is the complementarity R >= 0, s >= 0, R s = 0 with
    # s = (diag(1/k_b) + F) R - (y0 + h), the minimum of a positive definite quadratic over
    # R >= 0: NNLS on its Cholesky factor
    pins = [0, 3 * (n - 1)]
    far = [mr * G * l / kp[i] + (mr * G * l + ms[i] * G) / kb[i] - h[i] for i in (0, n - 1)]
    free = np.setdiff1d(np.arange(ndof), pins)
    cf = cho_factor(K[np.ix_(free, free)])
    rhs = f[free] - K[np.ix_(free, pins)] @ np.array(far)
    sl = np.searchsorted(free, ys)
    S = np.zeros((free.size, n))
    S[sl, np.arange(n)] = 1.0
    x0 = cho_solve(cf, rhs)
    F = S.T @ cho_solve(cf, S)
    L = cholesky(np.diag(1.0 / kb) + F, lower=True)
    R, _ = nnls(L.T, solve_triangular(L, x0[sl] + h, lower=True), maxiter=50 * n)
    x = np.zeros(ndof)
    x[pins] = far
    x[free] = x0 - cho_solve(cf, S @ R)
    return x[0::3], x[ys], R


def _padded(a, npad):
    return np.pad(np.asarray(a, float), npad, mode="edge")


def _case(seed, n=40, tensionless=True):
    rng = np.random.default_rng(seed)
    kb = 90e6 * np.exp(rng.normal(0, 0.3, n))
    h = rng.normal(0, 0.3e-3, n)
    h[[12, 13, 27]] -= [1.0e-3, 0.6e-3, 2.0e-3]  # voids under three sleepers
    kp = 200e6 * np.exp(rng.normal(0, 0.2, n))
    ms = rng.uniform(100, 180, n)
    tl = TwoLayer(pad_stiffness=kp, pad_damping=28e3, sleeper_mass=ms)
    return rv.Track(stiffness=kb, damping=47e3, height=h, two_layer=tl,
                    supports="tensionless" if tensionless else "linear")


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("tensionless", [True, False])
def test_static_solution_vs_flexibility_method(seed, tensionless):
    track = _case(seed, tensionless=tensionless)
    kp, _, ms = track.two_layer.arrays(track.n_sleepers)
    npad = padding_nodes(STATIC_PADDING, track.spacing)
    loads, positions = [LOAD, LOAD], [12.3 * 0.6, 14.0 * 0.6]  # a bogie over the voids
    eng = static_solution(track, loads, positions)
    w, y, R = _independent_statics(_padded(track.stiffness, npad), _padded(track.height, npad), _padded(kp, npad),
                                   _padded(ms, npad), track.spacing, loads,
                                   np.asarray(positions) + npad * track.spacing, tensionless)
    sec = slice(npad, npad + track.n_sleepers)
    scale_w = np.max(np.abs(w[sec]))
    np.testing.assert_allclose(eng["rail"], w[sec], rtol=0, atol=1e-6 * scale_w)
    np.testing.assert_allclose(eng["sleeper"], y[sec], rtol=0, atol=1e-6 * scale_w)
    np.testing.assert_allclose(eng["ballast_force"], R[sec], rtol=0, atol=1e-6 * LOAD)
    np.testing.assert_allclose(eng["pad_force"], R[sec] - ms * G, rtol=0, atol=1e-6 * LOAD)
    if tensionless:
        assert (eng["ballast_force"] >= 0).all()
        assert np.sum(eng["ballast_force"] == 0) >= 3  # the voids, at least, are open
        # the gap where the ballast carries nothing: the sleeper stands above its surface
        free = eng["ballast_force"] == 0
        assert (eng["sleeper"][free] + track.height[free] <= 1e-12).all()
    else:
        assert (eng["ballast_force"] < 0).any()  # the linear ballast pulls the voided sleepers


def test_static_measurements_follow_the_two_layer_statics():
    """static_deflection and loaded_geometry of a two-layer track are its exact statics."""
    track = _case(3)
    z = rv.loaded_geometry(track, LOAD)
    w = rv.static_deflection(track, LOAD)
    for j in (5, 12, 27):
        loaded = static_solution(track, [LOAD], [j * track.spacing])["rail"][j]
        unloaded = static_solution(track)["rail"][j]
        assert z[j] == pytest.approx(-loaded, rel=1e-9, abs=1e-13)
        assert w[j] == pytest.approx(loaded - unloaded, rel=1e-9, abs=1e-13)


def test_sleeper_weight_keeps_uniform_track_down():
    """The issue's case: 64.7 kN/mm, one 103 kN wheel. Without a sleeper mass 12 supports lift off;
    with 140 kg per rail seat hanging on the rail only the two beside the uplift crest do."""
    n = 61
    k = 64.7e6
    single = rv.Track(stiffness=np.full(n, k), supports="tensionless")
    kb = 1.0 / (1.0 / k - 1.0 / 200e6)  # the same static stiffness in series with the pad
    two = rv.Track(stiffness=np.full(n, kb), supports="tensionless", two_layer=TwoLayer.railfe_b70())
    s = static_solution(two, [LOAD], [30 * 0.6])
    lifted = np.flatnonzero(s["ballast_force"] == 0)
    lifted_two = lifted.size
    assert lifted.tolist() == [26, 34]  # the crests of the uplift zones, 4 sleepers either side
    rise = -(s["rail"] - static_solution(two)["rail"]).min()
    assert rise == pytest.approx(0.03e-3, abs=0.005e-3)  # the independent solution: 0.03 mm
    # the single layer's: the engine's own tensionless statics
    from railvti.track import padded, self_weight_load, assemble_rail_band, element_stiffness
    from railvti.supports import solve_static
    npad = padding_nodes(STATIC_PADDING, 0.6)
    kk, _, hh = padded(single, npad, npad)
    f = self_weight_load(kk.size, RAIL, 0.6)
    f[2 * (npad + 30)] += LOAD
    u, _ = solve_static(assemble_rail_band(element_stiffness(RAIL.EI, 0.6), kk.size), kk, hh, np.zeros(kk.size), f)
    lifted_single = int(np.sum(u[0::2][npad:npad + n] + hh[npad:npad + n] <= 0))
    assert lifted_single > lifted_two + 4


def test_limit_light_sleeper_rigid_pad_is_the_single_layer():
    """Sleeper mass -> 0 and a rigid pad: the two-layer linear pass is the paper's (1e-6 of the load)."""
    rng = np.random.default_rng(5)
    n = 40
    k = 60e6 * np.exp(rng.normal(0, 0.25, n))
    h = rng.normal(0, 0.5e-3, n)
    veh = rv.Vehicle()
    single = rv.Track(stiffness=k, damping=5e4, height=h)
    limit = rv.Track(stiffness=k, damping=5e4, height=h,
                     two_layer=TwoLayer(pad_stiffness=1e15, pad_damping=0.0, sleeper_mass=1e-6))
    a = rv.simulate_pass(single, veh, 80 / 3.6, lead_in=10.0)
    b = rv.simulate_pass(limit, veh, 80 / 3.6, lead_in=10.0, window=a.info["window"])
    assert b.info["kernel"] == "two-layer"
    np.testing.assert_allclose(b.peak_sleeper_force, a.peak_sleeper_force, rtol=0, atol=1e-6 * LOAD)
    np.testing.assert_allclose(b.peak_pad_force, a.peak_sleeper_force, rtol=0, atol=1e-6 * LOAD)
    np.testing.assert_allclose(b.contact_force, a.contact_force, rtol=0, atol=1e-6 * LOAD)
    np.testing.assert_allclose(b.static_sleeper_force, a.static_sleeper_force, rtol=0, atol=1e-6 * LOAD)


def _voided(gap, n=50, j0=25, kb=90e6):
    h = np.zeros(n)
    h[j0] = -gap
    return rv.Track(stiffness=np.full(n, kb), damping=47e3, height=h, supports="tensionless",
                    two_layer=TwoLayer.railfe_b70()), j0


@pytest.mark.parametrize("gap", [0.3e-3, 5e-3])
def test_slow_pass_over_hanging_sleeper_is_its_static_envelope(gap):
    track, j0 = _voided(gap)
    veh = rv.Vehicle()
    hist = np.arange(j0 - 6, j0 + 7)
    res = rv.simulate_pass(track, veh, 5 / 3.6, dt=2e-4, lead_in=8.0, history_sleepers=hist)
    xs = np.arange((j0 - 8) * 0.6, (j0 + 8) * 0.6, 0.01)
    env = np.max([static_solution(track, [veh.static_wheel_load], [x])["ballast_force"][hist] for x in xs], axis=0)
    peak = res.peak_sleeper_force[hist]
    # 1 % of each sleeper's envelope (of the wheel load where the envelope is below it)
    np.testing.assert_array_less(np.abs(peak - env), 0.01 * np.maximum(env, 0.1 * LOAD))
    assert res.sleeper_force_history.min() >= 0.0
    if gap > 2e-3:  # never reached: the hanging sleeper carries nothing and does not settle
        assert res.peak_sleeper_force[j0] == 0.0
        law = rv.LinearHettler(s=4e-9)
        assert law.settlement(res.peak_sleeper_force, 0.0, 1e5)[j0] == 0.0
    else:
        assert res.peak_sleeper_force[j0] > 0.05 * LOAD


def test_pass_at_speed_never_pulls():
    track, j0 = _voided(1e-3)
    res = rv.simulate_pass(track, rv.Vehicle(), 160 / 3.6, lead_in=8.0, history_sleepers=np.arange(track.n_sleepers))
    assert res.sleeper_force_history.min() >= 0.0
    assert np.all(res.peak_sleeper_force >= 0.0)
    # the neighbours of the void carry more than the sleepers far from it
    far = np.median(res.peak_sleeper_force[5:15])
    assert min(res.peak_sleeper_force[j0 - 1], res.peak_sleeper_force[j0 + 1]) > 1.1 * far
    # the pad force is the rail seat load: it exceeds the ballast force by less than the sleeper's
    # weight plus its inertia, and the hanging sleeper's pad holds its weight before the wheel comes
    assert res.peak_pad_force[j0] > -140 * G


def test_usp_conversion_and_series():
    # 0.10 N/mm^3 over half a B70's 0.57 m^2 soffit: 1e8 N/m^3 * 0.285 m^2
    assert usp_stiffness(0.10, 0.285) == pytest.approx(28.5e6)
    assert in_series(100e6, 28.5e6) == pytest.approx(1 / (1 / 100e6 + 1 / 28.5e6))
    with pytest.raises(ValueError, match="bedding_modulus"):
        usp_stiffness(100.0, 0.285)  # N/cm^3 or MN/m^3 by mistake
    with pytest.raises(ValueError, match="bearing_area"):
        usp_stiffness(0.1, 2850.0)  # cm^2 by mistake


def test_parameters_are_checked():
    with pytest.raises(ValueError, match="pad_stiffness"):
        TwoLayer(pad_stiffness=200.0)  # MN/m given as N/m
    with pytest.raises(ValueError, match="sleeper_mass"):
        TwoLayer(sleeper_mass=140e3)
    with pytest.raises(ValueError, match="sleeper_mass"):
        TwoLayer(sleeper_mass=0.0)
    with pytest.raises(ValueError, match="two_layer.sleeper_mass has 3 values"):
        rv.Track(stiffness=np.full(5, 1e8), two_layer=TwoLayer(sleeper_mass=[140.0] * 3))
    with pytest.raises(TypeError, match="two_layer"):
        rv.Track(stiffness=np.full(5, 1e8), two_layer=dict(sleeper_mass=140.0))


def test_limit_for_a_four_axle_car():
    """The same limit for a car (four wheels in one window, contact forces by the Jacobi /
    Gauss-Seidel sweeps): equal to the single-layer car kernel to 1e-6 of the wheel load, per
    axle; on tensionless ballast no force below zero."""
    rng = np.random.default_rng(5)
    n = 60
    k = 60e6 * np.exp(rng.normal(0, 0.25, n))
    h = rng.normal(0, 0.5e-3, n)
    car = rv.Car.locomotive()
    a = rv.simulate_pass(rv.Track(stiffness=k, damping=5e4, height=h), car, 80 / 3.6)
    limit = TwoLayer(pad_stiffness=1e15, pad_damping=0.0, sleeper_mass=1e-6)
    b = rv.simulate_pass(rv.Track(stiffness=k, damping=5e4, height=h, two_layer=limit), car, 80 / 3.6,
                         window=a.info["window"])
    np.testing.assert_allclose(b.axle_peak_sleeper_force, a.axle_peak_sleeper_force, rtol=0, atol=1e-6 * LOAD)
    np.testing.assert_allclose(b.contact_force, a.contact_force, rtol=0, atol=1e-6 * LOAD)
    t = rv.Track(stiffness=k, damping=5e4, height=h, supports="tensionless", two_layer=TwoLayer.railfe_b70())
    c = rv.simulate_pass(t, car, 80 / 3.6, history_sleepers=np.arange(n))
    assert c.sleeper_force_history.min() >= 0.0 and c.axle_peak_sleeper_force.shape == (4, n)


def test_adaptive_window_meets_the_default_window_bound():
    """The tensionless default window's ends follow the rail's response (twolayer.AdaptiveWindow):
    against the whole track integrated every step, the peak ballast force stays within 1e-4 and
    the contact force within 3e-4 of the wheel load (the bounds of the default window,
    railvti.integrator.default_window); the pad force, on the rail's side of the sleeper, within
    the contact force's bound (measured 1.2e-5, 8.3e-5, 8.6e-6), and the window grows beyond
    the least (linear) one where the sleepers hang."""
    rng = np.random.default_rng(3)
    n = 120
    h = np.zeros(n)
    h[:60] = rng.normal(0, 0.4e-3, 60)  # scattered heights: sleepers hang, the load reaches far
    track = rv.Track(stiffness=90e6 * np.exp(rng.normal(0, 0.2, n)), damping=47e3, height=h,
                     supports="tensionless", two_layer=TwoLayer.railfe_b70())
    veh = rv.Vehicle()
    a = rv.simulate_pass(track, veh, 100 / 3.6, lead_in=10.0)
    b = rv.simulate_pass(track, veh, 100 / 3.6, lead_in=10.0, window=None)
    least = rv.twolayer.two_layer_window(track)
    assert isinstance(least, rv.twolayer.AdaptiveWindow) and a.info["window"] > least
    assert np.max(np.abs(a.peak_sleeper_force - b.peak_sleeper_force)) < 1e-4 * LOAD
    assert np.max(np.abs(a.peak_pad_force - b.peak_pad_force)) < 3e-4 * LOAD
    assert np.max(np.abs(a.contact_force - b.contact_force)) < 3e-4 * LOAD


def test_adaptive_window_for_a_car():
    """The same bounds for a four-axle car, per axle: its rear end keeps at least as many nodes
    behind the last axle as ahead of the first (without that rule the rear axle's contact force
    was 6.3e-4 of the wheel load off on this track; measured with it 1.4e-5, 1.0e-4)."""
    rng = np.random.default_rng(3)
    n = 160
    h = np.zeros(n)
    h[:80] = rng.normal(0, 0.4e-3, 80)
    track = rv.Track(stiffness=90e6 * np.exp(rng.normal(0, 0.2, n)), damping=47e3, height=h,
                     supports="tensionless", two_layer=TwoLayer.railfe_b70())
    car = rv.Car.locomotive()
    a = rv.simulate_pass(track, car, 100 / 3.6, lead_in=15.0)
    b = rv.simulate_pass(track, car, 100 / 3.6, lead_in=15.0, window=None)
    load = np.max(a.axle_loads)
    assert np.max(np.abs(a.axle_peak_sleeper_force - b.axle_peak_sleeper_force)) < 1e-4 * load
    assert np.max(np.abs(a.contact_force - b.contact_force)) < 3e-4 * load
