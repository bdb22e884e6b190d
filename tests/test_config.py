"""Study config (railvti.config): example round trip, SI conversion, every bad field, did-you-mean."""
import math
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import railvti as rv
from railvti.config import (ConfigError, EXAMPLE_TOML, builtin_config, contact_period, from_dict, load_config,
                            loads, write_example)
from railvti.runner import run_output_days


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    d = tmp_path_factory.mktemp("example")
    files = write_example(d / "study.toml")
    return d, files


def _text(example):
    return (example[0] / "study.toml").read_text()


def _err(example, old, new, *parts):
    text = _text(example)
    assert old in text, old
    with pytest.raises(ConfigError) as e:
        loads(text.replace(old, new), example[0], "study.toml")
    msg = str(e.value)
    assert "\n\n" not in msg  # one paragraph
    for p in parts:
        assert p in msg, msg
    return e.value


# --------------------------------------------------------------------------- valid configs
def test_example_is_written_with_its_data_and_round_trips(example):
    d, files = example
    assert [f.name for f in files] == ["study.toml", "example_usp.csv", "example_no_usp.csv",
                                       "example_rail_irregularity_usp.csv", "example_rail_irregularity_no_usp.csv"]
    cfg = load_config(d / "study.toml")
    # the one warning: the example's forecast uses the shipped, unverified EN 13848-5 limits
    assert len(cfg.warnings) == 1 and "EN 13848-5" in cfg.warnings[0] and "not verified" in cfg.warnings[0]
    assert cfg.forecast is not None and cfg.forecast.years == 10 and cfg.maintenance is not None
    assert [s.name for s in cfg.sections] == ["usp", "no_usp"]
    assert cfg.settlement.calibrate and cfg.settlement.method == "synchronised"
    # the full config as TOML and back gives the same study
    text = cfg.to_toml()
    again = loads(text, d)
    assert again == cfg and again.values == cfg.values
    assert loads(again.to_toml(), d).to_toml() == text
    assert "[output]" not in cfg.to_toml(output=False)
    # the example data are the bundled sections, readable in the user format
    secs = cfg.read_sections()
    from railvti.studies import load_sections
    bundled = {s.name: s for s in load_sections()}
    for s in secs:
        np.testing.assert_array_equal(s.geometry, bundled[s.name].geometry)
    # and their rail irregularity is the bundled one, the recordings' band D1
    from railvti.data.synthetic import load_example_rail_irregularity
    for s, irr in zip(secs, cfg.rail_irregularities(secs)):
        ref = load_example_rail_irregularity(s.name)
        np.testing.assert_array_equal(irr.position, ref.position)
        np.testing.assert_array_equal(irr.elevation, ref.elevation)
    assert cfg.supports == "linear" and cfg.geometry_band == (3.0, 25.0)
    labels = [v.label for v in cfg.all_variants()]
    assert labels == ["base", "rail-rail_A", "rail-rail_B", "vehicle-vehicle_A", "vehicle-vehicle_B"]


def test_init_config_refuses_to_overwrite(example):
    with pytest.raises(FileExistsError):
        write_example(example[0] / "study.toml")


def test_defaults_and_si_conversion(tmp_path):
    (tmp_path / "a.csv").write_text("position_m,deflection_mm,geometry_mm\n0,1,0\n0.6,1,0\n")
    with pytest.raises(ConfigError, match=r"no traffic given: .*\[traffic\].*\[\[traffic\]\]"):
        loads('[[section]]\nfile = "a.csv"\n', tmp_path)
    cfg = loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "a.csv"\n', tmp_path)
    assert cfg.sections[0].name == "a"
    assert cfg.run.speed == pytest.approx(100 / 3.6) and cfg.run.dt == 1e-4
    assert cfg.run.max_increment == pytest.approx(5e-5) and cfg.run.updates == "days" and cfg.run.days is None
    assert cfg.measurement_load == pytest.approx(103e3) and cfg.smoothing == 3.0
    assert cfg.support_damping == pytest.approx(5e4)
    assert cfg.rail == rv.Rail.uic60() and cfg.vehicle == rv.Vehicle.locomotive()
    assert cfg.traffic == rv.Traffic.from_mgt(0.07, 21.0)
    assert cfg.output.folder == tmp_path / "railvti-output"
    cfg = loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "a.csv"\n[run]\nspeed_kmh = 72\nmax_increment_mm = 0.02\ndays = [30, 60]\n'
                'updates = 5\n[measurement]\nload_kN = 100\nsmoothing_m = false\n[track]\n'
                'support_damping_kNs_per_m = 40\n[rail]\npreset = "rail_b"\nI_m4 = 4e-5\n'
                '[vehicle]\npreset = "vehicle_a"\nwheel_mass_kg = 800\n'
                '[settlement]\nlaw = "hettler"\nr = 1e-4\n', tmp_path)
    assert cfg.run.speed == pytest.approx(20.0) and cfg.run.max_increment == pytest.approx(2e-5)
    assert cfg.run.days == (30.0, 60.0) and cfg.run.updates == 5.0
    np.testing.assert_array_equal(run_output_days(cfg.run.days, [0, 21]), [0, 30, 60])
    assert cfg.measurement_load == pytest.approx(1e5) and cfg.smoothing is None
    assert cfg.support_damping == pytest.approx(4e4)
    assert cfg.rail.I == 4e-5 and cfg.rail.A == rv.Rail.rail_b().A and cfg.rail.name == "rail B (modified)"
    assert cfg.vehicle.wheel_mass == 800 and cfg.vehicle.bogie_mass == rv.Vehicle.vehicle_a().bogie_mass
    law = cfg.settlement.build()
    assert isinstance(law, rv.Hettler) and law.r == 1e-4 and law.C == 0.43
    assert loads(cfg.to_toml(), tmp_path) == cfg


def test_settlement_laws_build(tmp_path):
    (tmp_path / "a.csv").write_text("")
    base = '[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "a.csv"\n[settlement]\n'
    assert isinstance(loads(base + 's = 4e-9\n', tmp_path).settlement.build(), rv.LinearHettler)
    v = loads(base + 'law = "varandas2014"\ngamma = 10\n', tmp_path).settlement.build()
    assert isinstance(v, rv.Varandas2014) and v.N0 == 1e6
    s = loads(base + 'law = "sato"\ngamma = 0.5\nalpha = 1e-4\nbeta = 1e-6\n', tmp_path).settlement.build()
    assert isinstance(s, rv.Sato)
    cal = loads(base + 's = "calibrate"\nmethod = "sigma"\n', tmp_path).settlement
    assert cal.calibrate and cal.method == "sigma"
    assert cal.build(3e-9).s == 3e-9


def test_output_days_from_a_horizon():
    np.testing.assert_array_equal(run_output_days(100.0, [5, 26, 60, 200]), [0, 21, 55, 100])
    np.testing.assert_array_equal(run_output_days(None, [5, 26, 60]), [0, 21, 55])
    np.testing.assert_array_equal(run_output_days((21.0, 55.0), [5, 26, 60]), [0, 21, 55])


def test_dt_too_large_for_the_contact_dynamics_warns_with_the_reason(example):
    period, k_h = contact_period(rv.Vehicle.locomotive())
    assert 4e-3 < period < 8e-3 and 1e9 < k_h < 2e9
    cfg = loads(_text(example).replace("dt_s = 1.0e-4", "dt_s = 1e-3"), example[0])
    (w,) = [w for w in cfg.warnings if "EN 13848-5" not in w]  # (and the example forecast's limits)
    for part in ("run.dt_s = 0.001 s", "Hertz", "period", "k_H = 1.5 P0^(1/3)/G", "dt <="):
        assert part in w


# --------------------------------------------------------------------------- bad fields
BAD = [
    # (old, new, parts of the message)
    ("speed_kmh = 100.0", "speed_kmh = 3", ["run.speed_kmh = 3.0 km/h", "m/s"]),
    ("speed_kmh = 100.0", "speed_kmh = 27.8e-1", ["run.speed_kmh = 2.78", "m/s"]),
    ("speed_kmh = 100.0", "speed_kmh = 0", ["run.speed_kmh = 0.0 km/h", "allowed 5 to 500 km/h"]),
    ("speed_kmh = 100.0", "speed_kmh = -50", ["run.speed_kmh = -50.0", "allowed 5 to 500 km/h"]),
    ("speed_kmh = 100.0", "speed_kmh = 900", ["run.speed_kmh = 900.0", "500"]),
    ("speed_kmh = 100.0", "speed_kmh = nan", ["run.speed_kmh = nan"]),
    ("speed_kmh = 100.0", 'speed_kmh = "fast"', ["run.speed_kmh = 'fast'", "km/h"]),
    ("dt_s = 1.0e-4", "dt_s = 0.5", ["run.dt_s = 0.5 s", "outside the allowed range", "0.01"]),
    ("dt_s = 1.0e-4", "dt_s = 0", ["run.dt_s = 0.0 s"]),
    ('days = "measurements"', "days = -5", ["run.days = -5.0 days", "> 0"]),
    ('days = "measurements"', "days = [0, 100, 50]", ["run.days[2] = 50.0", "increasing"]),
    ('days = "measurements"', 'days = "forever"', ["run.days = 'forever'"]),
    ('updates = "days"', 'updates = "daily"', ["run.updates = 'daily'", "did you mean 'days'"]),
    ('updates = "days"', "updates = 0", ["run.updates = 0.0 days"]),
    ("max_increment_mm = 0.05", "max_increment_mm = 50", ["run.max_increment_mm = 50.0 mm", "above 1 mm"]),
    ("mgt_per_day = 0.07", "mgt_per_day = 0", ["traffic.mgt_per_day = 0.0 MGT/day"]),
    ("mgt_per_day = 0.07", "mgt_per_day = inf", ["traffic.mgt_per_day = inf"]),
    ("axle_load_t = 21.0", "axle_load_t = 21000", ["traffic.axle_load_t = 21000.0 t", "above 50 t", "in kg?"]),
    ("load_kN = 103.0", "load_kN = 103000", ["measurement.load_kN = 103000.0 kN", "300 kN"]),
    ("smoothing_m = 3.0", "smoothing_m = -3", ["measurement.smoothing_m = -3.0 m"]),
    ("support_damping_kNs_per_m = 50.0", "support_damping_kNs_per_m = -1", ["track.support_damping_kNs_per_m = -1.0"]),
    ('preset = "UIC60"', 'preset = "UIC 6O"', ["rail.preset = 'UIC 6O'", "'UIC60', 'rail_a', 'rail_b'"]),
    ('preset = "UIC60"', 'preset = "UIC60"\nE_Pa = 0', ["rail.E_Pa = 0.0 Pa"]),
    ('preset = "UIC60"', 'preset = "UIC60"\nI_m4 = -3e-5', ["rail.I_m4 = -3e-05 m^4"]),
    ('preset = "locomotive"', 'preset = "locomotive"\nprimary_stiffness_N_per_m = 0',
     ["vehicle.primary_stiffness_N_per_m = 0.0 N/m"]),
    ('preset = "locomotive"', 'preset = "locomotive"\nwheel_mass_kg = 1.264', ["vehicle.wheel_mass_kg = 1.264 kg"]),
    ('preset = "locomotive"', 'preset = "tram"', ["vehicle.preset = 'tram'", "'locomotive'"]),
    ('law = "linear_hettler"', 'law = "linear-hetler"', ["settlement.law = 'linear-hetler'",
                                                          "did you mean 'linear_hettler'"]),
    ('s = "calibrate"', "s = 4", ["settlement.s = 4.0 mm per pass per kN^alpha", "1e-06"]),
    ('s = "calibrate"', "s = -4e-9", ["settlement.s = -4e-09"]),
    ('s = "calibrate"', 's = "fit"', ["settlement.s = 'fit'", "'calibrate'"]),
    ('method = "synchronised"', 'method = "least squares"', ["settlement.method = 'least squares'"]),
    ("alpha = 1.6", "alpha = 0", ["settlement.alpha = 0.0"]),
    ('law = "linear_hettler"', 'law = "hettler"', ["settlement.s: not a parameter of law 'hettler'",
                                                    "settlement.r is required"]),
    ('rails = ["rail_a", "UIC60", "rail_b"]', 'rails = ["rail_a", "rail_c"]', ["variants.rails[1].preset = 'rail_c'"]),
    ('rails = ["rail_a", "UIC60", "rail_b"]', 'rails = "rail_a"', ["variants.rails = 'rail_a'", "list"]),
    ('rails = ["rail_a", "UIC60", "rail_b"]', 'rails = ["rail_a", "rail_a"]', ["used twice"]),
    ('file = "example_usp.csv"', 'file = "missing.csv"', ["section[0].file = 'missing.csv'", "not found"]),
    ('file = "example_usp.csv"', 'file = "example_usp.csv"\nspacing_m = 60',
     ["section[0].spacing_m = 60.0 m", "1.5 m"]),
    ('name = "no_usp"', 'name = "usp"', ["section[1].name = 'usp'", "unique"]),
    ("figures = true", 'figures = "yes"', ["output.figures = 'yes'", "true or false"]),
]


@pytest.mark.parametrize("old, new, parts", BAD, ids=[b[1].split("\n")[-1][:40] for b in BAD])
def test_bad_fields_are_refused_naming_field_value_and_range(example, old, new, parts):
    _err(example, old, new, *parts)


@pytest.mark.parametrize("old, new, parts", [
    ("speed_kmh = 100.0", "sped_kmh = 100.0", ["run.sped_kmh: unknown key", "did you mean 'speed_kmh'"]),
    ("[traffic]", "[trafic]", ["trafic: unknown table", "did you mean 'traffic'"]),
    ("dt_s = 1.0e-4", "dt = 1.0e-4", ["run.dt: unknown key", "did you mean 'dt_s'"]),
    ("alpha = 1.6", "alpa = 1.6", ["settlement.alpa", "did you mean 'alpha'"]),
    ("load_kN = 103.0", "load_kn = 103.0", ["measurement.load_kn", "did you mean 'load_kN'"]),
    ('file = "example_usp.csv"', 'flie = "example_usp.csv"', ["section[0].flie", "did you mean 'file'",
                                                               "section[0].file is required"]),
    ("[[section]]", "[[sections]]", ["did you mean"]),
])
def test_unknown_keys_get_did_you_mean(example, old, new, parts):
    _err(example, old, new, *parts)


def test_all_problems_are_reported_at_once(example):
    text = _text(example).replace("speed_kmh = 100.0", "speed_kmh = 0")
    text = text.replace("mgt_per_day = 0.07", "mgt_per_day = -1")
    with pytest.raises(ConfigError) as e:
        loads(text, example[0], "study.toml")
    assert [f for f, _ in e.value.problems] == ["run.speed_kmh", "traffic.mgt_per_day"]
    assert str(e.value).startswith("study.toml: 2 problems: (1) run.speed_kmh")


def test_not_a_config(tmp_path):
    for text, part in (("", "empty"), ("[run\nx=1", "not valid TOML"), ("x = 1\n", "no [[section]]")):
        p = tmp_path / "c.toml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=part.replace("[", r"\[")):
            load_config(p)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nothere.toml")


def test_data_checks_before_any_computation(example, tmp_path):
    # bad measurement files are config errors naming the section and the file
    (tmp_path / "a.csv").write_text("position_m,deflection_mm,geometry_mm\n0,1,0\n0.6,nan,0\n")
    cfg = loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "a.csv"\n', tmp_path, "s.toml")
    with pytest.raises(ConfigError, match=r"section\[0\] \('a'\).*deflection_mm.*line 3.*'nan'"):
        cfg.read_sections()
    rows = "".join(f"{0.6 * i:.1f},1.0,0.1\n" for i in range(10))
    (tmp_path / "b.csv").write_text("position_m,deflection_mm,geometry_mm\n" + rows)
    with pytest.raises(ConfigError, match="10 sleepers; a section needs at least 20"):
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "b.csv"\n', tmp_path).read_sections()
    rows = "".join(f"{0.6 * i:.1f},1.0,0.1\n" for i in range(30))
    (tmp_path / "c.csv").write_text("position_m,deflection_mm,geometry_mm\n" + rows)
    with pytest.raises(ConfigError, match="calibration needs at least 2 runs"):
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "c.csv"\n[run]\ndays = 100\n', tmp_path).read_sections()
    with pytest.raises(ConfigError, match="smoothing_m = 1.0 m: must be longer than twice"):
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "c.csv"\n[run]\ndays = 100\n[settlement]\ns = 4e-9\n'
              '[measurement]\nsmoothing_m = 1.0\n', tmp_path).read_sections()
    assert len(loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "c.csv"\n[run]\ndays = 100\n[settlement]\ns = 4e-9\n',
                     tmp_path).read_sections()) == 1


def test_geometry_files_per_day(tmp_path):
    rows = "".join(f"{0.6 * i:.1f},1.0\n" for i in range(30))
    (tmp_path / "main.csv").write_text("position_m,deflection_mm\n" + rows)
    for day, amp in ((0, 0.5), (21, 0.6)):
        (tmp_path / f"run{day}.csv").write_text("position_m,geometry_mm\n" + "".join(
            f"{0.3 * i:.1f},{amp * np.sin(0.1 * i):.4f}\n" for i in range(59)))
    cfg = loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "main.csv"\ngeometry_files = { "0" = "run0.csv", "21" = "run21.csv" }\n',
                tmp_path)
    (sec,) = cfg.read_sections()
    np.testing.assert_array_equal(sec.days, [0, 21])
    np.testing.assert_allclose(sec.geometry[1], 0.6e-3 * np.sin(0.2 * np.arange(30)), atol=1e-7)
    assert loads(cfg.to_toml(), tmp_path) == cfg
    with pytest.raises(ConfigError, match=r"geometry_files.21 = 'nothere.csv': file not found"):
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "main.csv"\ngeometry_files = { "21" = "nothere.csv" }\n', tmp_path)
    with pytest.raises(ConfigError, match="key 'x' must be a day number"):
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "main.csv"\ngeometry_files = { "x" = "run0.csv" }\n', tmp_path)


def test_config_text_is_valid_toml_with_awkward_values(tmp_path):
    (tmp_path / 'q"uote\\.csv').write_text("")
    cfg = loads('[traffic]\nmgt_per_day = 0.07\n[study]\nname = "a \\"quoted\\" name"\n[[section]]\nfile = \'q"uote\\.csv\'\n'
                'geometry_files = { "0" = \'q"uote\\.csv\' }\n', tmp_path)
    doc = tomllib.loads(cfg.to_toml())
    assert doc["study"]["name"] == 'a "quoted" name' and doc["section"][0]["file"] == 'q"uote\\.csv'
    assert loads(cfg.to_toml(), tmp_path) == cfg


# --------------------------------------------------------------------------- property-based
_keys = st.sampled_from(["section", "run", "rail", "vehicle", "settlement", "traffic", "variants", "output",
                         "measurement", "track", "study", "speed_kmh", "dt_s", "days", "updates", "file", "name",
                         "preset", "s", "law", "rails", "alpha", "spacing_m", "geometry_files", "mgt_per_day",
                         "x", "E_Pa", "wheel_mass_kg", "folder", "figures", "interpolate_gaps",
                         "rail_irregularity", "supports", "spectrum", "level", "welds", "depth_mm", "band_m",
                         "seed", "geometry_band_m"])
_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
                     st.text(max_size=8), st.sampled_from(["UIC60", "calibrate", "auto", "days", "hettler",
                                                           "a.csv", "measurements", "rail_a", "german", "sato",
                                                           "tensionless", "peak", "low"]))
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                         st.dictionaries(_keys, inner, max_size=4)),
                       max_leaves=12)


def _clean(v):
    """TOML has no null."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_clean(x) for x in v if x is not None]
    return v


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.dictionaries(_keys, _values, max_size=6))
def test_random_configs_give_a_config_error_or_a_valid_study(tmp_path, doc):
    (tmp_path / "a.csv").write_text("")
    try:
        cfg = from_dict(_clean(doc), tmp_path, "random.toml")
    except ConfigError as exc:
        assert exc.problems and all(isinstance(m, str) and m for _, m in exc.problems)
        assert str(exc).startswith("random.toml: ")
        return
    assert cfg.sections and cfg.run.speed > 0 and math.isfinite(cfg.run.dt)
    assert loads(cfg.to_toml(), tmp_path) == cfg


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(changes=st.lists(st.tuples(st.sampled_from(["run", "rail", "vehicle", "settlement", "traffic", "variants",
                                                   "measurement", "track", "output", "study"]), _keys, _values),
                        min_size=1, max_size=3))
def test_mutated_example_gives_a_config_error_or_a_valid_study(example, changes):
    doc = tomllib.loads(_text(example))
    for table, key, value in changes:
        doc.setdefault(table, {})[key] = value
    try:
        cfg = from_dict(_clean(doc), example[0], "mutated.toml")
    except ConfigError as exc:
        assert exc.problems and str(exc).startswith("mutated.toml: ")
        return
    assert cfg.run.speed > 0 and cfg.traffic.passes_per_day > 0
    assert loads(cfg.to_toml(), example[0]) == cfg


@settings(max_examples=60, deadline=None)
@given(text=st.text(max_size=200))
def test_random_text_gives_a_config_error(text):
    try:
        loads(text, ".", "t.toml")
    except ConfigError:
        return
    raise AssertionError("a random text made a valid study")  # pragma: no cover


def test_example_text_is_the_documented_one():
    assert "railvti run {config_name}" in EXAMPLE_TOML


def test_forecast_on_a_section_shorter_than_one_subsection_is_a_config_error():
    # the example sections are 660 m long: a 1 km sub-section leaves nothing to judge
    cfg = builtin_config(changes={"forecast": {"years": 2}, "run": {"subsection_length_m": 1000.0}})
    with pytest.raises(ConfigError) as e:
        cfg.read_sections()
    fields = [f for f, _ in e.value.problems]
    assert fields == ["run.subsection_length_m"] * 2, e.value.problems
    assert "shorter than one sub-section" in str(e.value) and "1000 m" in str(e.value)
    builtin_config(changes={"run": {"subsection_length_m": 1000.0}}).read_sections()  # no forecast: fine
