"""Maintenance forecasting: limits, tamping, the law's restart, crossing days, the band, resume.

The test section is built so that its D1 standard deviation grows steadily: a level track on
uniform supports with a per-sleeper settlement coefficient (log-normal, CoV 0.5), i.e.
differential settlement not correlated with the loaded geometry (docs/levelling.md).
"""
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

import railvti as rv
from railvti.config import ConfigError, builtin_config
from railvti.forecasting import d1_quality, forecast, intervention_plan
from railvti.limits import QualityLimits, UnverifiedLimitsWarning, speed_classes, subsection_quality
from railvti.maintenance import Maintenance, PostTamping
from railvti.montecarlo import forecast_band
from railvti.settlement import Hettler, LawState, LinearHettler
from railvti.track import Track

N, L, SPEED, DT = 400, 120.0, 100 / 3.6, 2e-4
TRAFFIC = rv.Traffic.from_mgt(0.07, 21)
VEHICLE = rv.Vehicle.locomotive()


def _s_field(seed=3):
    rng = np.random.default_rng(seed)
    return 3e-9 * np.exp(0.5 * rng.standard_normal(N) - 0.125)


def _track():
    return Track(stiffness=np.full(N, 64.7e6), height=0.0)


def _run(law, days, updates=10.0, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rv.simulate(_track(), VEHICLE, SPEED, law, TRAFFIC, days, updates, dt=DT, subsection_length=L, **kw)


# --------------------------------------------------------------------------- limits
def test_shipped_limits_are_ordered_and_flagged_unverified():
    classes = speed_classes()
    assert list(classes) == ["V<=80", "80<V<=120", "120<V<=160", "160<V<=230", "230<V<=300"]
    for name in classes:
        for bound in ("lower", "upper"):
            with pytest.warns(UnverifiedLimitsWarning):
                lim = QualityLimits.en13848_5(name, bound=bound)
            assert lim.alert_peak <= lim.intervention_peak <= lim.immediate_action_peak
            assert lim.alert_sigma is not None and not lim.verified and "EN 13848-5" in lim.source
    with pytest.warns(UnverifiedLimitsWarning):
        assert QualityLimits.en13848_5("auto", speed=100 / 3.6).speed_class == "80<V<=120"


def test_bad_limits_name_the_field():
    with pytest.raises(ValueError, match="alert_sigma = 0.003 m is above intervention_sigma = 0.002 m"):
        QualityLimits(alert_sigma=3e-3, intervention_sigma=2e-3)
    with pytest.raises(ValueError, match=r"speed_class = 'V>400': unknown speed class; allowed: 'V<=80'"):
        QualityLimits.en13848_5("V>400", warn=False)
    for r in (0.0, 1.5, -0.2):
        with pytest.raises(ValueError, match=r"residual = .*must be a number > 0 and <= 1"):
            PostTamping(r)
    m = Maintenance(PostTamping(0.5), tamping_days=(800.0,), strategy="section")
    with pytest.raises(ValueError, match=r"tamping_days\[0\] = 800 d: outside the horizon of the run \(0, 400\] d"):
        _run(LinearHettler(3e-9), 400.0, maintenance=m)


@pytest.mark.parametrize("changes, field, text", [
    ({"forecast": {"years": 2, "alert_sigma_mm": 3.0, "intervention_sigma_mm": 2.0}}, "forecast.alert_sigma_mm",
     "forecast.alert_sigma_mm = 3 mm is above forecast.intervention_sigma_mm = 2 mm"),
    ({"forecast": {"years": 2, "speed_class": "V>400"}}, "forecast.speed_class", "unknown speed class; allowed"),
    ({"forecast": {"years": 2}, "maintenance": {"residual": 1.2}}, "maintenance.residual",
     "maintenance.residual = 1.2: outside the allowed range (> 0 and <= 1)"),
    ({"forecast": {"years": 2}, "maintenance": {"residual": 0.5, "tamping_days": [900]}}, "maintenance.tamping_days",
     "maintenance.tamping_days[0] = 900 d: outside the horizon (0, 730.5] d"),
])
def test_config_errors(changes, field, text):
    with pytest.raises(ConfigError) as e:
        builtin_config(changes=changes)
    assert field in [f for f, _ in e.value.problems] and text in str(e.value)


# --------------------------------------------------------------------------- law state
def test_law_state_restart_groups_sleepers():
    law = Hettler(r=1e-4)
    F = np.linspace(30e3, 50e3, 6)
    st = LawState(6, passes=1000.0)
    assert np.array_equal(st.settlement(law, F, 500.0), law.settlement(F, 1000.0, 1500.0))
    st.restart([True, False, True, False, False, False])
    ds = st.settlement(law, F, 500.0)
    fresh, old = law.settlement(F, 0.0, 500.0), law.settlement(F, 1000.0, 1500.0)
    assert np.array_equal(ds, np.where([1, 0, 1, 0, 0, 0], fresh, old))
    assert np.all(fresh > 3 * old)  # the logarithmic law settles fast again


def test_maintenance_that_never_tamps_leaves_the_loop_bit_identical():
    law = LinearHettler(_s_field())
    days = [0, 40, 100]
    plain = _run(law, days)
    lim = QualityLimits(alert_sigma=0.05, intervention_sigma=0.06)  # never reached
    cared = _run(law, days, maintenance=Maintenance(PostTamping(0.5), limits=lim, automatic=True,
                                                     subsection_length=L))
    for v in ("height", "loaded_geometry", "peak_sleeper_force", "sigma", "passes", "updates"):
        assert np.array_equal(plain[v].values, cared[v].values), v
    assert cared.sizes["tamping"] == 0


# --------------------------------------------------------------------------- tamping
def test_tamping_restores_the_configured_residual():
    law, T = LinearHettler(_s_field()), 200.0
    before = _run(law, [0, T])
    q = subsection_quality(before.loaded_geometry.values[-1], 0.6, L)
    model = PostTamping(residual=0.4, offset=0.05e-3)
    hist = _run(law, [0, T, 300], maintenance=Maintenance(model, tamping_days=(T,), strategy="section",
                                                           subsection_length=L))
    assert hist.sizes["tamping"] == 1 and hist.tamping_day.values[0] == T
    # the state just before the tamping is that of the run without it, computed independently
    np.testing.assert_allclose(hist.sigma_d1_before_tamping.values[0], q.sigma, rtol=1e-9)
    after = hist.sigma_d1.sel(day=T).values  # the output day of a tamping holds the state after it
    np.testing.assert_allclose(after, 0.05e-3 + 0.4 * q.sigma, rtol=1e-6)


# the synthetic sub-sections' sigma (0.02 mm) is below any real limit: the limit between them is warned about
@pytest.mark.filterwarnings("ignore::railvti._plausible.PlausibilityWarning")
def test_settlement_after_tamping_follows_the_law_restart():
    # r small enough that one daily update after the restart stays within the stability bound
    law, T = Hettler(r=_s_field() * 1e4), 30.0  # mean r 3e-5 mm/kN^1.6, differential
    day = [0, T - 1, T, T + 1]
    ref = _run(law, day, updates="days")
    q = subsection_quality(ref.loaded_geometry.sel(day=T).values, 0.6, L)
    alert = 0.5 * (q.sigma[0] + q.sigma[1])  # only the sub-section above it is tamped
    assert abs(q.sigma[0] - q.sigma[1]) > 0.05 * q.sigma.max() > 1e-6
    lim = QualityLimits(alert_sigma=alert)
    plan = Maintenance(PostTamping(0.5), tamping_days=(T,), limits=lim, strategy="subsection", subsection_length=L)
    hist = _run(law, day, updates="days", maintenance=plan)
    assert hist.updates.sel(day=T + 1) - hist.updates.sel(day=T) == 1  # one update: exact comparison
    F = hist.peak_sleeper_force.sel(day=T).values
    dh = hist.height.sel(day=T).values - hist.height.sel(day=T + 1).values
    n_T, dn = float(hist.passes.sel(day=T)), TRAFFIC.passes_per_day
    tamped = np.flatnonzero(hist.tamped.values[0])
    assert tamped.size == 1
    a, b = [0, 200] if tamped[0] == 0 else [200, 400]
    inner = np.arange(a + 20, b - 20) if tamped[0] == 0 else np.arange(a + 20, min(b, N))
    np.testing.assert_allclose(dh[inner], law.settlement(F, 0.0, dn)[inner], rtol=1e-12)
    far = np.arange(b + 20, N) if tamped[0] == 0 else np.arange(0, a - 20)
    np.testing.assert_allclose(dh[far], law.settlement(F, n_T, n_T + dn)[far], rtol=1e-12)
    assert np.all(dh[inner] > 5 * law.settlement(F, n_T, n_T + dn)[inner])


# --------------------------------------------------------------------------- forecast
def test_crossing_day_matches_the_simulated_history_within_one_update():
    law, update = LinearHettler(_s_field()), 10.0
    dense = _run(law, np.arange(0, 721, update), updates=update)
    coarse = _run(law, np.arange(0, 721, 90.0), updates=update)
    sig = d1_quality(dense, L).sigma_d1.values
    limit = float(np.percentile(sig[-1], 50))  # reached by some sub-sections within the horizon
    assert np.all(np.diff(sig, axis=0)[:, sig[-1] >= limit] > 0)  # steady growth, by construction
    lim = QualityLimits(alert_sigma=limit)
    f = forecast(coarse, lim)
    for j in range(sig.shape[1]):
        hit = np.flatnonzero(sig[:, j] >= limit)
        if hit.size == 0:
            assert np.isnan(f.alert_day.values[j]) and f.alert_status.values[j] == "not reached"
            continue
        first = dense.day.values[hit[0]]  # the first update at which the history is at the limit
        assert first - update <= f.alert_day.values[j] <= first + update
        assert f.alert_status.values[j] == "reached"
    assert forecast(coarse, QualityLimits(alert_sigma=10 * limit)).alert_status.values[0] == "not reached"


@pytest.mark.slow
def test_band_contains_the_crossings_of_s_at_plus_minus_one_std():
    s, rel, days = _s_field(), 0.2, np.arange(0, 721, 60.0)
    base = _run(LinearHettler(s), days, updates=20.0)
    limit = 0.5 * float(d1_quality(base, L).sigma_d1.values[-1].min())  # reached mid-horizon
    lim = QualityLimits(alert_sigma=limit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        band = forecast_band(8, seed=11, track=_track(), vehicle=VEHICLE, speed=SPEED, settlement=LinearHettler(s),
                             traffic=TRAFFIC, days=days, limits=lim, relative_std=rel, updates=20.0,
                             subsection_length=L, dt=DT)
    f = forecast(base, lim, band=band)
    lo, hi = f.alert_day_band.values
    for k in (1 - rel, 1 + rel):
        g = forecast(_run(LinearHettler(s * k), days, updates=20.0), lim)
        reached = np.isfinite(g.alert_day.values)
        assert reached.all()
        assert np.all(lo[reached] <= g.alert_day.values[reached])
        assert np.all(g.alert_day.values[reached] <= hi[reached])
        assert np.all(hi[~reached] == np.inf)


def test_automatic_tamping_at_the_intervention_limit_and_the_plan():
    law = LinearHettler(_s_field())
    lim = QualityLimits(alert_sigma=0.25e-3, intervention_sigma=0.35e-3)
    plan = Maintenance(PostTamping(0.3), limits=lim, automatic=True, subsection_length=L)
    hist = _run(law, np.arange(0, 1081, 60.0), updates=20.0, maintenance=plan)
    assert hist.sizes["tamping"] >= 1 and set(hist.tamping_trigger.values) == {"intervention"}
    e = 0
    j = int(np.flatnonzero(hist.tamped.values[e])[0])
    # tamped at the first update boundary at or above the intervention limit
    assert hist.sigma_d1_before_tamping.values[e, j] >= lim.intervention_sigma
    df = intervention_plan(hist, lim)
    row = df[(df.subsection == j) & (df.cycle == 0)].iloc[0]
    assert row.tamping_day == hist.tamping_day.values[e]
    assert row.tamping_day - 20.0 <= row.intervention_day <= row.tamping_day
    assert row.alert_day < row.intervention_day


# --------------------------------------------------------------------------- resume
_SCRIPT = """
import sys, warnings
import numpy as np
sys.path.insert(0, {tests!r})
import test_maintenance as tm
from railvti.limits import QualityLimits
from railvti.maintenance import Maintenance, PostTamping
from railvti.settlement import Hettler
lim = QualityLimits(alert_sigma=0.2e-3, intervention_sigma=0.25e-3)
plan = Maintenance(PostTamping(0.3), tamping_days=(200.0,), limits=lim, automatic=True, strategy="subsection",
                   subsection_length=tm.L)
h = tm._run(Hettler(r=tm._s_field() * 1e5), np.arange(0, 801, 100.0), updates=4.0, maintenance=plan, checkpoint={ckpt!r})
h.to_netcdf({out!r})
"""


@pytest.mark.slow
def test_resume_after_sigkill_is_bit_identical(tmp_path):
    # 800 days (was 1500): the run tamps at day 200 and 7 more times up to day 752 (automatic,
    # intervention limit), so the kill (after the first tamping) still has tampings on both sides;
    # the loop is resumed and compared as before at half the cost
    ckpt, out = tmp_path / "loop.npz", tmp_path / "full.nc"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(_SCRIPT.format(tests=os.path.dirname(__file__), ckpt=str(ckpt),
                                                     out=str(tmp_path / "unused.nc"))))
    proc = subprocess.Popen([sys.executable, str(script)])
    killed_at = None
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            if ckpt.exists():
                try:
                    with np.load(ckpt) as z:
                        t, tampings = float(z["t"]), int(z["care_event_day"].size)
                except Exception:  # being replaced
                    t, tampings = 0.0, 0
                if tampings >= 1 and t < 700:
                    os.kill(proc.pid, signal.SIGKILL)
                    killed_at = (t, tampings)
                    break
            time.sleep(0.05)
    finally:
        if proc.poll() is None and killed_at is None:
            proc.kill()
        proc.wait()
    assert killed_at is not None, "the run finished before it could be killed after a tamping"
    assert proc.returncode == -signal.SIGKILL
    script.write_text(textwrap.dedent(_SCRIPT.format(tests=os.path.dirname(__file__), ckpt=str(ckpt), out=str(out))))
    subprocess.run([sys.executable, str(script)], check=True)  # resumes from the checkpoint
    import xarray as xr
    resumed = xr.open_dataset(out).load()
    lim = QualityLimits(alert_sigma=0.2e-3, intervention_sigma=0.25e-3)
    plan = Maintenance(PostTamping(0.3), tamping_days=(200.0,), limits=lim, automatic=True, strategy="subsection",
                       subsection_length=L)
    full = _run(Hettler(r=_s_field() * 1e5), np.arange(0, 801, 100.0), updates=4.0, maintenance=plan)
    assert full.sizes["tamping"] > killed_at[1]  # tampings before and after the kill
    for v in full.data_vars:
        if full[v].dtype.kind in "fiu":
            assert np.array_equal(full[v].values, resumed[v].values), v
    assert list(full.tamping_trigger.values) == [str(x) for x in resumed.tamping_trigger.values]


# --------------------------------------------------------------------------- study
@pytest.mark.slow
def test_study_with_forecast_and_tamping_writes_plan_report_and_resumes(tmp_path, monkeypatch):
    import pandas as pd
    import xarray as xr
    from railvti.runner import run_study
    changes = {"settlement": {"s": 4e-9}, "variants": {"rails": [], "vehicles": []},
               "run": {"updates": 30, "subsection_length_m": 100.0, "dt_s": 2e-4},
               # no figure files (the report, checked below, still draws its figures; a forecast
               # study's figures are checked in the browser in test_report_reading)
               "output": {"markdown": False, "figures": False},
               "forecast": {"years": 3, "output_interval_days": 60, "alert_sigma_mm": 0.8,
                            "intervention_sigma_mm": 1.0, "band_realisations": 2, "band_relative_std": 0.2},
               "maintenance": {"residual": 0.5, "automatic": True, "strategy": "subsection"}}
    # the first 400 sleepers (240 m, two sub-sections of 100 m) of each bundled section, all its
    # runs: what is checked is the plumbing (plan, forecast file, report, resume), which does not
    # depend on the length; the whole sections took 4 times as long
    from railvti.io import MeasuredSection
    from railvti.studies import load_sections
    n = 400
    sections = [MeasuredSection(s.name, s.positions[:n], s.deflection[:n], s.days, s.geometry[:, :n], dict(s.metadata))
                for s in load_sections()]
    cfg = builtin_config(changes=changes, sections=sections, base_dir=tmp_path)
    r = run_study(cfg, resume=False)
    out = cfg.output.folder
    assert not r.errors
    assert any("not verified" in w for w in r.warnings)  # the shipped limits are flagged
    plan = pd.read_csv(out / "intervention_plan.csv")
    hist = xr.open_dataset(out / "history_no_usp.nc")
    assert hist.sizes["tamping"] >= 1 and "sigma_d1" in hist
    tampings = plan.dropna(subset=["tamping_day"])
    assert sorted(tampings.tamping_day.unique()) == sorted(set(hist.tamping_day.values))
    f = xr.open_dataset(out / "forecast_no_usp.nc")
    assert {"alert_day", "intervention_day_band", "km_from"} <= set(f.variables)
    text = (out / "report.html").read_text()
    assert "Maintenance forecast" in text and "Intervention plan" in text and "Limits not verified" in text
    # results read back from the files: the same forecast. Without the report (checked above):
    # the report draws every figure even with output.figures = false, a third of a run
    # ... and the forecast band's realisations read back from its store, not run again
    import railvti.simulation

    def no_loop(*args, **kwargs):
        raise AssertionError("the resumed study ran the settlement loop")
    monkeypatch.setattr(railvti.simulation, "simulate", no_loop)
    again = run_study(builtin_config(changes={**changes, "output": {**changes["output"], "report": False}},
                                     sections=sections, base_dir=tmp_path), resume=True)
    assert not again.errors
    assert all(x.from_file for x in again.results.values())
    for key, fc in r.forecasts.items():
        g = again.forecasts[key]
        assert np.array_equal(fc.intervention_day.values, g.intervention_day.values, equal_nan=True)
        assert np.array_equal(fc.tampings.values, g.tampings.values)
