"""Sections without a deflection run: initialisation on an assumed support stiffness (issue 19,
part 3).

The round trip: a synthetic track with a known uniform stiffness and known heights gives its
loaded geometry (railvti's static solution, ``loaded_geometry``); initialised from that geometry
alone with the true stiffness assumed, the heights come back. The height solve is one sparse
linear solve of the same static equations, so the heights must agree to rounding (1e-9 m is about
1e6 times the rounding of a 1 mm height and far below any measurement). An assumed deflection
goes through the conversion to a stiffness on the discrete rail first, which is solved by
Brent's method to 1e-12 in ln k.
"""
import json

import numpy as np
import pytest

import railvti as rv
from railvti.config import ConfigError, loads
from railvti.irregularity import german_psd, profile_from_psd
from railvti.montecarlo import LogNormalField, _stiffness_track
from railvti.track import loaded_geometry, static_deflection

import fieldlike as fl

LOAD = 103e3
K_TRUE = 68.3e6  # N/m, the no-USP section of the bundled example


def _track(n=300, k=K_TRUE, seed=0, sigma_h=0.8e-3):
    rng = np.random.default_rng(seed)
    h = profile_from_psd(n, 0.6, lambda o: german_psd(o, "low"), rng, target_std=sigma_h)
    return rv.Track(stiffness=np.full(n, k), height=h - h.mean(), spacing=0.6)


def test_round_trip_with_the_true_stiffness_assumed_recovers_the_heights():
    track = _track()
    z = loaded_geometry(track, LOAD)
    for assumed in (rv.AssumedStiffness(stiffness=K_TRUE),
                    rv.AssumedStiffness(deflection=float(static_deflection(track, LOAD)[150]))):
        # absolute datum: the geometry fixes every height
        t_abs, rep = rv.initialise(None, z, assumed_stiffness=assumed, datum="absolute")
        assert np.max(np.abs(t_abs.stiffness / K_TRUE - 1)) < 1e-9
        assert np.max(np.abs(t_abs.height - track.height)) < 1e-9
        # as recording cars deliver it: mean-free geometry, mean height fixed (0 here, as the truth)
        t_free, rep = rv.initialise(None, z - z.mean(), assumed_stiffness=assumed)
        assert rep.datum == "mean-free"
        assert np.max(np.abs(t_free.height - track.height)) < 1e-9
        assert rep.stiffness_assumed and rep.assumed_stiffness == assumed
        assert "assumed uniform support stiffness 68.3 kN/mm" in rep.stiffness_source
        assert np.isnan(rep.deflection_rmse) and rep.geometry_rmse < 1e-10
        np.testing.assert_allclose(rep.back_deflection, static_deflection(track, LOAD), rtol=1e-9)


def test_a_wrong_assumption_is_reported_as_assumed():
    track = _track()
    z = loaded_geometry(track, LOAD)
    wrong = rv.AssumedStiffness(deflection=1.5e-3, cov=0.3, correlation_length=5.0)
    t, rep = rv.initialise(None, z - z.mean(), assumed_stiffness=wrong)
    # the geometry is reproduced whatever the stiffness (the heights take it up) ...
    assert rep.geometry_rmse < 1e-10
    # ... but the stiffness is the assumption's, and every report says so
    assert rep.stiffness_assumed
    assert "from an assumed deflection of 1.5 mm under 103 kN" in rep.stiffness_source
    assert "coefficient of variation 0.3" in rep.stiffness_source
    assert "no deflection measured" in rep.optimizer_status
    assert np.allclose(rep.back_deflection, 1.5e-3, rtol=1e-9)
    assert abs(t.stiffness[0] / K_TRUE - 1) > 0.3
    assert np.max(np.abs(t.height - track.height)) > 1e-5
    # a measured deflection says so too
    _, rep_m = rv.initialise(static_deflection(track, LOAD), z)
    assert not rep_m.stiffness_assumed and rep_m.stiffness_source == "measured deflection"


def test_deflection_from_stiffness_agrees_with_winkler_for_a_soft_track():
    """On a soft track the load spreads over many sleepers and the discrete rail is close to the
    Winkler beam (paper eq. 22); the conversion must agree with it to within the Winkler beam's
    discreteness error (a few per cent at 20 kN/mm and 0.6 m)."""
    w = 2.0e-3
    k = rv.AssumedStiffness(deflection=w).support_stiffness(0.6, rv.Rail.uic60(), LOAD)
    k_w = float(rv.initialisation.winkler_stiffness(w, 0.6, rv.Rail.uic60().EI, LOAD))
    assert abs(k / k_w - 1) < 0.05
    tr = rv.Track(stiffness=np.full(50, k), height=np.zeros(50), spacing=0.6)
    assert abs(static_deflection(tr, LOAD)[25] / w - 1) < 1e-9


@pytest.mark.parametrize("w", [0.5e-3, 1.0e-3, 2.0e-3])
def test_the_stiffness_search_warns_of_no_unit_slip(w):
    """The search for the assumed deflection's stiffness probes stiffnesses far off the answer;
    those probes are not the user's values, and the user must not be told to check their units
    (the bundled recording example was, twice)."""
    import warnings

    from railvti._plausible import PlausibilityWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        k = rv.AssumedStiffness(deflection=w).support_stiffness(0.6, rv.Rail.uic60(), LOAD)
    assert 5e6 < k < 2e9


@pytest.mark.parametrize("kw, text", [
    (dict(), "exactly one of stiffness"),
    (dict(stiffness=8e7, deflection=1e-3), "exactly one of stiffness"),
    (dict(stiffness=80.0), "AssumedStiffness.stiffness = 80.0 N/m: allowed 1e+06 ... 2e+09 N/m"),
    (dict(deflection=1.2), "AssumedStiffness.deflection = 1.2 m: allowed"),
    (dict(deflection=1e-3, cov=-0.1), "AssumedStiffness.cov = -0.1"),
    (dict(deflection=1e-3, correlation_length=float("nan")), "AssumedStiffness.correlation_length"),
])
def test_assumption_checks(kw, text):
    with pytest.raises(ValueError, match=text.replace("+", r"\+").replace(".", r"\.")):
        rv.AssumedStiffness(**kw)


def test_initialise_input_checks():
    z = loaded_geometry(_track(60), LOAD)
    with pytest.raises(ValueError, match="no deflection was measured"):
        rv.initialise(None, z)
    with pytest.raises(ValueError, match="not both"):
        rv.initialise(np.full(60, 1e-3), z, assumed_stiffness=rv.AssumedStiffness(stiffness=K_TRUE))
    with pytest.raises(ValueError, match="supports = 'tensionless' with an assumed stiffness"):
        rv.initialise(None, z, assumed_stiffness=rv.AssumedStiffness(stiffness=K_TRUE), supports="tensionless")
    with pytest.raises(ValueError, match="was it given in mm"):
        rv.initialise(None, z * 1e3, assumed_stiffness=rv.AssumedStiffness(stiffness=K_TRUE))


def test_read_measurements_without_deflection(tmp_path):
    track = _track(60)
    z = loaded_geometry(track, LOAD)
    sec = rv.MeasuredSection("geo", np.arange(60) * 0.6, None, [0.0, 30.0], np.vstack([z, z]) - z.mean())
    path = rv.write_measurements(sec, tmp_path / "geo.csv")
    assert "deflection_mm" not in path.read_text().splitlines()[0]
    back = rv.read_measurements(path)
    assert back.deflection is None
    np.testing.assert_allclose(back.geometry, sec.geometry, atol=1e-7)


def test_band_realisations_keep_the_measured_geometry():
    """Each realisation of the stiffness unknown re-solves the heights: its loaded geometry is the
    measured one (to rounding), its stiffness varies with the given CoV."""
    track = _track(400)
    z = loaded_geometry(track, LOAD)
    z = z - z.mean()
    field = LogNormalField(1.0, 0.3, 3.0)
    ks = []
    for i in range(3):
        tr = _stiffness_track(track, field, z, seed=7, i=i, load=LOAD, smoothing=None)
        g = loaded_geometry(tr, LOAD)
        assert np.max(np.abs((g - g.mean()) - z)) < 1e-9
        ks.append(tr.stiffness / K_TRUE)
    ks = np.array(ks)
    assert not np.allclose(ks[0], ks[1])
    # the CoV of 1200 correlated draws (3 m over 0.6 m: about 240 independent ones) within 25 %
    assert 0.22 < ks.std() / ks.mean() < 0.38


CFG = """
[study]
name = "geometry only"
[traffic]
mgt_per_day = 0.07
[[section]]
name = "geo"
file = "geo.csv"
[settlement]
law = "linear_hettler"
s = 4e-9
[run]
days = 30
"""


@pytest.fixture()
def geo_file(tmp_path):
    track = _track(60)
    z = loaded_geometry(track, LOAD)
    sec = rv.MeasuredSection("geo", np.arange(60) * 0.6, None, [0.0], (z - z.mean())[None])
    rv.write_measurements(sec, tmp_path / "geo.csv")
    return tmp_path


@pytest.mark.parametrize("track_keys, field, text", [
    ("", "section[0].file", "no 'deflection_mm' column"),
    ("assumed_stiffness_kN_per_mm = 0.05", "track.assumed_stiffness_kN_per_mm", "0.05 kN/mm: outside the allowed"),
    ("assumed_deflection_mm = 80", "track.assumed_deflection_mm", "80.0 mm: outside the allowed range (>= 0.01 and <= 50 mm)"),
    ("assumed_deflection_mm = 1.0\nassumed_stiffness_kN_per_mm = 60", "track.assumed_deflection_mm", "give one"),
    ("assumed_stiffness_cov = 0.3", "track.assumed_stiffness_kN_per_mm", "without an assumed stiffness"),
    ("assumed_deflection_mm = 1.0\nassumed_stiffness_cov = 3", "track.assumed_stiffness_cov", "outside the allowed"),
    ("assumed_deflection_mm = 1.0\nsupports = 'tensionless'", "track.supports", "tensionless"),
])
def test_config_errors(geo_file, track_keys, field, text):
    cfg_text = CFG + (f"[track]\n{track_keys}\n" if track_keys else "")
    with pytest.raises(ConfigError) as exc:
        cfg = loads(cfg_text, base_dir=geo_file)
        cfg.read_sections()
    assert any(f == field and text in m for f, m in exc.value.problems), exc.value.problems


def test_study_says_the_stiffness_was_assumed(geo_file):
    cfg = loads(CFG + "[track]\nassumed_deflection_mm = 1.2\nassumed_stiffness_cov = 0.2\n"
                "[output]\nfolder = 'out'\nfigures = false\n", base_dir=geo_file)
    assert cfg.assumed_stiffness == rv.AssumedStiffness(deflection=1.2e-3, cov=0.2)
    assert loads(cfg.to_toml(), base_dir=geo_file).assumed_stiffness == cfg.assumed_stiffness
    res = rv.run_study(cfg)
    r = res.results[("geo", "base")]
    assert r.initialisation.stiffness_assumed
    text = r.initialisation.stiffness_source
    assert "assumed deflection of 1.2 mm" in text
    ds = r.to_dataset()
    assert ds.attrs["initialisation_stiffness"] == "assumed"
    assert ds.attrs["initialisation_assumed_deflection_m"] == pytest.approx(1.2e-3)
    assert "measured_deflection" not in ds
    back = rv.SectionResult.from_dataset(ds, cfg.rail, "geo")
    assert back.initialisation.assumed_stiffness == cfg.assumed_stiffness
    assert back.measured.deflection is None
    summary = json.loads((geo_file / "out" / "summary.json").read_text())
    assert summary["initialisation_stiffness"]["geo"] == text
    html = (geo_file / "out" / "report.html").read_text()
    assert "assumed deflection of 1.2 mm" in html and "not measured" in html


def test_synchronised_calibration_on_sections_without_deflection(tmp_path):
    """Geometry-only field-like runs (uniform true stiffness, one s) calibrate with the true
    stiffness assumed as with the measured deflection: s within 10 % of the truth (the
    synchronised method's spread on these sizes is 2-3 %, tests/test_calibration.py) and the
    uncertainty covers the error."""
    rng = np.random.default_rng(3)
    w, runs, _ = fl.truth_runs(360, K_TRUE, 0.0, 0.8e-3, rng, s_cov=0.0)
    sec = rv.MeasuredSection("geo", np.arange(360) * 0.6, None, fl.DAYS, runs)
    res = fl.calibrate([sec], "synchronised", assumed_stiffness=rv.AssumedStiffness(stiffness=K_TRUE))
    assert abs(res.s / fl.S_TRUE - 1) < 0.1, res.message
    assert abs(res.s - fl.S_TRUE) < 2 * res.s_std, res.message
    with pytest.raises(ValueError, match="no deflection run"):
        fl.calibrate([sec], "synchronised")


def test_forecast_band_carries_the_stiffness_unknown():
    """With relative_std = 0 every realisation of the band has the same settlement coefficient:
    without the stiffness unknown they are identical, with it their crossing days differ."""
    import warnings
    from railvti.forecasting import d1_quality
    from railvti.limits import QualityLimits
    from railvti.montecarlo import forecast_band
    rng = np.random.default_rng(3)
    s = 3e-9 * np.exp(0.5 * rng.standard_normal(200) - 0.125)
    track = rv.Track(stiffness=np.full(200, K_TRUE), height=0.0)
    z = loaded_geometry(track, LOAD)
    kw = dict(seed=4, track=track, vehicle=rv.Vehicle.locomotive(), speed=100 / 3.6, settlement=rv.LinearHettler(s),
              traffic=rv.Traffic.from_mgt(0.07, 21), days=np.arange(0, 361, 60.0), relative_std=0.0, updates=20.0,
              subsection_length=60.0, dt=2e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hist = rv.simulate(track, kw["vehicle"], kw["speed"], kw["settlement"], kw["traffic"], kw["days"], 20.0,
                           dt=2e-4, subsection_length=60.0)
        lim = QualityLimits(alert_sigma=0.5 * float(d1_quality(hist, 60.0).sigma_d1.values[-1].min()))
        plain = forecast_band(3, limits=lim, **kw)
        drawn = forecast_band(3, limits=lim, stiffness_field=LogNormalField(1.0, 0.3, 3.0), loaded_geometry=z, **kw)
    a = plain.alert_day.values
    assert np.all(np.isfinite(a)) and np.all(a == a[0])
    b = drawn.alert_day.values
    assert not np.all(b == b[0])
    assert drawn.attrs["stiffness_cov"] == 0.3
    with pytest.raises(ValueError, match="needs loaded_geometry"):
        forecast_band(2, limits=lim, stiffness_field=LogNormalField(1.0, 0.3, 3.0), **kw)
