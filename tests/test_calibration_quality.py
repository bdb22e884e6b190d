"""A calibration that knows how much it explains (issue 19, part 4).

The share of the measured change the model explains, the runs and the span; the ill-posed flag on
too few runs, too short a span and too little explained (thresholds in railvti.calibration and
docs/theory.md); the bundled example data are not flagged; every forecast carries the quality and
an ill-posed calibration gives no intervention plan without an explicit override.

Field-like runs come from tests/fieldlike.py (its own loop, a known s, 0.05 mm noise): one
section of 216 m with one s for every sleeper, where the model is right and only the record
decides.
"""
import json
import warnings

import numpy as np
import pytest

import railvti as rv
from railvti import calibration as cal_mod
from railvti.calibration import explained_share
from railvti.config import ConfigError, builtin_config
from railvti.forecasting import IllPosedCalibrationError, calibration_attrs, forecast, intervention_plan
from railvti.limits import QualityLimits

import fieldlike as fl


def test_explained_share_is_the_documented_formula():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(3, 50))
    p = 0.5 * d + rng.normal(scale=0.1, size=d.shape)
    assert explained_share(d, p) == pytest.approx(1 - np.sum((d - p) ** 2) / np.sum(d ** 2), rel=1e-12)
    assert explained_share(d, d) == 1.0
    assert explained_share(d, np.zeros_like(d)) == 0.0
    assert explained_share(d, 2 * d) == pytest.approx(0.0)  # overshooting by the change itself: no better
    # lists of arrays (one per section) are pooled
    assert explained_share([d[:1], d[1:]], [p[:1], p[1:]]) == pytest.approx(explained_share(d, p), rel=1e-12)
    assert np.isnan(explained_share(np.zeros(4), np.ones(4)))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Noise-free-model truth (one s) on 10 runs over 350 days, the default 0.05 mm noise."""
    rng = np.random.default_rng(5)
    w, z, _ = fl.truth_runs(360, 68.3e6, 0.27, 0.8e-3, rng, s_cov=0.0)
    return w, z


def _section(runs, idx, days=fl.DAYS, name="s"):
    w, z = runs
    return rv.MeasuredSection(name, np.arange(z.shape[1]) * 0.6, w, np.asarray(days)[idx], z[idx])


def test_a_good_record_is_not_flagged_and_reports_its_quality(runs):
    res = fl.calibrate([_section(runs, slice(None))], "synchronised")
    assert not res.ill_posed and res.reasons == [], res.message
    assert res.runs == 10 and res.span_days == 350.0
    assert res.explained_share >= cal_mod.MIN_EXPLAINED_SHARE
    assert res.explained_share_per_section["s"] == pytest.approx(res.explained_share)
    assert "explains" in res.message
    q = res.quality()
    assert q["ill_posed"] is False and q["runs"] == 10 and q["explained_share"] == res.explained_share
    json.dumps(q)  # plain values: it goes into calibration.json and summary.json


def test_a_pair_of_runs_a_month_apart_is_ill_posed(runs):
    res = fl.calibrate([_section(runs, [0, 1])], "synchronised")  # days 0 and 21
    assert res.ill_posed
    assert res.runs == 2 and res.span_days == 21.0
    text = " ".join(res.reasons)
    assert "fewer than 4" in text and "span 21 days" in text
    # what it explains is reported (here 6 %: one s for every sleeper, so little besides noise
    # is left unexplained), even where the runs and the span already flag it
    assert np.isfinite(res.explained_share) and "explains" in res.message


def test_enough_runs_over_too_short_a_span_is_ill_posed(runs):
    days = np.array([0, 7, 14, 21, 28, 35, 42, 49, 56, 63.0])  # the truth's own runs relabelled: the
    res = fl.calibrate([_section(runs, slice(None), days=days)], "synchronised")  # record is what counts
    assert res.ill_posed and res.runs == 10 and res.span_days == 63.0
    assert any("span 63 days" in r for r in res.reasons)
    assert not any("fewer than" in r for r in res.reasons)


def test_a_record_the_model_does_not_explain_is_ill_posed(runs):
    """Noise of 0.5 mm on every run (ten times the default): the same settlement, but the model
    explains a few per cent of the measured change; runs and span are fine."""
    w, z = runs
    noisy = z + np.random.default_rng(9).normal(0.0, 5e-4, z.shape)
    res = fl.calibrate([_section((w, noisy), slice(None))], "synchronised")
    assert res.runs == 10 and res.span_days == 350.0
    assert res.explained_share < cal_mod.MIN_EXPLAINED_SHARE
    assert res.ill_posed
    assert any("explains" in r and "less than 5%" in r for r in res.reasons), res.reasons


@pytest.mark.slow
def test_the_bundled_example_is_not_flagged():
    """The bundled example (synchronised, 19 runs over 350 days), calibrated as the built-in study
    does: not ill-posed, and its explained share is the documented 18 % (docs/theory.md)."""
    from railvti import runner
    cfg = builtin_config()
    secs = cfg.read_sections()
    tracks = [runner.build_track(cfg, s, cfg.base_variant, i)[0] for s, i in zip(secs, cfg.rail_irregularities(secs))]
    vehicle, speed, traffic = cfg.loop_inputs()
    res = rv.calibrate_settlement(secs, vehicle, speed, traffic, "synchronised", alpha=cfg.settlement.alpha,
                                  rail=cfg.rail, load=cfg.measurement_load, damping=cfg.support_damping,
                                  smoothing=cfg.smoothing, updates=cfg.run.updates, dt=cfg.run.dt,
                                  max_increment=cfg.run.max_increment, tracks=tracks, geometry_band=cfg.geometry_band)
    assert not res.ill_posed, res.message
    assert res.runs == 19 and res.span_days == 350.0
    assert 0.15 < res.explained_share < 0.22
    assert abs(res.s / 4e-9 - 1) < 0.1


# --------------------------------------------------------------------------- forecasts and plans
N, L = 200, 60.0


@pytest.fixture(scope="module")
def history():
    rng = np.random.default_rng(3)
    s = 3e-9 * np.exp(0.5 * rng.standard_normal(N) - 0.125)
    track = rv.Track(stiffness=np.full(N, 64.7e6), height=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rv.simulate(track, rv.Vehicle.locomotive(), 100 / 3.6, rv.LinearHettler(s),
                           rv.Traffic.from_mgt(0.07, 21), np.arange(0, 361, 60.0), 20.0, dt=2e-4,
                           subsection_length=L)


def _cal(ill):
    return rv.CalibrationResult(s=4e-9, s_std=4e-10, method="synchronised", alpha=1.6, misfit=1e-4, iterations=3,
                                ill_posed=ill, message="m", explained_share=0.03 if ill else 0.3,
                                runs=2 if ill else 19, span_days=21.0 if ill else 350.0,
                                reasons=["2 geometry run(s) per section at most"] if ill else [])


def test_plan_refused_on_an_ill_posed_calibration_without_override(history):
    lim = QualityLimits(alert_sigma=1e-5)
    with pytest.raises(IllPosedCalibrationError, match="2 geometry run.*allow_ill_posed=True"):
        intervention_plan(history, lim, calibration=_cal(True))
    plan = intervention_plan(history, lim, calibration=_cal(True), allow_ill_posed=True)
    assert plan.attrs["calibration_ill_posed"] == 1 and plan.attrs["calibration_runs"] == 2
    assert "2 geometry run" in plan.attrs["calibration_reasons"]
    # a well-posed calibration, or none (s given): the plan as before
    good = intervention_plan(history, lim, calibration=_cal(False))
    assert good.attrs["calibration_ill_posed"] == 0 and good.attrs["calibration_explained_share"] == 0.3
    plain = intervention_plan(history, lim)
    assert plain.equals(good) and not any(k.startswith("calibration_") for k in plain.attrs)
    # the forecast carries the quality too (a dict as in calibration.json works as well)
    f = forecast(history, lim, calibration=_cal(True).quality())
    assert f.attrs["calibration_ill_posed"] == 1 and f.attrs["calibration_span_days"] == 21.0
    assert calibration_attrs({"method": "given", "s": 4e-9}) == {}


def test_config_key_for_the_override():
    fc = {"years": 1, "alert_sigma_mm": 0.8}
    cfg = builtin_config(changes={"forecast": dict(fc, allow_ill_posed_calibration=True)})
    assert cfg.forecast.allow_ill_posed_calibration is True
    assert builtin_config(changes={"forecast": fc}).forecast.allow_ill_posed_calibration is False
    with pytest.raises(ConfigError) as exc:
        builtin_config(changes={"forecast": dict(fc, allow_ill_posed_calibration="yes")})
    assert any(f == "forecast.allow_ill_posed_calibration" and "true or false" in m for f, m in exc.value.problems)


def test_study_on_an_ill_posed_calibration_gives_no_plan_unless_allowed(tmp_path, runs):
    """A study calibrated on a pair of runs: its forecast, band and summary say ill-posed, and it
    has no intervention plan until forecast.allow_ill_posed_calibration = true."""
    sec = _section(runs, [0, 1])
    changes = {"variants": {"rails": [], "vehicles": [], "s_map": False}, "measurement": {"geometry_band_m": False},
               "run": {"updates": 30, "subsection_length_m": 100.0, "dt_s": fl.DT},
               "output": {"markdown": False, "figures": False, "folder": "out"},
               "forecast": {"years": 1, "output_interval_days": 60, "alert_sigma_mm": 0.05,
                            "band_realisations": 2}}
    r = rv.run_study(builtin_config(changes=changes, sections=[sec], base_dir=tmp_path), resume=False)
    assert r.calibration["ill_posed"] and r.calibration["runs"] == 2
    assert r.plans == {}
    assert any("no intervention plan" in w for w in r.warnings)
    f = r.forecasts[("s", "base")]
    assert f.attrs["calibration_ill_posed"] == 1 and "fewer than 4" in f.attrs["calibration_reasons"]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["settlement"]["ill_posed"] and summary["settlement"]["span_days"] == 21.0
    assert "explained_share" in summary["settlement"]
    assert "share of the measured change explained" in (tmp_path / "out" / "report.html").read_text()
    import pandas as pd
    row = pd.read_csv(tmp_path / "out" / "settlement.csv").iloc[0]
    assert row["explained_share_per_section_s"] == pytest.approx(r.calibration["explained_share"]) and "fewer than 4" in row.reasons
    changes["forecast"]["allow_ill_posed_calibration"] = True
    changes["output"]["report"] = False  # the plan is what is checked; the report draws every figure
    r = rv.run_study(builtin_config(changes=changes, sections=[sec], base_dir=tmp_path), resume=True)
    plan = r.plans[("s", "base")]
    assert plan.attrs["calibration_ill_posed"] == 1
