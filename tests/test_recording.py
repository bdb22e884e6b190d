"""Recording-car exports (railvti.recording): reading, gaps, bad input, anti-aliasing, studies."""
import datetime

import numpy as np
import pytest

import railvti as rv
from railvti.io import MeasurementFileError
from railvti.recording import Recording, anti_alias, parse_date, to_sleeper_grid


def _export(tmp_path, header, rows, name="run.csv"):
    p = tmp_path / name
    p.write_text(header + "\n" + "".join(",".join(str(v) for v in r) + "\n" for r in rows))
    return p


def _levels(x):
    """Left and right rail level [mm] at chainage x [m]: a common level and a cross level."""
    common = 0.8 * np.sin(2 * np.pi * x / 17.0)
    cross = 0.5 * np.cos(2 * np.pi * x / 60.0)
    return common, common + cross / 2, common - cross / 2


# --------------------------------------------------------------------------- reading
def test_km_m_descending_two_rails_mean_extra_columns(tmp_path):
    c = np.arange(13002.0, 12899.9, -0.25)  # descending chainage across a km boundary
    common, left, right = _levels(c)
    km = np.floor(c / 1e3)
    rows = [(int(km[i]), f"{c[i] - 1e3 * km[i]:.2f}", f"{left[i]:.5f}", f"{right[i]:.5f}", 80.0, i % 7 == 0,
             "bridge" if i == 10 else "") for i in range(c.size)]
    p = _export(tmp_path, "KM, M ,Left_mm,right_mm,speed_kmh,flag,event", rows)
    rec = rv.read_recording(p, position=("km", "m"), level="mean", rails=("left_mm", "right_mm"), day=21)
    assert isinstance(rec, Recording)
    assert rec.metadata["reversed"] is True
    np.testing.assert_allclose(rec.position, c[::-1], atol=1e-9)  # ascending, in m, across the km change
    np.testing.assert_allclose(rec.level, common[::-1] * 1e-3, atol=1e-8)  # mean of the rails, in m
    assert rec.day == 21.0 and rec.name == "run.csv"
    assert rec.metadata["level_columns"] == ["Left_mm", "right_mm"]
    # the rails found by their names
    found = rv.read_recording(p, position=("km", "m"), level="mean")
    np.testing.assert_array_equal(found.level, rec.level)
    assert found.metadata["level_columns"] == ["Left_mm", "right_mm"]
    # one rail alone
    one = rv.read_recording(p, position=("km", "m"), level="left_mm")
    np.testing.assert_allclose(one.level, left[::-1] * 1e-3, atol=1e-8)
    assert one.day is None


def test_single_chainage_column_in_km_and_ascending(tmp_path):
    x = np.arange(0.0, 50.0, 0.25)
    rows = [(f"{1.5 + xi / 1e3:.6f}", f"{0.3 * np.sin(xi):.5f}") for xi in x]
    p = _export(tmp_path, "chainage_km,geometry_mm", rows)
    rec = rv.read_recording(p, position="chainage_km")
    assert rec.metadata["reversed"] is False
    np.testing.assert_allclose(rec.position, 1500.0 + x, atol=1e-6)
    np.testing.assert_allclose(rec.level, 0.3e-3 * np.sin(x), atol=1e-8)


def test_empty_and_nan_cells_are_gaps(tmp_path):
    x = np.arange(0.0, 30.0, 0.25)
    z = [f"{0.2 * np.sin(xi):.4f}" for xi in x]
    z[10] = ""
    z[11] = "NaN"
    p = _export(tmp_path, "position_m,geometry_mm", list(zip(x, z)))
    rec = rv.read_recording(p)
    assert np.isnan(rec.level[[10, 11]]).all() and np.isfinite(np.delete(rec.level, [10, 11])).all()
    assert rec.metadata["gap_samples"] == 2


def test_dates_become_days_and_ambiguous_dates_are_refused(tmp_path):
    p = _export(tmp_path, "position_m,geometry_mm", [(0, 0.1), (0.25, 0.2), (0.5, 0.1)])
    rec = rv.read_recording(p, date="2017-03-14", reference_date=datetime.date(2017, 1, 10))
    assert rec.day == 63.0 and rec.metadata["date"] == "2017-03-14"
    assert rv.read_recording(p, date="2017-03-14").day is None  # no reference: the caller counts
    with pytest.raises(ValueError, match=r"'03/04/2017' is ambiguous.*'2017-04-03' or '2017-03-04'"):
        rv.read_recording(p, date="03/04/2017", reference_date="2017-01-10")
    with pytest.raises(ValueError, match=r"year-month-day"):
        parse_date("14.3.17")
    with pytest.raises(ValueError, match="not a calendar date"):
        parse_date("2017-02-30")
    with pytest.raises(ValueError, match="give one of them"):
        rv.read_recording(p, day=3, date="2017-01-10")


# --------------------------------------------------------------------------- bad input
def _fails(path, *parts, **kw):
    with pytest.raises(MeasurementFileError) as e:
        rv.read_recording(path, **kw)
    msg = str(e.value)
    assert str(path) in msg
    for part in parts:
        assert part in msg, msg
    return msg


def test_missing_columns_name_file_column_and_what_is_allowed(tmp_path):
    p = _export(tmp_path, "km,m,left_mm,rigth_mm", [(1, 0.0, 0.1, 0.1), (1, 0.25, 0.1, 0.1)])
    _fails(p, "column 'right_mm' is missing", "did you mean 'rigth_mm'", "rails = ('left_mm', 'right_mm')",
           position=("km", "m"), level="mean", rails=("left_mm", "right_mm"))
    _fails(p, "column 'position_m' is missing", "position = 'position_m'")
    q = _export(tmp_path, "pos,left", [(0, 0.1), (0.25, 0.1)], name="nounit.csv")
    _fails(q, "column 'pos'", "must name its unit", "'position_m'", position="pos", level="left")
    _fails(q, "column 'left'", "must name its unit", "'_mm' for millimetres", position=("pos", "pos"), level="left")
    _fails(q, "level = 'mean': no pair of 'left' / 'right' columns", "rails = (left column, right column)",
           position="pos", level="mean")
    two = _export(tmp_path, "position_m,left_mm,right_mm,left_raw_mm,right_raw_mm", [(0, 1, 1, 1, 1), (0.25, 1, 1, 1, 1)],
                  name="two.csv")
    _fails(two, "several pairs ('left_mm', 'right_mm'), ('left_raw_mm', 'right_raw_mm')", "rails = (left column",
           level="mean")
    with pytest.raises(ValueError, match=r"rails = \(left column, right column\)"):
        rv.read_recording(p, position=("km", "m"), level="mean", rails=("left_mm",))
    lr = _export(tmp_path, "position_m,level_l_mm,level_r_mm,lateral_mm", [(0, 1, 3, 9), (0.25, 2, 4, 9)], name="lr.csv")
    np.testing.assert_allclose(rv.read_recording(lr, level="mean").level, [2e-3, 3e-3])


def test_chainage_not_monotone_is_refused_with_its_row(tmp_path):
    rows = [(1, 0.0, 0.1), (1, 0.25, 0.1), (1, 0.5, 0.1), (1, 0.25, 0.1), (1, 0.75, 0.1), (1, 1.0, 0.1)]
    p = _export(tmp_path, "km,m,geometry_mm", rows)
    _fails(p, "column 'km' + 'm', line 5", "1000.25 m turns back from 1000.5 m", "strictly monotone",
           "this run is ascending", position=("km", "m"))
    rows = [(1, 0.0, 0.1), (1, 0.25, 0.1), (1, 0.25, 0.1), (1, 0.5, 0.1)]
    _fails(_export(tmp_path, "km,m,geometry_mm", rows, "dup.csv"), "line 4", "repeats", position=("km", "m"))


def test_implausible_level_and_text_cells_are_refused(tmp_path):
    x = np.arange(0, 5, 0.25)
    p = _export(tmp_path, "position_m,geometry_m", [(xi, 0.2) for xi in x])  # 0.2 m: a unit slip
    _fails(p, "column 'geometry_m'", "not a plausible vertical geometry", level="geometry_m")
    q = _export(tmp_path, "position_m,geometry_mm", [(xi, "x" if i == 3 else 0.2) for i, xi in enumerate(x)], "t.csv")
    _fails(q, "column 'geometry_mm', line 5", "'x' is not a finite number")


def test_recording_validates_its_fields():
    with pytest.raises(ValueError, match=r"Recording.position\[2\] = 0.5 m follows 1.0 m"):
        Recording([0.0, 1.0, 0.5], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="one level per position"):
        Recording([0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match=r"Recording.level\[1\] = inf"):
        Recording([0.0, 1.0], [0.0, np.inf])
    with pytest.raises(ValueError, match="Recording.day = 'x'"):
        Recording([0.0, 1.0], [0.0, 0.0], day="x")


# --------------------------------------------------------------------------- sleeper grid
def test_resampling_suppresses_aliasing_and_keeps_long_waves():
    """A 0.75 m wave sampled every 0.6 m aliases onto 3 m (1/0.6 - 1/0.75 = 1/3 per m), inside
    the D1 band; the anti-aliased grid must not show it, and must keep a 10 m wave."""
    x = np.arange(0.0, 600.0, 0.25)
    long = 1e-3 * np.sin(2 * np.pi * x / 10.0)
    short = 0.5e-3 * np.sin(2 * np.pi * x / 0.75 + 0.3)
    rec = Recording(x, long + short)
    grid, z, gaps = to_sleeper_grid(rec, 0.6)
    assert gaps == [] and np.allclose(np.diff(grid), 0.6)
    inner = slice(40, -40)  # away from the filter's end transients
    err = z - 1e-3 * np.sin(2 * np.pi * grid / 10.0)
    rms = np.sqrt(np.mean(err[inner] ** 2))
    # the filter's (forward-backward) gain at 0.75 m is 2.3e-8, at 10 m 1 - 1.5e-14
    # (scipy.signal.sosfreqz of the filter): the short wave is gone to < 1 % of its 0.35 mm rms
    assert rms < 0.01 * 0.5e-3 / np.sqrt(2)
    plain = np.interp(grid, x, long + short) - 1e-3 * np.sin(2 * np.pi * grid / 10.0)
    # linear interpolation alone keeps the alias: a 3 m wave of more than half the short wave's rms
    assert np.sqrt(np.mean(plain[inner] ** 2)) > 0.5 * 0.5e-3 / np.sqrt(2)
    g = grid[inner]
    basis = np.column_stack([np.sin(2 * np.pi * g / 10.0), np.cos(2 * np.pi * g / 10.0)])
    amp = np.hypot(*np.linalg.lstsq(basis, z[inner], rcond=None)[0])
    assert abs(amp - 1e-3) < 1e-6  # the 10 m wave keeps its amplitude 


def test_grid_gaps_as_read_measurements_treats_them():
    x = np.arange(0.0, 100.0, 0.25)
    z = 1e-3 * np.sin(2 * np.pi * x / 20.0)
    short = z.copy()
    short[200:202] = np.nan  # 0.75 m between recorded samples: bridged
    grid, zg, gaps = to_sleeper_grid(Recording(x, short), 0.6)
    assert gaps == [] and np.isfinite(zg).all()
    long = z.copy()
    long[200:210] = np.nan  # 2.75 m: refused unless interpolate_gaps
    with pytest.raises(ValueError, match=r"gap of 2.75 m.*interpolate_gaps = true"):
        to_sleeper_grid(Recording(x, long, name="r1"), 0.6)
    grid, zg, gaps = to_sleeper_grid(Recording(x, long), 0.6, interpolate_gaps=True)
    assert gaps == [(49.75, 52.5)] and np.isfinite(zg).all()
    far = np.abs(grid - 51.0) > 10
    np.testing.assert_allclose(zg[far][5:-5], 1e-3 * np.sin(2 * np.pi * grid[far][5:-5] / 20.0), atol=2e-6)
    with pytest.raises(ValueError, match="spacing = 0.1 m"):
        to_sleeper_grid(Recording(x, z), 0.1)
    with pytest.raises(ValueError, match="not within the recorded levels"):
        to_sleeper_grid(Recording(x, z), 0.6, start=-1.0)


def test_anti_alias_leaves_coarse_data_alone():
    x = np.arange(0.0, 60.0, 0.6)
    z = 1e-3 * np.sin(x)
    xu, zu = anti_alias(x, z, 0.6)
    np.testing.assert_allclose(xu, x)
    np.testing.assert_allclose(zu, z)


# --------------------------------------------------------------------------- studies of recordings
from railvti.config import ConfigError, load_config, loads, write_example  # noqa: E402
from railvti.data.exports import CHAINAGE_START, EXAMPLE_SECTION, write_recording_exports  # noqa: E402
from railvti.data.synthetic import load_example_data  # noqa: E402

STUDY = """
[traffic]
mgt_per_day = 0.07
[[section]]
name = "line"
spacing_m = 0.6
interpolate_gaps = true
recordings = [
{items}]
[measurement]
position_columns = ["km", "m"]
level_column = "mean"
rail_columns = ["left_mm", "right_mm"]
[track]
assumed_deflection_mm = 0.7
"""


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    d = tmp_path_factory.mktemp("exports")
    return d, write_recording_exports(d, days=(0, 63, 126))


def _study(runs):
    lines = "".join(f'  {{ file = "{r["file"]}", date = "{r["date"]}" }},\n' for r in runs)
    return STUDY.format(items=lines)


def _chainage(run, x):
    """The run's recorded chainage of the true position x along the section (the generator's law)."""
    lam, ph = np.array(run["drift_m"]["wavelength"]), np.array(run["drift_m"]["phase"])
    drift = run["drift_m"]["amplitude"] * np.sin(2 * np.pi * np.asarray(x)[:, None] / lam + ph).sum(axis=1)
    return CHAINAGE_START + x + run["offset_m"] + run["scale"] * x + drift


def _truth(runs, sec):
    """The bundled section's geometry of each run at the section's sleepers (the generator's
    truth): the sleepers' chainage is run 0's, mapped back to the true track position."""
    from scipy.interpolate import CubicSpline

    bundled = load_example_data()[EXAMPLE_SECTION]
    x_true = np.arange(0.0, bundled.positions[-1] + 1e-9, 0.01)
    x = np.interp(sec.positions, _chainage(runs[0], x_true), x_true)
    return x, [CubicSpline(bundled.positions, bundled.geometry_on(r["day"]))(x) for r in runs]


def _unsynchronised(cfg):
    from dataclasses import replace

    sc = cfg.sections[0]
    return replace(sc, recording_columns=tuple({**dict(sc.recording_columns), "synchronise": False}.items())).read()


def test_a_section_of_recordings_is_the_geometry_on_the_sleeper_grid(tmp_path):
    """With an exact odometer, each run read and resampled is the bundled geometry of its day to
    the exports' own noise: the bundled runs' noise is in both and cancels; the exports add
    0.02 mm per rail, 0.014 mm in the mean of two, and short waves (0.08 mm rms, 0.5-1.2 m) that
    the anti-alias filter removes (gain below 0.01 there). Tolerance 0.02 mm: the noise plus the
    filter's 0.5 % loss at 2 m and the spline between sleepers; 0.07 mm if the short waves alias."""
    runs = write_recording_exports(tmp_path, days=(0, 63, 126), max_offset=0.0, max_scale=0.0, drift=0.0)
    cfg = loads(_study(runs), tmp_path, "study.toml")
    assert [day for day, _, _ in cfg.sections[0].recordings] == [0.0, 63.0, 126.0]
    back = loads(cfg.to_toml(), tmp_path, "back.toml")  # the full config reads back to the same sections
    assert back.sections == cfg.sections and back.values["measurement"]["position_columns"] == ["km", "m"]
    assert cfg.sections[0].input_files() == [r["file"] for r in runs]  # what a resumed run checks
    sec = _unsynchronised(cfg)
    np.testing.assert_array_equal(sec.days, [0.0, 63.0, 126.0])
    assert sec.deflection is None and sec.metadata["synchronised"] is False
    assert len(sec.metadata["gaps"]) == 1  # the 2 m gap of the third run, bridged
    np.testing.assert_allclose(np.diff(sec.positions), 0.6, atol=1e-9)
    assert sec.positions[0] - CHAINAGE_START < 0.25 and sec.positions.size == 1099  # 659.4 m
    x, truth = _truth(runs, sec)
    for k in range(3):
        err = sec.geometry[k] - truth[k]
        assert np.std(err) < 0.02e-3, (k, np.std(err))


def test_a_study_synchronises_recordings_with_odometer_errors(exports):
    """Offsets up to 4 m, scales up to 3e-4 and a drift of 2 x 0.1 m: synchronised, each run is
    the bundled geometry to the noise above plus what the residual offset error e makes of the
    slope (0.47 mm/m rms on these days): 0.025 m (a tenth of the 0.25 m samples, the accuracy
    asked of the synchronisation) gives 0.012 mm, 0.018 mm with the noise, so the tolerance is
    0.03 mm (0.1 m of offset error would give 0.05 mm); unsynchronised, the
    offsets of metres leave the run-to-run change uncorrelated with the true change."""
    d, runs = exports
    cfg = loads(_study(runs), d, "study.toml")
    sec = cfg.read_sections()[0]
    assert sec.metadata["synchronised"] is True
    x, truth = _truth(runs, sec)
    report = sec.metadata["synchronisation"]
    for k, run in enumerate(runs):
        true_offset = _chainage(run, x) - sec.positions
        found = report.offset(k, sec.positions)
        assert np.max(np.abs(found - true_offset)) < 0.5, k  # the metres of odometer error are found
        assert np.std(sec.geometry[k] - truth[k]) < 0.03e-3, (k, np.std(sec.geometry[k] - truth[k]))
    change = sec.geometry[2] - sec.geometry[0]
    assert np.corrcoef(change, truth[2] - truth[0])[0, 1] > 0.8
    raw = _unsynchronised(cfg)
    xr = np.interp(raw.positions, sec.positions, x, left=np.nan, right=np.nan)
    ok = np.isfinite(xr)
    from scipy.interpolate import CubicSpline

    bundled = load_example_data()[EXAMPLE_SECTION]
    # run 1 is 3.9 m off run 0 (run 2 only 0.03-0.4 m: nearly aligned by chance)
    assert abs(runs[1]["offset_m"] - runs[0]["offset_m"]) > 3.0
    true_change = CubicSpline(bundled.positions, bundled.geometry_on(63) - bundled.geometry_on(0))(xr[ok])
    assert abs(np.corrcoef((raw.geometry[1] - raw.geometry[0])[ok], true_change)[0, 1]) < 0.3


def _config_error(text, d, *parts):
    with pytest.raises(ConfigError) as e:
        cfg = loads(text, d, "study.toml")
        cfg.read_sections()
    msg = str(e.value)
    for p in parts:
        assert p in msg, msg
    return msg


def test_config_of_recordings_refuses_bad_input(exports):
    d, runs = exports
    text = _study(runs)
    f0, f1 = str(runs[0]["file"]), str(runs[1]["file"])
    _config_error(text.replace('date = "2017-03-14"', 'date = "03/04/2017"'), d,
                  "section[0].recordings[1].date = '03/04/2017' is ambiguous", "year-month-day")
    _config_error(text.replace('date = "2017-03-14"', 'day = 63'), d, "give every run a date, or every run a day")
    _config_error(text.replace('date = "2017-03-14"', 'date = "2017-01-10"'), d, "day 0 is also the day of")
    _config_error(text.replace("spacing_m = 0.6\n", ""), d, "section[0].spacing_m is required")
    _config_error(text.replace('rail_columns = ["left_mm", "right_mm"]\n', 'rail_columns = ["left_mm"]\n'), d,
                  "measurement.rail_columns = ['left_mm']: give the left and the right rail's level columns")
    _config_error(text.replace('level_column = "mean"', 'level_column = "left_mm"'), d,
                  'is used with measurement.level_column = "mean" only')
    _config_error(text.replace('position_columns = ["km", "m"]', 'position_columns = ["km"]'), d,
                  "measurement.position_columns = ['km']", '["km", "m"]')
    _config_error(text.replace(f'file = "{f1}"', 'file = "nothere.csv"'), d,
                  "section[0].recordings[1].file = 'nothere.csv': file not found")
    _config_error(text.replace(f'file = "{f0}",', f'file = "{f0}", speed = 3,'), d,
                  "section[0].recordings[0].speed: unknown key")
    _config_error(text.replace('level_column = "mean"', 'level_column = "mean"\nlevel_colum = 3'), d,
                  "measurement.level_colum: unknown key; did you mean 'level_column'?")
    # a column missing in the exports: the file, the column and what was asked for
    _config_error(text.replace('"right_mm"]', '"rigth_mm"]'), d, runs[0]["file"].name, "column 'rigth_mm' is missing",
                  "did you mean 'right_mm'")
    # no deflection and no assumed stiffness
    _config_error(text.replace("assumed_deflection_mm = 0.7", ""), d, "assumed_stiffness_kN_per_mm")


def test_runs_that_do_not_overlap_are_refused(exports, tmp_path):
    d, runs = exports
    far = tmp_path / "far.csv"
    lines = runs[1]["file"].read_text().splitlines()
    # the same run 2 km further on: no common stretch with the first run
    far.write_text("\n".join([lines[0]] + [f"{int(r.split(',')[0]) + 2}," + r.split(",", 1)[1] for r in lines[1:]])
                   + "\n")
    moved = [runs[0], dict(runs[1], file=far)]
    cfg = loads(_study(moved), d, "study.toml")
    with pytest.raises(MeasurementFileError, match="the runs do not overlap.*give runs of the same stretch"):
        _unsynchronised(cfg)
    with pytest.raises(ConfigError, match="far.csv"):  # synchronised: refused by the alignment, naming the run
        cfg.read_sections()


def test_init_config_writes_the_recording_example(tmp_path, capsys):
    from railvti.cli import main

    assert main(["init-config", str(tmp_path / "study.toml"), "--example", "recording"]) == 0
    assert "recording_2017-01-10.csv" in capsys.readouterr().out
    cfg = load_config(tmp_path / "study.toml")
    sc = cfg.sections[0]
    assert len(sc.recordings) == 10 and dict(sc.recording_columns)["position"] == ("km", "m")
    head = sc.recording_files()[0].read_text().splitlines()[:3]
    assert head[0] == "km,m,left_mm,right_mm,speed_kmh,flag,event"
    assert float(head[1].split(",")[1]) > float(head[2].split(",")[1])  # descending chainage
    assert main(["init-config", str(tmp_path / "study.toml"), "--example", "recording"]) == 2  # exists
    with pytest.raises(ValueError, match="the examples are 'paper', 'recording'"):
        write_example(tmp_path / "x.toml", example="field")


@pytest.mark.slow
def test_the_recording_example_runs_end_to_end(tmp_path):
    import json

    from railvti.cli import main

    assert main(["init-config", str(tmp_path / "study.toml"), "--example", "recording", "-q"]) == 0
    assert main(["run", str(tmp_path / "study.toml"), "-q"]) == 0
    out = tmp_path / "railvti-output"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["errors"] == []
    assert (out / "report.html").exists()
    assert "assumed" in (out / "report.html").read_text().lower()
