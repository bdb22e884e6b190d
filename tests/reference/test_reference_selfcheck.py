"""Self-checks of the independent reference implementation against analytics and against
itself (two methodologically different solutions of the same problem).

These tests do not touch the production engine; they establish that the reference can be
trusted as the engine's yardstick.
"""

import math

import numpy as np
import pytest

from .vti_reference import (
    G_GRAV,
    cosine_dip,
    flexibility_static,
    n_padding_sleepers,
    reference_pass,
    reference_static,
)

# UIC60 rail, MODEL.md section 4
RAIL = dict(E=2.1e11, I=3.055e-5, A=7.686e-3, rho=7850.0)
# locomotive 1/8 car, Table 1
VEHICLE = dict(
    m_c=6156.0, m_b=3079.75, m_w=1264.0, k_p=1.1e6, c_p=6e4, k_s=6.8e5, c_s=3e4, R=0.5
)
DAMPING = dict(p=0.5, q=2e-4)
C_SUPPORT = 5e4
SPACING = 0.6
K_USP = 21.4e6
F_WHEEL = 103e3
W_TOTAL = (VEHICLE["m_c"] + VEHICLE["m_b"] + VEHICLE["m_w"]) * G_GRAV
SPEED = 100 / 3.6
DT = 1e-4


def _scattered_track(n, seed, k_scatter=0.25, h_std=0.5e-3):
    rng = np.random.default_rng(seed)
    k = K_USP * np.clip(1.0 + k_scatter * rng.standard_normal(n), 0.3, None)
    h = h_std * rng.standard_normal(n)
    return k, h


def _dip():
    """Cosine dip (r < 0) deep and short enough to make the wheel lose contact."""
    return cosine_dip(8.0, 0.3, 2e-3)


# --------------------------------------------------------------------------------------
# (a) continuous Winkler beam
# --------------------------------------------------------------------------------------
def test_static_deflection_matches_winkler_beam():
    n = 101
    k = np.full(n, K_USP)
    deflection, geometry = reference_static(k, 0.0, SPACING, **RAIL, load=F_WHEEL)
    u = K_USP / SPACING
    beta = (u / (4.0 * RAIL["E"] * RAIL["I"])) ** 0.25
    w0 = F_WHEEL * beta / (2.0 * u)
    # discrete supports at l = 0.6 m differ from the continuous foundation by ~0.2 %
    assert deflection[n // 2] == pytest.approx(w0, rel=0.03)
    # 30 m of padding: every section sleeper sees an "infinite" track
    np.testing.assert_allclose(deflection, deflection[n // 2], rtol=1e-9)
    # loaded geometry = -(load part + self-weight part), uniform heights 0
    w_self = RAIL["rho"] * RAIL["A"] * G_GRAV * SPACING / K_USP
    np.testing.assert_allclose(-geometry, deflection + w_self, rtol=1e-9)


# --------------------------------------------------------------------------------------
# (b) FE brute force vs flexibility method
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_static_fe_matches_flexibility_method(seed):
    n = 60
    k, h = _scattered_track(n, seed)
    deflection, _ = reference_static(k, h, SPACING, **RAIL, load=F_WHEEL)
    for j in range(n):
        w_flex = flexibility_static(k, SPACING, RAIL["E"], RAIL["I"], F_WHEEL, j)
        assert w_flex[j] == pytest.approx(deflection[j], rel=1e-3)
    # the whole influence line agrees too (FE column j of K^-1 via a second route)
    j = n // 3
    w_flex = flexibility_static(k, SPACING, RAIL["E"], RAIL["I"], F_WHEEL, j)
    assert np.max(np.abs(w_flex)) == pytest.approx(deflection[j], rel=1e-3)


def test_static_heights_enter_linearly():
    """Loaded geometry is affine in h; a uniform lift raises it one-to-one."""
    n = 40
    k, h = _scattered_track(n, 5)
    _, g0 = reference_static(k, h, SPACING, **RAIL, load=F_WHEEL)
    _, g1 = reference_static(k, h + 1e-3, SPACING, **RAIL, load=F_WHEEL)
    np.testing.assert_allclose(g1 - g0, 1e-3, rtol=1e-8)


# --------------------------------------------------------------------------------------
# (c) a pass on a smooth uniform track
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def uniform_pass():
    n = 60
    return reference_pass(
        np.full(n, K_USP), C_SUPPORT, 0.0, SPACING, **RAIL, **DAMPING, **VEHICLE,
        speed=SPEED, dt=DT, lead_in=20.0, lead_out=20.0, coupling="condensed",
    )


def test_pass_time_grid_convention(uniform_pass):
    n = 60
    x = uniform_pass["position"]
    assert x[0] == -20.0
    assert uniform_pass["time"][0] == 0.0
    x_end = (n - 1) * SPACING + 20.0
    assert x[-1] <= x_end < x[-1] + SPEED * DT
    np.testing.assert_allclose(np.diff(x), SPEED * DT, rtol=1e-9)
    assert uniform_pass["n_before"] == n_padding_sleepers(20.0, SPACING) == 34
    assert uniform_pass["contact_force"][0] == pytest.approx(W_TOTAL, rel=1e-12)


def test_pass_mean_contact_force_equals_weight(uniform_pass):
    P = uniform_pass["contact_force"]
    assert P.mean() == pytest.approx(W_TOTAL, rel=5e-3)
    # exact discrete momentum balance of the trapezoidal (Newmark 1/4, 1/2) vehicle:
    # sum m_i zdot_i(T) = int (W - P) dt evaluated with the trapezoidal rule
    t = uniform_pass["time"]
    m = np.array([VEHICLE["m_c"], VEHICLE["m_b"], VEHICLE["m_w"]])
    impulse = W_TOTAL * t[-1] - np.trapezoid(P, t)
    assert m @ uniform_pass["zdot"][-1] == pytest.approx(impulse, abs=1e-6 * W_TOTAL * DT)


def test_pass_uniform_track_values(uniform_pass):
    """Sanity numbers of MODEL.md (Table 3 USP 33.85 kN, section 6 sigma ~0.45 kN)."""
    x = uniform_pass["position"]
    P = uniform_pass["contact_force"]
    in_section = (x >= 0.0) & (x <= 59 * SPACING)
    assert 0.35e3 < P[in_section].std() < 0.55e3
    peak = uniform_pass["peak_sleeper_force"]
    assert peak.mean() == pytest.approx(33.85e3, rel=0.02)
    assert np.ptp(peak) < 1e-3 * peak.mean()  # uniform track -> uniform peaks


# --------------------------------------------------------------------------------------
# (d) cross iteration vs exact condensation
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["smooth_scatter", "dip_loss_of_contact"])
def test_cross_iteration_matches_condensation(case):
    n = 30
    k, h = _scattered_track(n, 3, k_scatter=0.1)
    kwargs = dict(speed=120 / 3.6, dt=DT, lead_in=10.0, lead_out=5.0)
    if case == "dip_loss_of_contact":
        kwargs["roughness"] = _dip()
    res = {
        coupling: reference_pass(
            k, C_SUPPORT, h, SPACING, **RAIL, **DAMPING, **VEHICLE, coupling=coupling,
            **kwargs,
        )
        for coupling in ("cross", "condensed")
    }
    a, b = res["cross"], res["condensed"]
    assert np.max(np.abs(a["contact_force"] - b["contact_force"])) < 1e-3 * W_TOTAL
    np.testing.assert_allclose(a["peak_sleeper_force"], b["peak_sleeper_force"], rtol=1e-3)
    np.testing.assert_allclose(a["z"], b["z"], rtol=0, atol=1e-9)
    if case == "dip_loss_of_contact":
        assert np.any(a["contact_force"] == 0.0) and np.any(b["contact_force"] == 0.0)
        assert math.isclose(a["contact_force"].max(), b["contact_force"].max(), rel_tol=1e-6)
