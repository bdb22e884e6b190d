"""Synchronisation of recording runs (railvti.synchronise, read_measurements(..., synchronise=True)).

Generated runs: one track profile (German low-disturbance spectrum, 0.8 mm, drawn at 0.05 m and
interpolated by a cubic spline, so it is defined between samples), recorded by each run at its own
odometer positions p, i.e. at the true positions x with x + o(x) = p, plus 0.05 mm of noise and a
small change of the track between runs (0.05 mm, of the German spectrum's shape: runs about a
month apart). The offset o(x) of each run is known: an offset, a scale
and a jump (a step smoothed over 0.5 m). Recovered "to a tenth of a sample spacing" is checked
away from the jumps (more than one jump window, 30 m, from a jump); within that distance the
jump's position is found to a few metres only, which is what the method claims.
"""
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import railvti as rv
from railvti.irregularity import german_psd, profile_from_psd
from railvti.synchronisation import JUMP_WINDOW, SynchronisationError

import fieldlike as fl


def _profile(length, rng, sigma=0.8e-3, fine=0.05, margin=60.0):
    n = int((length + 2 * margin) / fine)
    z = profile_from_psd(n, fine, lambda o: german_psd(o, "low"), rng, target_std=sigma)
    return CubicSpline(-margin + fine * np.arange(n), z)


def _offset(off, scale, jumps=()):
    def o(x):
        x = np.asarray(x, float)
        v = off + (scale - 1.0) * x
        for xj, size in jumps:
            v = v + size * 0.5 * (1.0 + np.tanh((x - xj) / 0.5))
        return v
    return o


def _record(profile, o, length, h, rng, noise=5e-5, change=None, name="run"):
    """A run at its own positions 0, h, ... <= length: the true positions solve x + o(x) = p."""
    p = np.arange(0.0, length + 1e-9, h)
    x = p.copy()
    for _ in range(60):  # contraction: |o'| < 1 away from the jumps' 0.5 m ramps
        x = p - o(x)
    z = profile(x) + rng.normal(0.0, noise, p.size)
    if change is not None:
        z = z + change(x)
    return rv.Recording(position=p, level=z, name=name)


def _runs(h, seed=0, length=1000.0, n=4, jumps=True, change=0.05e-3):
    rng = np.random.default_rng(seed)
    prof = _profile(length, rng)
    truth = [_offset(0.0, 1.0)]
    recs = [_record(prof, truth[0], length, h, rng, name="reference")]
    for k in range(n):
        jump = [(rng.uniform(0.3, 0.7) * length, rng.choice([-1, 1]) * rng.uniform(0.4, 0.8))] if jumps else []
        o = _offset(rng.uniform(-4, 4), 1.0 + rng.uniform(-3e-4, 3e-4), jump)
        chg = _profile(length, rng, sigma=change) if change else None
        truth.append((o, jump))
        recs.append(_record(prof, o, length, h, rng, change=chg, name=f"run {k + 1}"))
    return recs, truth


@pytest.mark.parametrize("h", [0.25, 0.6])
def test_known_offsets_scales_and_jumps_are_recovered_to_a_tenth_of_a_sample(h):
    recs, truth = _runs(h)
    aligned, rep = rv.synchronise(recs)
    assert rep.reference == 0 and np.all(rep.offsets[0] == 0)
    x = rep.positions
    for i, (o, jumps) in enumerate(truth[1:], start=1):
        away = rep.covered[i].copy()
        for xj, _ in jumps:
            away &= np.abs(x - xj) > JUMP_WINDOW
        err = rep.offset(i, x[away]) - o(x[away])
        assert np.max(np.abs(err)) < 0.1 * h, (i, np.max(np.abs(err)))
        # the scale is the drift without the jump, to 1e-4 (it trades off against the jump's size)
        assert abs(rep.scale[i] - (o(1.0) - o(0.0) + 1.0)) < 1e-4
        assert rep.correlation_after[i] > rep.correlation_before[i]
        assert rep.difference_rms_after[i] < rep.difference_rms_before[i]
        # the aligned run is the reference's track: the difference is noise and change only
        assert rep.difference_rms_after[i] < 0.3 * rep.difference_rms_before[i] or rep.correlation_before[i] > 0.9
        assert aligned[i].position is not recs[i].position and np.array_equal(aligned[i].position, x)


def test_report_table_and_offset_convention():
    recs, truth = _runs(0.6, seed=1, n=2, jumps=False)
    aligned, rep = rv.synchronise(recs)
    df = rep.to_dataframe()
    assert list(df.index) == [0, 1, 2]
    for col in ("offset_start_m", "offset_end_m", "scale", "correlation_before", "correlation_after",
                "difference_rms_before_mm", "difference_rms_after_mm"):
        assert col in df.columns
    o = truth[1][0]
    assert abs(df.loc[1, "offset_start_m"] - o(0.0)) < 0.06
    # a feature at reference position x is at x + offset in the run: the aligned level there is the run's
    x = 500.0
    z_run = np.interp(x + rep.offset(1, x), recs[1].position, recs[1].level)
    assert abs(np.interp(x, aligned[1].position, aligned[1].level) - z_run) < 0.1 * np.std(recs[1].level)
    assert rep.band_reason and rep.band[0] == 3.0


def test_a_run_of_another_track_is_refused():
    recs, _ = _runs(0.25, seed=2, n=1, jumps=False)
    other = _record(_profile(1000.0, np.random.default_rng(99)), _offset(0.0, 1.0), 1000.0, 0.25,
                    np.random.default_rng(5), name="other track")
    with pytest.raises(SynchronisationError, match=r"run 2 \('other track'\) cannot be aligned.*best correlation"):
        rv.synchronise(recs + [other])


def test_runs_that_do_not_overlap_are_refused():
    rng = np.random.default_rng(3)
    prof = _profile(2000.0, rng)
    a = _record(prof, _offset(0.0, 1.0), 900.0, 0.25, rng, name="a")
    far = _record(prof, _offset(0.0, 1.0), 900.0, 0.25, rng, name="b")
    far = rv.Recording(position=far.position + 1000.0, level=far.level, name="b")
    with pytest.raises(SynchronisationError, match=r"run 1 \('b'\).*overlap.*less than the 100 m needed"):
        rv.synchronise([a, far])


def test_gaps_are_left_out_and_stay_gaps():
    recs, truth = _runs(0.25, seed=4, n=1, jumps=False)
    z = np.array(recs[1].level)
    z[1200:1400] = np.nan            # 50 m without data
    z[3000:3010] = np.nan
    run = rv.Recording(position=recs[1].position, level=z, name="gappy")
    ref_z = np.array(recs[0].level)
    ref_z[2000:2100] = np.nan
    ref = rv.Recording(position=recs[0].position, level=ref_z, name="ref")
    aligned, rep = rv.synchronise([ref, run])
    o = truth[1][0]
    x = rep.positions
    err = rep.offset(1, x) - o(x)
    assert np.max(np.abs(err[rep.covered[1]])) < 0.025
    # the gap is where the run's gap maps to, not bridged
    lo, hi = run.position[1200] - o(300.0), run.position[1399] - o(300.0)
    inside = (x > lo + 0.5) & (x < hi - 0.5)
    assert np.isnan(aligned[1].level[inside]).all()


def test_input_checks():
    recs, _ = _runs(0.6, seed=5, n=1, jumps=False)
    with pytest.raises(ValueError, match="reference = 3"):
        rv.synchronise(recs, reference=3)
    with pytest.raises(ValueError, match="max_offset"):
        rv.synchronise(recs, max_offset=-1.0)
    with pytest.raises(TypeError, match=r"recordings\[1\]"):
        rv.synchronise([recs[0], "run.csv"])
    pairs = [(r.position, r.level) for r in recs]
    aligned, rep = rv.synchronise(pairs)
    assert rep.names == ("run 0", "run 1")


# --------------------------------------------------------------------------- read_measurements
def _write_runs(tmp_path, sec, rng, errors=True):
    """The section's day 0 in the main file (with the deflection), every later run in a geometry
    file of its own at its own odometer positions (0.6 m steps over the same nominal chainage)."""
    import pandas as pd

    x = sec.positions
    main = tmp_path / f"{sec.name}.csv"
    pd.DataFrame({"position_m": x, "deflection_mm": sec.deflection * 1e3,
                  "geometry_day000_mm": sec.geometry[0] * 1e3}).to_csv(main, index=False)
    files, truth = {}, {}
    for day, z in zip(sec.days[1:], sec.geometry[1:]):
        if errors:
            jump = [(rng.uniform(0.3, 0.7) * x[-1], rng.choice([-1, 1]) * rng.uniform(0.3, 0.6))]
            o = _offset(rng.uniform(-4, 4), 1.0 + rng.uniform(-3e-4, 3e-4), jump)
        else:
            o = _offset(0.0, 1.0)
        p = x.copy()
        xt = p.copy()
        for _ in range(60):
            xt = p - o(xt)
        inside = (xt >= x[0]) & (xt <= x[-1])
        level = CubicSpline(x, z)(xt[inside])
        f = tmp_path / f"{sec.name}_day{int(day):03d}.csv"
        pd.DataFrame({"position_m": p[inside], "geometry_mm": level * 1e3}).to_csv(f, index=False)
        files[float(day)], truth[float(day)] = f, o
    return main, files, truth


def test_read_measurements_synchronises_geometry_files(tmp_path):
    rng = np.random.default_rng(7)
    length = 600.0
    prof = _profile(length, rng)
    x = np.arange(0.0, length + 1e-9, 0.6)
    days = np.array([0.0, 30.0, 60.0])
    geo = np.array([prof(x) + rng.normal(0, 5e-5, x.size) for _ in days])
    sec = rv.MeasuredSection("s", x, np.full(x.size, 1e-3), days, geo - geo.mean(axis=1, keepdims=True))
    main, files, truth = _write_runs(tmp_path, sec, rng)
    with pytest.raises(rv.io.MeasurementFileError, match="do not cover"):
        rv.read_measurements(main, geometry_files=files)
    got = rv.read_measurements(main, geometry_files=files, synchronise=True)
    rep = got.metadata["synchronisation"]
    assert rep.n_runs == 3 and rep.reference == 0
    # the section is cut to the sleepers every aligned run covers: a few metres at most
    assert got.n_sleepers > x.size - 2 * 4.2 / 0.6 - 2
    for k, day in enumerate(days[1:], start=1):
        o = truth[day]
        err = rep.offset(k, got.positions) - o(got.positions)
        assert np.median(np.abs(err)) < 0.06
        # the runs are back on the sleepers: as close to run 0 as the noise allows
        d = got.geometry[k] - got.geometry[0]
        assert np.sqrt(np.mean((d - d.mean()) ** 2)) < 3 * 5e-5 * np.sqrt(2)


@pytest.mark.slow
def test_field_like_runs_with_odometer_errors_calibrate_as_the_synchronised_originals(tmp_path):
    """The issue's case: each run's positions carry an offset up to +-4 m, a scale up to 3e-4 and a
    jump; read with synchronise=True, the synchronised calibration is as good as on the originals."""
    rng = np.random.default_rng(11)
    originals, disturbed = [], []
    for sec in fl.field_sections(0, tmp_path, n=700, s_cov=0.0):
        originals.append(sec)
        main, files, _ = _write_runs(tmp_path, sec, rng)
        disturbed.append(rv.read_measurements(main, geometry_files=files, synchronise=True))
    ref = fl.calibrate(originals, "synchronised")
    res = fl.calibrate(disturbed, "synchronised")
    assert not ref.ill_posed, ref.message
    assert not res.ill_posed, res.message
    assert abs(res.s / fl.S_TRUE - 1) < 0.15, res.message
    assert abs(res.s - fl.S_TRUE) < 2 * res.s_std, res.message
    assert abs(res.s / ref.s - 1) < 0.05, (res.s, ref.s)


@pytest.mark.slow
def test_bundled_example_data_are_left_as_they_are():
    """The bundled runs are synchronised already: every offset found is below 0.05 m and the
    calibrated s moves by less than 1 % with synchronise=True.

    The runs are synchronised over the whole sections (1100 sleepers); s is calibrated on the
    first 400 sleepers of each, at 46 % of the time. The check bites there as on the whole
    sections (measured): shifting every run after the first by 0.05 m, alternately forwards and
    backwards, moves s by -4.5 % on 400 sleepers (-4.9 % on 1100), by 0.1 m -9.6 % (-10.6 %);
    synchronise=True itself moves it by 1e-12 (6e-13).
    """
    from importlib.resources import files

    from railvti.io import MeasuredSection

    plain, synced = [], []
    for name in ("usp", "no_usp"):
        path = files("railvti.data") / f"example_{name}.csv"
        plain.append(rv.read_measurements(path))
        synced.append(rv.read_measurements(path, synchronise=True))
        rep = synced[-1].metadata["synchronisation"]
        assert rep.max_abs_offset < 0.05, (name, rep.max_abs_offset)
        assert synced[-1].n_sleepers == plain[-1].n_sleepers

    def first(secs, n=400):
        return [MeasuredSection(s.name, s.positions[:n], s.deflection[:n], s.days, s.geometry[:, :n]) for s in secs]

    a = fl.calibrate(first(plain), "synchronised")
    b = fl.calibrate(first(synced), "synchronised")
    assert abs(b.s / a.s - 1) < 0.01, (a.s, b.s)


def test_the_report_has_a_synchronisation_part(tmp_path):
    """A study whose sections carry a SynchronisationReport (as read_measurements(..., synchronise=True)
    leaves it) gets the report's Synchronisation part: the table and the figure of the offsets."""
    import dataclasses

    from test_report import _section
    from railvti.config import builtin_config
    from railvti.report import write_report
    from railvti.runner import run_study

    # the built-in study (the paper's) on one short section, without the rail and vehicle
    # variants: their 4 runs and 4 figures were half of the test's time and are not in the
    # Synchronisation part (the study draws the other figures, the report below the new one)
    sections = [_section("usp", 21.4e6, 0.05, 1)]
    changes = {"settlement": {"s": 4e-9}, "run": {"subsection_length_m": 30.0},
               "variants": {"rails": [], "vehicles": []}, "output": {"folder": str(tmp_path), "report": False}}
    result = run_study(builtin_config(changes=changes, sections=sections))
    recs, truth = _runs(0.6, seed=8, n=2, jumps=False, length=300.0)
    _, rep = rv.synchronise(recs)
    synced = [dataclasses.replace(sec, metadata={**sec.metadata, "synchronisation": rep}) for sec in result.sections]
    text = write_report(tmp_path, dataclasses.replace(result, sections=synced)).read_text(encoding="utf-8")
    assert 'id="synchronisation"' in text and "Synchronisation of the runs" in text
    assert "offset [m]" in text and "run-to-run difference rms [mm]" in text
    assert f"{rep.to_dataframe().loc[1, 'offset_start_m']:.4g}"[:4] in text
    assert (tmp_path / "fig_synchronisation.png").is_file()
    plain = write_report(tmp_path / "plain", result).read_text(encoding="utf-8")
    assert 'id="synchronisation"' not in plain


def test_config_measurement_synchronise(tmp_path):
    """[measurement] synchronise = true reads a table section's geometry files synchronised; a value
    that is not true or false is refused naming the key."""
    from railvti.config import ConfigError, loads

    rng = np.random.default_rng(9)
    x = np.arange(0.0, 300.0 + 1e-9, 0.6)
    prof = _profile(300.0, rng)
    geo = np.array([prof(x) + rng.normal(0, 5e-5, x.size) for _ in range(2)])
    sec = rv.MeasuredSection("s", x, np.full(x.size, 1e-3), [0.0, 30.0], geo - geo.mean(axis=1, keepdims=True))
    main, files, _ = _write_runs(tmp_path, sec, rng)
    geometry = ", ".join(f'"{d:g}" = "{f.name}"' for d, f in files.items())
    text = (f'[study]\nname = "t"\n[traffic]\nmgt_per_day = 0.07\n[[section]]\nname = "s"\nfile = "{main.name}"\n'
            f'geometry_files = {{ {geometry} }}\n[settlement]\ns = 4e-9\n')
    plain = loads(text, tmp_path, "study.toml")
    assert plain.sections[0].synchronise is False
    cfg = loads(text + "[measurement]\nsynchronise = true\n", tmp_path, "study.toml")
    got = cfg.read_sections()[0]
    assert got.metadata["synchronisation"].n_runs == 2
    assert loads(cfg.to_toml(), tmp_path, "back.toml").sections[0].synchronise is True
    with pytest.raises(ConfigError, match=r"measurement.synchronise = 1: must be true"):
        loads(text + "[measurement]\nsynchronise = 1\n", tmp_path, "study.toml")


def test_a_run_over_part_of_the_reference_is_aligned_where_it_is():
    """A run that covers 400 m of a 1 km reference is aligned there (not refused for the windows it
    does not reach) and is NaN elsewhere."""
    recs, truth = _runs(0.25, seed=6, n=1, jumps=False)
    part = (recs[1].position >= 300.0) & (recs[1].position <= 700.0)
    run = rv.Recording(position=recs[1].position[part], level=recs[1].level[part], name="part")
    aligned, rep = rv.synchronise([recs[0], run])
    x = rep.positions
    cov = rep.covered[1]
    assert 0.35 < cov.mean() < 0.45 and np.isnan(aligned[1].level[~cov]).all()
    o = truth[1][0]
    assert np.max(np.abs(rep.offset(1, x[cov]) - o(x[cov]))) < 0.025
    assert rep.windows[1] < 0.6 * (1000 / rep.window * 4)
