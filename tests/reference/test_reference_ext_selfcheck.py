"""Self-checks of the extended reference (tensionless supports, four-axle car).

Like test_reference_selfcheck.py these tests never touch the production engine: they check
the reference against analytic limits, against the linear reference, against a static
solution obtained by a different method (flexibility + NNLS), and, step by step, against
the very equations each time step must satisfy (whose solution is unique).
"""

import numpy as np
import pytest

# the rail, the locomotive's 1/8 car and the damping of the reference's own self-checks
from .test_reference_selfcheck import C_SUPPORT, DAMPING, F_WHEEL, K_USP, RAIL, SPACING, VEHICLE
from .vti_reference import G_GRAV, Track, cosine_dip, hertz_G, reference_pass, reference_static
from .vti_reference_ext import (
    RESTING,
    FlexibilityModel,
    car_static_axle_loads,
    fe_static_equilibrium,
    flexibility_static_tensionless,
    reference_car_pass,
    reference_pass_tensionless,
    reference_static_tensionless,
    static_deflection_tensionless,
)

K_NO_USP = 64.7e6
W_TOTAL = (VEHICLE["m_c"] + VEHICLE["m_b"] + VEHICLE["m_w"]) * G_GRAV
W_SELF = RAIL["rho"] * RAIL["A"] * G_GRAV  # rail weight per metre, N/m
EI = RAIL["E"] * RAIL["I"]
# a four-axle car's half on one rail (bogie wheelbase 2.5 m, bogie centres 10 m apart)
CAR = dict(
    m_c=4 * 6156.0, I_c=4 * 6156.0 * 4.0**2, m_b=2 * 3079.75, I_b=2 * 3079.75 * 1.0**2,
    m_w=1264.0, k_p=1.1e6, c_p=6e4, k_s=2 * 6.8e5, c_s=2 * 3e4, R=0.5,
)
OFFSETS = [0.0, 2.5, 10.0, 12.5]


def _winkler(k):
    """beta (1/m), centre deflection under F_WHEEL (m) of the continuous Winkler beam."""
    u = k / SPACING
    beta = (u / (4.0 * EI)) ** 0.25
    return beta, F_WHEEL * beta / (2.0 * u)


def _hanging_track(n=14, seed=7, k0=K_NO_USP):
    """Stiff track with stiffness scatter, one sleeper 3 mm low and one 0.3 mm low."""
    rng = np.random.default_rng(seed)
    k = k0 * np.clip(1.0 + 0.25 * rng.standard_normal(n), 0.3, None)
    h = 0.05e-3 * rng.standard_normal(n)
    h[4] = -3e-3  # hangs even under the wheel
    h[8] = -0.3e-3  # closes its gap when the wheel comes near
    return k, h


# --------------------------------------------------------------------------------------
# helpers: the equations every time step must satisfy
# --------------------------------------------------------------------------------------
def _check_step_equations(out, k, c, h, p, q, n_before, n_after, G):
    """Verify the stored states step by step against the closed step equations.

    (a) Newmark relations (beta = 1/4, gamma = 1/2) between consecutive steps;
    (b) the rail's equation of motion M a'' + C_rail a' + K_rail a + S^T R = F_weight + loads
        at every step, the loads being the contact forces through Hermite shape functions;
    (c) the tensionless support law on its closed graph: delta > 0 -> R = max(0, k delta +
        c delta'); delta < 0 -> R = 0; delta = 0 (resting) -> 0 <= R <= max(0, c delta');
    (d) the Hertz law with loss of contact at every wheel.
    The step equations are monotone with a unique solution, so (a)-(d) together say each
    step IS that solution.  Returns the largest residuals for inspection.
    """
    track = Track(k, c, h, SPACING, **RAIL, p=p, q=q, n_before=n_before, n_after=n_after)
    wd = 2 * np.arange(track.n_nodes)
    F_w = track.F_static.copy()
    F_w[wd] += track.k_nodes * track.h_nodes  # self weight only
    C_rail = p * track.M + q * track.K_rail
    a, v, acc = out["a"], out["v"], out["acc"]
    R = out["support_force"]
    P = np.atleast_2d(out["contact_force"].T).T
    xw = out["wheel_position"]
    dt = out["time"][1] - out["time"][0]
    # (a)
    scale_a = np.max(np.abs(a))
    np.testing.assert_allclose(
        np.diff(a, axis=0), 0.5 * dt * (v[1:] + v[:-1]), rtol=0, atol=1e-12 * scale_a
    )
    np.testing.assert_allclose(
        np.diff(v, axis=0), 0.5 * dt * (acc[1:] + acc[:-1]), rtol=0,
        atol=1e-12 * np.max(np.abs(v)) + 1e-9 * dt * np.max(np.abs(acc)),
    )
    # (b)
    lhs = (track.M @ acc.T + C_rail @ v.T + track.K_rail @ a.T).T
    lhs[:, wd] += R
    loads = np.tile(F_w, (a.shape[0], 1))
    wr = np.zeros_like(P)
    for n in range(a.shape[0]):
        for j in range(P.shape[1]):
            dofs, Nw = track.wheel_dofs(xw[n, j])
            loads[n, dofs] += P[n, j] * Nw
            wr[n, j] = Nw @ a[n, dofs]
    res_b = np.max(np.abs(lhs - loads))
    # (c)
    delta = a[:, wd] + track.h_nodes
    ddot = v[:, wd]
    kk, cc = track.k_nodes, track.c_nodes
    eps = 1e-14  # m: resting supports have delta = w + h = 0 up to rounding
    touched, free, resting = delta > eps, delta < -eps, np.abs(delta) <= eps
    res_c = max(
        np.max(np.abs(R - np.maximum(0.0, kk * delta + cc * ddot))[touched], initial=0.0),
        np.max(np.abs(R[free]), initial=0.0),
    )
    if np.any(resting):
        upper = np.maximum(0.0, cc * ddot)[resting]
        assert np.all(R[resting] >= -1e-6) and np.all(R[resting] <= upper + 1e-6)
    # (d)
    z_w = out["z"][:, -P.shape[1]:]  # the wheels are the vehicle's last DOFs
    d_c = z_w - wr + np.atleast_2d(out["roughness"].T).T
    P_hertz = np.where(d_c > 0.0, np.maximum(d_c, 0.0) / G, 0.0) ** 1.5
    res_d = np.max(np.abs(P - P_hertz))
    return res_b, res_c, res_d, int(np.count_nonzero(resting))


# --------------------------------------------------------------------------------------
# 1. static tensionless
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_static_tensionless_flexibility_matches_fe(seed):
    """NNLS on the flexibility LCP and the FE active set give the same equilibrium.

    Heights of 0.5 mm rms against a self-weight sag of 0.017 mm: most sleepers hang in the
    unloaded state, the load closes some gaps.  The two models differ only in the far
    ends of 30 m of padding (pinned vs free ends, exp(-beta 30 m) ~ 1e-14) and in rounding:
    the LCP matrix diag(1/k) + D of an 85 m beam has a condition number of ~3e6, so up to
    ~1e-9 can be lost (measured 3e-10); tolerance 1e-7 of the largest value.
    """
    rng = np.random.default_rng(seed)
    n = 40
    k = K_USP * np.clip(1.0 + 0.25 * rng.standard_normal(n), 0.3, None)
    h = 0.5e-3 * rng.standard_normal(n)
    closed = 0
    for j in (0, 17, n - 1):
        flex = flexibility_static_tensionless(k, h, SPACING, **RAIL, load=F_WHEEL, j=j)
        fe = reference_static_tensionless(k, h, SPACING, **RAIL, load=F_WHEEL, j=j)
        for a, b in zip(flex, fe):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * np.max(np.abs(b)))
        w1, w0, R1, R0 = flex
        assert np.all(R1 >= 0.0) and np.all(R0 >= 0.0)
        # complementarity: R = k max(0, w + h) exactly where touched, 0 where lifted
        for w, R in ((w1, R1), (w0, R0)):
            np.testing.assert_allclose(R, k * np.maximum(0.0, w + h), rtol=0, atol=1e-6 * F_WHEEL)
        assert np.count_nonzero(R0 == 0.0) > n // 4  # the case really has hanging sleepers
        closed += np.count_nonzero((R1 > 0.0) & (R0 == 0.0))
    assert closed > 0  # and the load closes gaps


def test_static_tensionless_equilibrium_of_fe_track():
    """Sum of support forces = load + rail weight; their moment balances too (FE, free ends)."""
    n = 30
    k, h = _hanging_track(n)
    n_pad = 50
    track = Track(k, 0.0, h, SPACING, **RAIL, p=0.0, q=0.0, n_before=n_pad, n_after=n_pad)
    j = 9
    _, R = fe_static_equilibrium(track, RAIL["rho"], RAIL["A"], [(j * SPACING, F_WHEEL)])
    length = track.x_nodes[-1] - track.x_nodes[0]
    weight = W_SELF * length
    assert R.sum() == pytest.approx(F_WHEEL + weight, rel=1e-10)
    centroid = 0.5 * (track.x_nodes[0] + track.x_nodes[-1])
    assert R @ track.x_nodes == pytest.approx(F_WHEEL * j * SPACING + weight * centroid, rel=1e-9)
    assert np.all(R >= 0.0) and np.count_nonzero(R == 0.0) >= 1


def test_static_tensionless_without_liftoff_is_linear():
    """Light load, level track: no support lifts off, so tensionless = linear (= reference)."""
    n = 40
    k = np.full(n, K_USP)
    load = 10e3  # uplift ~ 0.043 w0 = 7 um < self-weight sag 17 um: every support stays loaded
    sd_t = static_deflection_tensionless(k, 0.0, SPACING, **RAIL, load=load)
    sd_l = static_deflection_tensionless(k, 0.0, SPACING, **RAIL, load=load, supports="linear")
    # NNLS vs Cholesky on the same (ill-conditioned, see above) system: 1e-8
    np.testing.assert_allclose(sd_t, sd_l, rtol=1e-8)
    # and the linear flexibility model with self weight reproduces the linear reference
    from_ref = reference_static(k, 0.0, SPACING, **RAIL, load=load)[0]
    np.testing.assert_allclose(sd_l, from_ref, rtol=1e-8)
    beta, w0 = _winkler(K_USP)
    assert sd_t[n // 2] == pytest.approx(w0 * load / F_WHEEL, rel=0.03)
    # the wheel load does lift sleepers: the full load changes the measured deflection
    sd_full = static_deflection_tensionless(k, 0.0, SPACING, **RAIL, load=F_WHEEL, js=[n // 2])
    sd_full_lin = static_deflection_tensionless(
        k, 0.0, SPACING, **RAIL, load=F_WHEEL, js=[n // 2], supports="linear"
    )
    assert sd_full[0] > sd_full_lin[0] * (1.0 + 1e-4)


def test_static_hanging_sleeper_is_a_missing_support():
    """A sleeper that never touches carries nothing: same as a linear track without it.

    Also checks the linear model's known artefact: the low sleeper pulls (R < 0).
    """
    n = 41
    k = np.full(n, K_NO_USP)
    h = np.zeros(n)
    i_low, j = 20, 21
    h[i_low] = -1.5e-3
    w1, w0, R1, R0 = flexibility_static_tensionless(k, h, SPACING, **RAIL, load=F_WHEEL, j=j)
    assert R1[i_low] == 0.0 and R0[i_low] == 0.0
    # FE track (the other method) without that support at all: k = 0, h = 0 everywhere
    n_pad = 50
    k0 = k.copy()
    k0[i_low] = 0.0
    track = Track(k0, 0.0, 0.0, SPACING, **RAIL, p=0.0, q=0.0, n_before=n_pad, n_after=n_pad)
    _, R_fe = fe_static_equilibrium(track, RAIL["rho"], RAIL["A"], [(j * SPACING, F_WHEEL)])
    np.testing.assert_allclose(R1, R_fe[n_pad : n_pad + n], rtol=0, atol=1e-7 * F_WHEEL)
    # linear springs instead: the low sleeper pulls the rail down, about -11 kN with the
    # wheel right over it (as the model notes say), -55 kN without the wheel
    _, _, R_over, R_none = flexibility_static_tensionless(
        k, h, SPACING, **RAIL, load=F_WHEEL, j=i_low, supports="linear"
    )
    assert -13e3 < R_over[i_low] < -9e3 and R_none[i_low] < -40e3
    R_over_t = flexibility_static_tensionless(k, h, SPACING, **RAIL, load=F_WHEEL, j=i_low)[2]
    assert R_over_t[i_low] == 0.0


# --------------------------------------------------------------------------------------
# 2. tensionless dynamic pass (1/8 car)
# --------------------------------------------------------------------------------------
def _dip():
    return cosine_dip(3.0, 0.3, 2e-3)


def test_pass_linear_supports_equal_reference_pass():
    """supports='linear' reproduces the linear reference (a different contact solver)."""
    n = 20
    rng = np.random.default_rng(3)
    k = K_USP * np.clip(1.0 + 0.1 * rng.standard_normal(n), 0.3, None)
    h = 0.5e-3 * rng.standard_normal(n)
    kw = dict(speed=120 / 3.6, dt=2e-4, lead_in=8.0, lead_out=4.0, roughness=_dip())
    ref = reference_pass(k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE,
                         coupling="condensed", **kw)
    out = reference_pass_tensionless(k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE,
                                     supports="linear", **kw)
    np.testing.assert_array_equal(out["position"], ref["position"])
    # brentq's xtol (1e-12 W) vs Newton to 1e-12 of the static approach: ~1e-10 W apart
    np.testing.assert_allclose(
        out["contact_force"], ref["contact_force"], rtol=0, atol=1e-8 * W_TOTAL
    )
    np.testing.assert_allclose(out["peak_sleeper_force"], ref["peak_sleeper_force"], rtol=1e-9)
    np.testing.assert_allclose(out["z"], ref["z"], rtol=1e-10)
    assert np.any(out["contact_force"] == 0.0)  # the dip makes the wheel jump


def test_pass_tensionless_without_liftoff_equals_linear_reference():
    """A light vehicle on a level track lifts no support: the tensionless pass is linear.

    Vehicle masses / 25 (4.1 kN): the uplift around the wheel (0.043 w0 inside the rail, up
    to 0.17 w0 of the interior w0 near the free rail ends where the wheel starts and ends:
    10 um) stays below the self-weight sag (17 um) and the damper never unloads a support.
    With the full vehicle the same track does lift sleepers (so the check is not vacuous).
    """
    n = 16
    k = np.full(n, K_USP)
    light = {**VEHICLE, **{m: VEHICLE[m] / 25 for m in ("m_c", "m_b", "m_w")}}
    kw = dict(speed=100 / 3.6, dt=2e-4, lead_in=6.0, lead_out=4.0)
    ref = reference_pass(k, C_SUPPORT, 0.0, SPACING, **RAIL, **DAMPING, **light,
                         coupling="condensed", **kw)
    out = reference_pass_tensionless(k, C_SUPPORT, 0.0, SPACING, **RAIL, **DAMPING, **light, **kw)
    assert np.all(out["n_supports_in_contact"] == out["n_nodes"])
    np.testing.assert_allclose(out["contact_force"], ref["contact_force"], rtol=0,
                               atol=1e-8 * W_TOTAL / 25)
    np.testing.assert_allclose(out["peak_sleeper_force"], ref["peak_sleeper_force"], rtol=1e-9)
    heavy = reference_pass_tensionless(k, C_SUPPORT, 0.0, SPACING, **RAIL, **DAMPING, **VEHICLE,
                                       **kw)
    assert np.min(heavy["n_supports_in_contact"][1:]) < heavy["n_nodes"] - 2


@pytest.fixture(scope="module")
def hanging_pass():
    """100 km/h over stiff track with hanging sleepers, all states stored."""
    k, h = _hanging_track()
    out = reference_pass_tensionless(
        k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE, speed=100 / 3.6, dt=1e-4,
        lead_in=4.0, lead_out=3.0, return_states=True, store_sleeper_forces=True,
    )
    return k, h, out


def test_pass_tensionless_steps_solve_their_equations(hanging_pass):
    k, h, out = hanging_pass
    res_b, res_c, res_d, n_resting = _check_step_equations(
        out, k, C_SUPPORT, h, DAMPING["p"], DAMPING["q"], out["n_before"], out["n_after"],
        hertz_G(VEHICLE["R"]),
    )
    # residuals are rounding of terms up to ~1e6 N (a0 M a, K_rail a) over ~200 DOFs:
    # measured 1e-8 N (b), 4e-10 N (c), 7e-10 N (d); 1e-6 N is 1e-12 of the terms
    assert res_b < 1e-6
    assert res_c < 1e-6
    assert res_d < 1e-6
    # the touchdown closure really occurs here: a support touched again while the rail
    # moves down (c delta' > 0) with a force strictly inside (0, c delta'), which neither
    # "free" (R = 0) nor "pressed" (R = k delta + c delta' with delta > 0) could give
    assert n_resting > 0 and out["n_supports_resting"].sum() == n_resting
    rest = out["support_state"] == RESTING
    jump = C_SUPPORT * out["v"][:, 0::2][rest]
    R_rest = out["support_force"][rest]
    assert np.all(jump > 0.0) and np.any((R_rest > 1e-3 * jump) & (R_rest < (1 - 1e-3) * jump))
    assert np.all(out["support_force"] >= 0.0)
    assert np.all(out["peak_sleeper_force"] >= 0.0)
    assert out["peak_sleeper_force"][4] == 0.0  # 3 mm low: hangs throughout
    assert out["peak_sleeper_force"][8] > 10e3  # 0.3 mm low: the wheel closes the gap
    # momentum of the vehicle = trapezoidal impulse of (weight - contact force)
    t = out["time"]
    m = np.array([VEHICLE["m_c"], VEHICLE["m_b"], VEHICLE["m_w"]])
    impulse = W_TOTAL * t[-1] - np.trapezoid(out["contact_force"], t)
    assert m @ out["zdot"][-1] == pytest.approx(impulse, abs=1e-7 * W_TOTAL * t[-1])
    M_v = np.diag(m)
    K_v = np.array([[6.8e5, -6.8e5, 0], [-6.8e5, 6.8e5 + 1.1e6, -1.1e6], [0, -1.1e6, 1.1e6]])
    C_v = np.array([[3e4, -3e4, 0], [-3e4, 3e4 + 6e4, -6e4], [0, -6e4, 6e4]])
    res_v = (M_v @ out["zddot"].T + C_v @ out["zdot"].T + K_v @ out["z"].T).T
    res_v -= m * G_GRAV
    res_v[:, 2] += out["contact_force"]
    assert np.max(np.abs(res_v)) < 1e-7 * W_TOTAL


def test_pass_tensionless_supports_are_passive(hanging_pass):
    """Energy sanity: work done on the supports >= the elastic energy they store.

    Trapezoidal work of the support forces minus the change of 1/2 k (delta+)^2; for the
    linear law the same sum is exactly sum c dt (mean delta')^2 (tested on the linear pass).
    """
    k, h, out = hanging_pass
    delta = out["a"][:, 0::2] + out["h_nodes"]
    R = out["support_force"]
    work = np.sum(0.5 * (R[1:] + R[:-1]) * np.diff(delta, axis=0))
    stored = 0.5 * out["k_nodes"] @ (np.maximum(delta[-1], 0) ** 2 - np.maximum(delta[0], 0) ** 2)
    assert work - stored > 0.0
    lin = reference_pass_tensionless(
        k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE, speed=100 / 3.6, dt=1e-4,
        lead_in=4.0, lead_out=3.0, return_states=True, supports="linear",
    )
    delta = lin["a"][:, 0::2] + lin["h_nodes"]
    R = lin["support_force"]
    ddot = lin["v"][:, 0::2]
    dt = lin["time"][1]
    work = np.sum(0.5 * (R[1:] + R[:-1]) * np.diff(delta, axis=0))
    stored = 0.5 * lin["k_nodes"] @ (delta[-1] ** 2 - delta[0] ** 2)
    dissipated = np.sum(lin["c_nodes"] * dt * (0.5 * (ddot[1:] + ddot[:-1])) ** 2)
    assert work - stored == pytest.approx(dissipated, rel=1e-7)


def test_pass_tensionless_slow_equals_static():
    """5 km/h over the hanging-sleeper track: every support force is the static one.

    Static solutions by the flexibility method + NNLS (another method) with the pass's own
    contact force at the wheel's position.  The quasi-static difference is the damper
    force of the moving deflection line, c v |w'| with |w'| <= 0.645 beta w0 (Winkler),
    about 45 N here; the tolerance is 1.5 times that.  The linear static solution differs
    by kN at the hanging sleepers, so the test sees the support law.
    """
    k, h = _hanging_track(12)
    speed = 5 / 3.6
    n_pad = 50  # = the flexibility model's 30 m of padding
    out = reference_pass_tensionless(
        k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE, speed=speed, dt=2e-3,
        lead_in=4.0, lead_out=2.0, store_sleeper_forces=True, n_before=n_pad, n_after=n_pad,
    )
    beta, w0 = _winkler(K_NO_USP)
    tol = 1.5 * C_SUPPORT * speed * 0.645 * beta * w0
    model = FlexibilityModel(k, h, SPACING, **RAIL, padding=30.0)
    x, P = out["position"], out["contact_force"]
    static_peak = np.full(k.size, -np.inf)
    worst, worst_lin = 0.0, 0.0
    for i in range(0, x.size, 5):
        _, R = model.solve([(x[i], P[i])])
        R = R[model.section]
        worst = max(worst, np.max(np.abs(R - out["sleeper_force"][i])))
        _, R_lin = model.solve([(x[i], P[i])], supports="linear")
        worst_lin = max(worst_lin, np.max(np.abs(R_lin[model.section] - out["sleeper_force"][i])))
        static_peak = np.maximum(static_peak, R)
    assert worst < tol
    assert worst_lin > 20 * tol
    np.testing.assert_allclose(out["peak_sleeper_force"], static_peak, rtol=0, atol=tol)
    assert np.max(np.abs(P - W_TOTAL)) < 2e-3 * W_TOTAL  # and the wheel load is static


# --------------------------------------------------------------------------------------
# 3. four-axle car
# --------------------------------------------------------------------------------------
def _car_spec_residuals(out, car, offsets):
    """The car's ten equations of motion written out from their definition."""
    o = np.asarray(offsets)
    ob = np.array([o[:2].mean(), o[2:].mean()])
    oc = ob.mean()
    z, zd, zdd, P = out["z"], out["zdot"], out["zddot"], out["contact_force"]
    zc, thc = z[:, 0], z[:, 1]
    zb, thb = z[:, [2, 4]], z[:, [3, 5]]
    zw = z[:, 6:]
    Fs = np.empty((z.shape[0], 2))
    Fp = np.empty((z.shape[0], 4))
    for i in range(2):
        Fs[:, i] = car["k_s"] * (zc + (ob[i] - oc) * thc - zb[:, i]) + car["c_s"] * (
            zd[:, 0] + (ob[i] - oc) * zd[:, 1] - zd[:, 2 + 2 * i]
        )
    for j in range(4):
        i = j // 2
        Fp[:, j] = car["k_p"] * (zb[:, i] + (o[j] - ob[i]) * thb[:, i] - zw[:, j]) + car["c_p"] * (
            zd[:, 2 + 2 * i] + (o[j] - ob[i]) * zd[:, 3 + 2 * i] - zd[:, 6 + j]
        )
    res = [
        car["m_c"] * zdd[:, 0] + Fs.sum(axis=1) - car["m_c"] * G_GRAV,
        car["I_c"] * zdd[:, 1] + Fs @ (ob - oc),
    ]
    for i in range(2):
        on = [2 * i, 2 * i + 1]
        res.append(
            car["m_b"] * zdd[:, 2 + 2 * i] - Fs[:, i] + Fp[:, on].sum(axis=1) - car["m_b"] * G_GRAV
        )
        res.append(car["I_b"] * zdd[:, 3 + 2 * i] + Fp[:, on] @ (o[on] - ob[i]))
    for j in range(4):
        res.append(car["m_w"] * zdd[:, 6 + j] - Fp[:, j] - car["m_w"] * G_GRAV + P[:, j])
    return np.array(res).T, Fs, Fp


def test_car_static_axle_loads_and_spec_equations():
    """Static axle loads sum to the weight, pitch balances; the pass obeys the spec's ODEs."""
    offsets = [0.0, 2.0, 11.0, 14.0]  # unequal bogie wheelbases
    P = car_static_axle_loads(CAR["m_c"], CAR["m_b"], CAR["m_w"], offsets)
    weight = (CAR["m_c"] + 2 * CAR["m_b"] + 4 * CAR["m_w"]) * G_GRAV
    assert P.sum() == pytest.approx(weight, rel=1e-12)
    # statically determinate: each bogie takes half the body, each axle half its bogie
    np.testing.assert_allclose(
        P, (CAR["m_c"] / 4 + CAR["m_b"] / 2 + CAR["m_w"]) * G_GRAV, rtol=1e-12
    )
    n = 10
    k, h = _hanging_track(n, seed=2, k0=K_USP)
    out = reference_car_pass(
        k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **CAR, axle_offsets=offsets,
        speed=100 / 3.6, dt=2e-4, lead_in=2.0, lead_out=2.0, supports="tensionless",
        return_states=True,
    )
    np.testing.assert_allclose(out["static_axle_loads"], P, rtol=1e-12)
    np.testing.assert_allclose(out["contact_force"][0], P, rtol=1e-12)
    res, Fs, Fp = _car_spec_residuals(out, CAR, offsets)
    assert np.max(np.abs(res[0])) < 1e-7 * weight  # static start: accelerations 0
    np.testing.assert_allclose(Fs[0], CAR["m_c"] * G_GRAV / 2, rtol=1e-9)
    np.testing.assert_allclose(Fp[0], P - CAR["m_w"] * G_GRAV, rtol=1e-9)
    assert np.max(np.abs(res)) < 1e-7 * weight
    res_b, res_c, res_d, _ = _check_step_equations(
        out, k, C_SUPPORT, h, DAMPING["p"], DAMPING["q"], out["n_before"], out["n_after"],
        hertz_G(CAR["R"]),
    )
    assert res_b < 1e-6 and res_c < 1e-6 and res_d < 1e-6
    assert np.all(out["support_force"] >= 0.0)
    # vertical momentum balance of the whole car
    m = np.array([CAR["m_c"], 0, CAR["m_b"], 0, CAR["m_b"], 0] + [CAR["m_w"]] * 4)
    t = out["time"]
    impulse = weight * t[-1] - np.trapezoid(out["contact_force"].sum(axis=1), t)
    assert m @ out["zdot"][-1] == pytest.approx(impulse, abs=1e-7 * weight * t[-1])


@pytest.mark.parametrize("supports", ["linear", "tensionless"])
def test_car_with_independent_axles_equals_single_wheels(supports):
    """Massless car body + dumbbell bogies (mass 2 m_b, I_b = 2 m_b a^2) = four 1/8 cars.

    With m_c = I_c = 0 the body transmits no force (its two equations force F_s1 = F_s2 = 0);
    a bogie with I_b = m_bogie a^2 moves its two wheel ends as independent point masses
    m_b.  Each wheel is then the 1/8 car (m_c = 0, m_b, m_w) of reference_pass, on the same
    rail, 30 m from the next: the rail couples them only through fields decayed over 30 m
    (measured, tensionless: 2 N / 2e-10 m at 15 m spacing, 0.06 N / 2e-10 m at 20 m,
    5e-5 N / 6e-14 m at 30 m), hence 1e-8 of the wheel load and 1e-12 m.
    """
    n = 12
    k, h = _hanging_track(n, seed=4, k0=K_USP)
    D = 30.0
    o = [0.0, D, 2 * D, 3 * D]
    m_b, m_w = VEHICLE["m_b"], VEHICLE["m_w"]
    car = dict(m_c=0.0, I_c=0.0, m_b=2 * m_b, I_b=2 * m_b * (D / 2) ** 2, m_w=m_w,
               k_p=VEHICLE["k_p"], c_p=VEHICLE["c_p"], k_s=VEHICLE["k_s"], c_s=VEHICLE["c_s"],
               R=VEHICLE["R"])
    one = dict(VEHICLE, m_c=0.0)
    kw = dict(speed=100 / 3.6, dt=1e-3)
    lead_in, lead_out = 4.0, 8.0
    out = reference_car_pass(k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **car, axle_offsets=o,
                             lead_in=lead_in, lead_out=lead_out, supports=supports, **kw)
    P1 = (m_b + m_w) * G_GRAV
    np.testing.assert_allclose(out["static_axle_loads"], P1, rtol=1e-12)
    peaks = []
    for j in range(4):
        single = reference_pass_tensionless(
            k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **one, lead_in=lead_in + o[j],
            lead_out=lead_out + o[3] - o[j], n_before=out["n_before"], n_after=out["n_after"],
            supports=supports, **kw,
        )
        m = min(single["time"].size, out["time"].size)
        np.testing.assert_allclose(single["position"][:m], out["wheel_position"][:m, j], atol=1e-9)
        np.testing.assert_allclose(single["contact_force"][:m], out["contact_force"][:m, j],
                                   rtol=0, atol=1e-8 * P1)
        np.testing.assert_allclose(single["z"][:m, 2], out["z_wheel"][:m, j], rtol=0, atol=1e-12)
        peaks.append(single["peak_sleeper_force"])
    np.testing.assert_allclose(
        out["peak_sleeper_force"], np.max(peaks, axis=0), rtol=0, atol=1e-8 * P1
    )
    if supports == "linear":
        # and directly against the linear reference for the rear axle, which shares its
        # start (at the rail's free end); the reference's rail ends lead_out (8.4 m) after
        # the section, so compare until the section end (exp(-beta 8.4 m) ~ 1e-4 effect)
        ref = reference_pass(k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **one,
                             lead_in=lead_in + o[3], lead_out=lead_out, coupling="condensed", **kw)
        m = ref["time"].size
        sel = out["wheel_position"][:m, 3] <= (n - 1) * SPACING
        np.testing.assert_allclose(ref["contact_force"][sel], out["contact_force"][:m, 3][sel],
                                   rtol=0, atol=1e-5 * P1)
    else:
        assert np.min(out["n_supports_in_contact"]) < out["n_nodes"] - 4


@pytest.mark.parametrize("supports", ["linear", "tensionless"])
def test_car_slow_pass_equals_static(supports):
    """5 km/h on level USP track: sleeper forces = the static ones under all four axles.

    linear: superposition of single-axle static solutions (static axle loads);
    tensionless: one static NNLS solution with the four loads (no superposition).  Both by
    the flexibility method (30 m padding = the pass's 50 padding sleepers).  Tolerance: the
    quasi-static damper force c v |w'| (about 76 N on this track) times 1.5.
    """
    n = 8
    k = np.full(n, K_USP)
    speed = 5 / 3.6
    out = reference_car_pass(k, C_SUPPORT, 0.0, SPACING, **RAIL, **DAMPING, **CAR,
                             axle_offsets=OFFSETS, speed=speed, dt=4e-3, lead_in=3.0,
                             lead_out=2.0, supports=supports, store_sleeper_forces=True,
                             n_before=50, n_after=50)
    beta, w0 = _winkler(K_USP)
    tol = 1.5 * C_SUPPORT * speed * 0.645 * beta * w0
    model = FlexibilityModel(k, 0.0, SPACING, **RAIL, padding=30.0)
    P = out["static_axle_loads"]
    _, R0 = model.solve([], supports)
    xw = out["wheel_position"]
    worst = 0.0
    for i in range(0, xw.shape[0], 10):
        if supports == "linear":
            R = R0 + sum(model.solve([(xw[i, j], P[j])], "linear")[1] - R0 for j in range(4))
        else:
            R = model.solve(list(zip(xw[i], P)), "tensionless")[1]
        worst = max(worst, np.max(np.abs(R[model.section] - out["sleeper_force"][i])))
    assert worst < tol
    assert np.max(np.abs(out["contact_force"] - P)) < 2e-3 * P.max()
