"""Long trains: each axle's responses on its reach, and identical cars computed once.

* A freight train's bogies chain into one window; each axle's unit responses are kept on its
  reach (``integrator.response_reach``) instead of the whole window. Against responses over the
  whole window (a reach longer than the track): within 1e-9 of the wheel load, the rounding
  level at which the kernels already agree with one another (the truncated responses are below
  1e-10 of their peak).
* ``train_reduction="auto"`` against every axle simulated (``"off"``) on a random track with a
  short-wave rail irregularity: every sleeper's peak force and every axle's largest contact
  force within 2e-3 (twice the default agreement 1e-3 of consecutive cars; the
  requirement is 0.5 %), what was simulated and repeated in ``info``, a row of every axle.
"""
from __future__ import annotations

from functools import partial

import numpy as np
import pytest

import railvti as rv
import railvti.integrator as integrator
from railvti.irregularity import german_psd, lognormal_field, profile_from_psd

V90 = 90 / 3.6


def _track(n, seed):
    rng = np.random.default_rng(seed)
    k = lognormal_field(n, 64.7e6, 0.3, 0.0, 0.6, rng=rng)
    h = profile_from_psd(n, 0.6, partial(german_psd, level="high"), rng=rng, target_std=1.5e-3)
    return rv.Track(stiffness=k, height=h)


def _rail(x):
    """A short-wave rail irregularity (0.1 mm at 0.35 m, 0.3 mm at 2.3 m) [m]."""
    return 0.1e-3 * np.sin(2 * np.pi * x / 0.35) + 0.3e-3 * np.sin(2 * np.pi * x / 2.3)


def _freight(wagons):
    return rv.Train([rv.Car.locomotive()] + [rv.Car.freight_wagon()] * wagons)


def test_reach_of_the_responses_matches_the_whole_window(monkeypatch):
    track = _track(120, 3)
    train = _freight(3)
    cut = rv.simulate_pass(track, train, V90, roughness=_rail, train_reduction="off")
    assert cut.info["windows"] == 1  # the bogies chain into one window, longer than the reach
    assert integrator.response_reach(track.rail, 0.6, 1e-4) < train.length / 0.6
    monkeypatch.setattr(integrator, "response_reach", lambda *args, **kwargs: 100000)
    whole = rv.simulate_pass(track, train, V90, roughness=_rail, train_reduction="off")
    load = float(np.max(train.static_wheel_loads))
    assert np.max(np.abs(cut.contact_force - whole.contact_force)) < 1e-9 * load
    assert np.max(np.abs(cut.axle_peak_sleeper_force - whole.axle_peak_sleeper_force)) < 1e-9 * load


def test_response_reach_bounds_the_step_response():
    rail = rv.Rail.uic60()
    r1, r4 = integrator.response_reach(rail, 0.6, 1e-4), integrator.response_reach(rail, 0.6, 4e-4)
    # about a decade per bay at 1e-4 s; a longer step's response reaches further
    assert 8 <= r1 <= 15 < r4
    assert integrator.response_reach(rail, 0.6, 1e-4, tol=1e-18) > r1


@pytest.mark.slow
def test_identical_wagons_computed_once_reproduce_the_whole_train():
    track = _track(150, 7)
    train = _freight(8)
    auto = rv.simulate_pass(track, train, V90, roughness=_rail)
    off = rv.simulate_pass(track, train, V90, roughness=_rail, train_reduction="off")
    red = auto.info["train_reduction"]
    assert red["mode"] == "auto" and red["cars"] == 9 and red["simulated_cars"] == 4
    assert red["multiplicity"] == 6 and red["repeated_cars"] == (2, 7) and red["agreement"] <= 1e-3
    n_ax = len(train.axle_offsets)
    assert auto.axle_peak_sleeper_force.shape == off.axle_peak_sleeper_force.shape == (n_ax, track.n_sleepers)
    assert np.array_equal(auto.axle_offsets, off.axle_offsets)
    assert auto.contact_force.shape[1] == red["simulated_axles"] == 16
    assert np.array_equal(auto.contact_axles, [*range(12), *range(32, 36)])  # repeated: car 2
    assert off.info["train_reduction"]["simulated_cars"] == 9
    mean_peak = np.mean(off.peak_sleeper_force)
    assert np.max(np.abs(auto.peak_sleeper_force - off.peak_sleeper_force)) < 2e-3 * mean_peak
    assert np.max(np.abs(auto.axle_peak_sleeper_force - off.axle_peak_sleeper_force)) < 2e-3 * mean_peak
    Pa, Po = auto.axle_peak_contact_force, off.axle_peak_contact_force
    assert Pa.shape == Po.shape == (n_ax,)
    assert np.max(np.abs(Pa - Po) / Po) < 2e-3
    # the lead-in is the simulated train's: 30 m beyond its own span
    assert auto.info["lead_in"] == pytest.approx(30.0 + integrator.axle_span(
        rv.Train(train.cars[:4], train.gaps[:3])))


def test_short_rows_and_histories_run_every_axle():
    track = _track(60, 1)
    train = rv.Train([rv.Car.locomotive()] + [rv.Car.coach()] * 3)
    a = rv.simulate_pass(track, train, 160 / 3.6)
    b = rv.simulate_pass(track, train, 160 / 3.6, train_reduction="off")
    assert a.info["train_reduction"]["simulated_cars"] == 4
    assert "no row of 5" in a.info["train_reduction"]["reason"]
    assert a.contact_axles is None and np.array_equal(a.contact_force, b.contact_force)
    h = rv.simulate_pass(_track(60, 1), _freight(6), V90, history_sleepers=[10])
    assert "history" in h.info["train_reduction"]["reason"]
    assert h.axle_peak_sleeper_force.shape[0] == 28


@pytest.mark.parametrize("kwargs, match", [(dict(train_reduction="yes"), "train_reduction = 'yes'"),
                                           (dict(train_reduction=0.5), "train_reduction = 0.5")])
def test_bad_reduction_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rv.simulate_pass(rv.Track(stiffness=np.full(20, 64.7e6)), _freight(1), V90, **kwargs)


@pytest.mark.slow
def test_a_row_between_other_cars_keeps_them_and_their_gaps():
    """Two locomotives ahead, a coach and a locomotive behind the row of 7 wagons, gaps of their
    own: the cars around the row are simulated as they are, the tail shifted forward by the
    four cars left out."""
    loco, wagon = rv.Car.locomotive(), rv.Car.freight_wagon()
    train = rv.Train([loco, loco] + [wagon] * 7 + [rv.Car.coach(), loco], gaps=[3.0, 3.5] + [3.24] * 6 + [4.0, 3.6])
    track = _track(150, 21)
    auto = rv.simulate_pass(track, train, V90, roughness=_rail)
    off = rv.simulate_pass(track, train, V90, roughness=_rail, train_reduction="off")
    red = auto.info["train_reduction"]
    assert red["row"] == (2, 9) and red["simulated_cars"] == 7 and red["multiplicity"] == 5
    assert np.allclose(auto.axle_loads, off.axle_loads) and np.array_equal(auto.axle_offsets, off.axle_offsets)
    tail = auto.contact_axles >= 24  # the row's last wagon and the cars behind it
    np.testing.assert_allclose(auto.column_offsets[tail], off.axle_offsets[auto.contact_axles[tail]] - 4 * 15.74)
    mean_peak = np.mean(off.peak_sleeper_force)
    assert np.max(np.abs(auto.axle_peak_sleeper_force - off.axle_peak_sleeper_force)) < 2e-3 * mean_peak
    assert np.max(np.abs(auto.axle_peak_contact_force - off.axle_peak_contact_force) / off.axle_peak_contact_force) < 2e-3
