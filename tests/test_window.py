"""The general pass kernel (railvti.window): tensionless supports and several wheels.

* for the paper's model (one wheel, linear supports) it agrees with the paper's kernel;
* tensionless passes agree with the blind reference (tests/reference/vti_reference_ext.py, a
  whole-track sparse FE model with its own active-set solution of every step) on the same padded
  track to 1e-8 of the wheel load: both solve the same discrete equations exactly, so only the
  rounding of two different solvers separates them;
* a 5 km/h pass over a hanging sleeper agrees with the static envelope of the exact static
  solution (the blind flexibility method) within 0.1 % of the largest force (the issue asks 1 %;
  what is left is the damper force of the moving deflection bowl, ~c v w' ~ 10 N);
* the moving window against the whole track, for the documented bound;
* the active set settles in few rounds per step, and no support or contact force is negative.
"""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

import railvti as rv
from railvti.integrator import _general_pass, default_window

try:
    from reference.vti_reference_ext import FlexibilityModel, reference_pass_tensionless
except ImportError:  # pragma: no cover - depends on the pytest import mode
    sys.path.insert(0, os.path.dirname(__file__))
    from reference.vti_reference_ext import FlexibilityModel, reference_pass_tensionless

VEH = rv.Vehicle.locomotive()
P0 = VEH.static_wheel_load
RAIL = rv.Rail.uic60()
V100 = 100 / 3.6


def _track(n, k, seed, h_std=0.0, hang=(), supports="tensionless"):
    rng = np.random.default_rng(seed)
    k = k * np.exp(rng.normal(0.0, 0.2, n))
    h = rng.normal(0.0, h_std, n) if h_std else np.zeros(n)
    for j, gap in hang:
        h[j] -= gap
    return rv.Track(stiffness=k, height=h, supports=supports)


def _reference(track, speed, n_before, n_after, lead_in, lead_out, supports):
    v = VEH
    return reference_pass_tensionless(
        track.stiffness, track.damping, track.height, track.spacing, RAIL.E, RAIL.I, RAIL.A, RAIL.density,
        RAIL.p, RAIL.q, v.car_body_mass, v.bogie_mass, v.wheel_mass, v.primary_stiffness, v.primary_damping,
        v.secondary_stiffness, v.secondary_damping, v.wheel_radius, speed, 1e-4, lead_in=lead_in,
        lead_out=lead_out, supports=supports, n_before=n_before, n_after=n_after)


@pytest.mark.parametrize("window", ["auto", None])
def test_general_kernel_equals_the_papers_kernel_on_its_model(window):
    track = _track(80, 40e6, 1, h_std=1e-3, supports="linear")
    a = rv.simulate_pass(track, VEH, V100, 1e-4, window=window)
    w = default_window(track) if window == "auto" else None
    b = _general_pass(track, VEH, V100, 1e-4, None, w, 30.0, 6.0, None)
    assert a.info["kernel"] == "paper" and b.info["kernel"] == "general"
    # the kernels add the same terms in other orders (and fuse other multiply-adds): rounding at
    # 1e-16, amplified by the dynamics over 20 000 steps to at most ~5e-9 (seen here)
    np.testing.assert_allclose(b.contact_force, a.contact_force, rtol=0, atol=1e-8 * P0)
    np.testing.assert_allclose(b.peak_sleeper_force, a.peak_sleeper_force, rtol=2e-8, atol=1e-8 * P0)
    np.testing.assert_array_equal(b.axle_peak_sleeper_force[0], b.peak_sleeper_force)


@pytest.mark.slow
@pytest.mark.parametrize("supports", ["tensionless", "linear"])
def test_pass_vs_blind_reference_on_the_same_padded_track(supports):
    track = _track(50, 64.7e6, 1, hang=((25, 1.0e-3), (30, 0.3e-3)), supports=supports)
    res = _general_pass(track, VEH, V100, 1e-4, None, None, 25.0, 8.0, None)
    ref = _reference(track, V100, *res.info["padding"], 25.0, 8.0, supports)
    on = (res.position >= 0) & (res.position <= track.length)
    P_ref = np.interp(res.position[on], ref["position"], ref["contact_force"])
    assert np.max(np.abs(res.contact_force[on] - P_ref)) < 1e-8 * P0
    np.testing.assert_allclose(res.peak_sleeper_force, ref["peak_sleeper_force"], rtol=0, atol=1e-8 * P0)
    if supports == "tensionless":
        assert res.info["resting_events"] > 0 and ref["n_supports_resting"].max() > 0


@pytest.mark.parametrize("k", [21.4e6, 64.7e6])
@pytest.mark.parametrize("gap", [1.5e-3, 3.0e-3])
def test_hanging_sleeper_slow_pass_vs_static_envelope(k, gap):
    n, j0 = 41, 20
    h = np.zeros(n)
    h[j0] = -gap
    track = rv.Track(stiffness=np.full(n, k), height=h, supports="tensionless")
    res = rv.simulate_pass(track, VEH, 5 / 3.6, 1e-4, history_sleepers=np.arange(j0 - 4, j0 + 5))
    model = FlexibilityModel(track.stiffness, h, track.spacing, RAIL.E, RAIL.I, RAIL.A, RAIL.density)
    env = model.solve([], "tensionless")[1][model.section]
    for x in np.arange(0.0, track.length + 1e-9, 0.05):
        env = np.maximum(env, model.solve([(x, P0)], "tensionless")[1][model.section])
    F = res.peak_sleeper_force
    assert np.max(np.abs(F - env)) < 1e-3 * env.max()
    assert F[j0] == env[j0] == 0.0 or abs(F[j0] - env[j0]) < 1e-3 * env.max()
    assert res.contact_force.min() > 0.0
    assert res.sleeper_force_history.min() >= 0.0 and res.peak_sleeper_force.min() >= 0.0


def test_tensionless_window_holds_its_bound():
    """default_window for tensionless supports: the reach of the static load (docs/theory.md)."""
    for k, gap in ((21.4e6, 1.5e-3), (64.7e6, 3.0e-3)):
        n = 60
        h = np.zeros(n)
        h[30] = -gap
        track = rv.Track(stiffness=np.full(n, k), height=h, supports="tensionless")
        a = rv.simulate_pass(track, VEH, V100, 1e-4)
        b = rv.simulate_pass(track, VEH, V100, 1e-4, window=None)
        assert a.info["window"] == default_window(track) > default_window(rv.Track(stiffness=track.stiffness))
        assert np.max(np.abs(a.peak_sleeper_force - b.peak_sleeper_force)) < 1e-4 * b.peak_sleeper_force.max()
        assert np.max(np.abs(a.contact_force - b.contact_force)) < 3e-4 * P0


def test_active_set_settles_and_forces_stay_non_negative():
    """Random heights leave many sleepers hanging: contacts open and close all along the pass,
    and every step still ends with every support on its law after at most a few rounds."""
    track = _track(60, 40e6, 4, h_std=0.3e-3)
    res = rv.simulate_pass(track, VEH, 160 / 3.6, 1e-4, history_sleepers=np.arange(60))
    assert res.static_sleeper_force.min() == 0.0  # some sleepers hang under the rail's weight
    assert res.info["active_set_rounds"] > 100
    assert res.info["max_rounds_per_step"] <= 4
    assert res.sleeper_force_history.min() >= 0.0
    assert res.contact_force.min() >= 0.0


def test_rail_irregularity_on_the_track_equals_roughness():
    irr = rv.RailIrregularity.from_spectrum(-40.0, 40.0, seed=3) + rv.RailIrregularity.welds(
        -40.0, 40.0, spacing=15.0, depth=0.2e-3, length=0.8)
    for supports in ("linear", "tensionless"):
        base = _track(50, 50e6, 2, h_std=0.2e-3, supports=supports)
        with_irr = rv.Track(stiffness=base.stiffness, height=base.height, supports=supports, rail_irregularity=irr)
        a = rv.simulate_pass(with_irr, VEH, V100, 1e-4)
        b = rv.simulate_pass(base, VEH, V100, 1e-4, roughness=irr)
        np.testing.assert_array_equal(a.contact_force, b.contact_force)
        np.testing.assert_array_equal(a.peak_sleeper_force, b.peak_sleeper_force)
        assert a.contact_force.std() > 1.5 * rv.simulate_pass(base, VEH, V100, 1e-4).contact_force.std()


def test_irregularity_must_cover_the_pass():
    irr = rv.RailIrregularity.from_spectrum(-5.0, 40.0, seed=3)
    track = rv.Track(stiffness=np.full(50, 50e6), rail_irregularity=irr)
    with pytest.raises(ValueError, match="covers"):
        rv.simulate_pass(track, VEH, V100, 1e-4)


def test_cross_iteration_is_for_the_papers_model():
    track = rv.Track(stiffness=np.full(20, 50e6), supports="tensionless")
    with pytest.raises(ValueError, match="cross"):
        rv.simulate_pass(track, VEH, V100, 1e-4, coupling="cross")
