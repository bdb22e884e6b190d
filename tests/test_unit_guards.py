"""Unit-slip guards: a value whose magnitude betrays another unit is refused or warned about, in
the Python API and in the study config alike (one table, railvti._plausible), and the readers and
messages of issue 21 (delimiters, long lines, one statement of each range, a clear TypeError)."""
import dataclasses
import subprocess
import sys
import tomllib
import warnings

import numpy as np
import pytest

import railvti as rv
from railvti._plausible import RANGES, PlausibilityWarning, judge
from railvti.config import EXAMPLE_TOML, ConfigError, builtin_config, from_dict, loads


def _track(n=40, **kw):
    return rv.Track(stiffness=np.full(n, 40e6), **kw)


def _refused_or_warned(call, *parts):
    """``call()`` raises a ValueError or warns a PlausibilityWarning; the message holds ``parts``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            call()
        except ValueError as exc:
            msg = str(exc)
        else:
            plaus = [w for w in caught if issubclass(w.category, PlausibilityWarning)]
            assert plaus, "accepted silently"
            msg = str(plaus[0].message)
    for p in parts:
        assert p in msg, msg
    return msg


# --------------------------------------------------------------------------- the issue's cases
def test_api_speed_in_kmh_is_refused_with_the_probable_mistake():
    msg = _refused_or_warned(lambda: rv.TrafficClass(rv.Vehicle.locomotive(), 1000.0, trains_per_day=10),
                             "TrafficClass.speed = 1000.0 m/s", "above 150 m/s (540 km/h)", "was it given in km/h?")
    assert msg.count("150") == 1
    with pytest.raises(ValueError, match=r"speed = 1000.0 m/s: above 150 m/s \(540 km/h\).*km/h\?"):
        rv.simulate_pass(_track(), rv.Vehicle.locomotive(), speed=1000.0, dt=1e-4)


def test_limits_in_metres_or_far_too_small_are_refused():
    with pytest.raises(ValueError, match=r"alert_sigma = 1.0 m: above 0.06 m \(60 mm\).*was it given in mm\?"):
        rv.QualityLimits(alert_sigma=1.0, intervention_sigma=2.0)
    with pytest.raises(ValueError, match=r"alert_sigma = 1e-06 m: below 1e-5 m \(0.01 mm\).*SI units \(m\)"):
        rv.QualityLimits(alert_sigma=1e-6)
    # 0.01-0.05 mm: below any published limit, warned about
    with pytest.warns(PlausibilityWarning, match=r"intervention_peak = 3e-05 m: below 5e-5 m \(0.05 mm\)"):
        rv.QualityLimits(intervention_peak=3e-5)
    rv.QualityLimits(alert_sigma=1.5e-3, intervention_sigma=2e-3, immediate_action_peak=28e-3)  # plausible


def test_post_tamping_offset_above_5_mm_is_refused():
    with pytest.raises(ValueError, match=r"offset = 0.2 m: above 0.005 m \(5 mm\).*was it given in mm\?"):
        rv.PostTamping(0.5, offset=0.2)
    assert rv.PostTamping(0.5, offset=0.0).offset == 0.0 and rv.PostTamping(0.5, offset=1e-3).offset == 1e-3


def _builtin(changes):
    return builtin_config(changes=changes)


def test_config_unit_slips_of_the_issue_are_refused(tmp_path):
    cases = [
        ({"rail_irregularity": {"spectrum": "german", "rms_mm": 0.0001}},
         "rail_irregularity.rms_mm = 0.0001 mm: below 0.001 mm"),
        ({"rail_irregularity": {"spectrum": "german", "welds": {"spacing_m": 60.0, "depth_mm": 0.0002,
                                                                "length_m": 1.0}}},
         "rail_irregularity.welds.depth_mm = 0.0002 mm: below 0.001 mm"),
        ({"forecast": {"years": 10, "alert_sigma_mm": 0.0012, "intervention_sigma_mm": 0.0018}},
         "forecast.alert_sigma_mm = 0.0012 mm: below 0.01 mm"),
    ]
    for changes, part in cases:
        with pytest.raises(ConfigError) as e:
            _builtin(changes)
        assert part in str(e.value) and "was it given in m?" in str(e.value), str(e.value)


def test_rail_irregularity_file_in_metres_is_refused(tmp_path):
    x = np.arange(-40.0, 700.0, 0.01)
    eta_m = 0.1e-3 * np.sin(2 * np.pi * x / 0.7)  # metres written in the mm column
    eta_m[5] = 0.1e-3
    f = tmp_path / "irr.csv"
    f.write_text("position_m,rail_irregularity_mm\n" + "".join(f"{a:.2f},{b:.9f}\n" for a, b in zip(x, eta_m)))
    with pytest.raises(ValueError, match=r"'rail_irregularity_mm' holds millimetres.*largest value is 0.0001 mm: "
                                         r"below 0.001 mm.*in m\?"):
        rv.RailIrregularity.from_file(f)
    from railvti.config import loads
    (tmp_path / "a.csv").write_text("position_m,deflection_mm,geometry_mm\n" + "".join(
        f"{0.6 * i:.1f},1.0,{0.1 * np.sin(i):.4f}\n" for i in range(30)))
    cfg = loads('[[section]]\nfile = "a.csv"\n[traffic]\nmgt_per_day = 0.07\n[rail_irregularity]\nfile = "irr.csv"\n'
                '[settlement]\ns = 4e-9\n[run]\ndays = 100\n', tmp_path)
    with pytest.raises(ValueError, match=r"rail_irregularity_mm.*largest value is 0.0001 mm"):
        cfg.rail_irregularities(cfg.read_sections())
    # the same profile in mm is read
    f.write_text("position_m,rail_irregularity_mm\n" + "".join(f"{a:.2f},{b * 1e3:.6f}\n" for a, b in zip(x, eta_m)))
    assert rv.RailIrregularity.from_file(f).rms == pytest.approx(0.1e-3 / np.sqrt(2), rel=1e-3)


def test_a_study_without_traffic_is_an_error_naming_both_tables():
    doc = tomllib.loads(EXAMPLE_TOML.format(config_name="s", usp="a.csv", no_usp="b.csv", usp_irr="c", no_usp_irr="d"))
    del doc["traffic"]
    with pytest.raises(ConfigError) as e:
        from_dict(doc)
    assert "traffic" in [f for f, _ in e.value.problems]
    assert "[traffic]" in str(e.value) and "[[traffic]]" in str(e.value)
    # the built-in study keeps its documented traffic: 0.07 MGT/day of 21 t axles
    cfg = builtin_config()
    assert cfg.traffic == rv.Traffic.from_mgt(0.07, 21.0) and cfg.warnings == ()


# --------------------------------------------------------------------------- messages
def test_the_allowed_speed_range_is_stated_one_way():
    from railvti.config import loads
    base = '[[section]]\nfile = "a.csv"\n[traffic]\nmgt_per_day = 0.07\n[run]\nspeed_kmh = {}\n'
    for v in ("0", "-5", "3", "900", '"fast"', "nan"):
        with pytest.raises(ConfigError) as e:
            loads(base.format(v))
        msg = [m for f, m in e.value.problems if f == "run.speed_kmh"][0]
        assert "allowed 5 to 500 km/h" in msg and "<= 500" not in msg, msg
    with pytest.raises(ConfigError) as e:
        loads('[[section]]\nfile = "a.csv"\n[[traffic]]\nvehicle = "coach"\ntrains_per_day = 4\n')
    msg = [m for f, m in e.value.problems if f == "traffic[0].speed_kmh"][0]
    assert "allowed 5 to 500 km/h" in msg, msg


def test_residual_required_reads_clearly():
    with pytest.raises(ConfigError) as e:
        loads('[traffic]\nmgt_per_day = 0.07\n[[section]]\nfile = "a.csv"\n[forecast]\nyears = 5\n[maintenance]\n')
    msg = str(e.value)
    assert "maintenance.residual is required (a number > 0 and <= 1)" in msg and "(1," not in msg, msg


def test_tab_and_semicolon_files_are_read(tmp_path):
    rows = [(0.6 * i, 1.0 + 0.01 * i, 0.1 * np.sin(i)) for i in range(30)]
    ref = tmp_path / "comma.csv"
    ref.write_text("position_m,deflection_mm,geometry_mm\n" + "".join(f"{a:.1f},{b:.2f},{c:.4f}\n" for a, b, c in rows))
    tab = tmp_path / "tab.csv"
    tab.write_text("position_m\tdeflection_mm\tgeometry_mm\n" + "".join(f"{a:.1f}\t{b:.2f}\t{c:.4f}\n"
                                                                        for a, b, c in rows))
    semi = tmp_path / "semi.txt"  # a European spreadsheet's export: ';' between columns, ',' as decimal point
    semi.write_text("position_m;deflection_mm;geometry_mm\n" + "".join(
        f"{a:.1f};{b:.2f};{c:.4f}\n".replace(".", ",") for a, b, c in rows))
    want = rv.read_measurements(ref)
    for f in (tab, semi):
        got = rv.read_measurements(f)
        np.testing.assert_array_equal(got.positions, want.positions)
        np.testing.assert_array_equal(got.deflection, want.deflection)
        np.testing.assert_array_equal(got.geometry, want.geometry)


def test_a_long_single_line_is_not_echoed_whole(tmp_path):
    f = tmp_path / "one_line.csv"
    f.write_text("position_m deflection_mm " + "x" * 5000)
    with pytest.raises(ValueError) as e:
        rv.read_measurements(f)
    assert len(str(e.value)) < 200 + len(str(f)) + 100, len(str(e.value))
    f.write_text(",".join(f"column_number_{i}" for i in range(400)) + "\n" + ",".join("1" for _ in range(400)))
    with pytest.raises(ValueError) as e:
        rv.read_measurements(f)
    assert "position_m" in str(e.value) and len(str(e.value)) < 200 + len(str(f)) + 100


def test_a_history_that_is_not_a_dataset_is_a_type_error():
    with pytest.raises(TypeError, match="xarray.Dataset.*ndarray"):
        rv.forecast(np.zeros(5), rv.QualityLimits(alert_sigma=1.5e-3))


# --------------------------------------------------------------------------- API
def _public_modules():
    import pkgutil
    return sorted(m.name for m in pkgutil.iter_modules(rv.__path__) if not m.name.startswith("_"))


def test_every_public_submodule_is_an_attribute():
    code = ("import railvti as rv\n"
            f"for name in {_public_modules()!r}:\n"
            "    assert getattr(rv, name).__name__ == 'railvti.' + name, name\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    assert {"lines", "config"} <= set(dir(rv))


def test_no_module_shadows_a_function():
    assert not set(_public_modules()) & set(rv.__all__)
    code = ("import railvti as rv\n"
            f"for name in {_public_modules()!r}:\n"
            "    __import__('railvti.' + name)\n"
            "assert callable(rv.forecast) and callable(rv.intervention_plan) and callable(rv.simulate)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_one_spelling_of_initialise():
    assert "initialise" in rv.__all__ and "initialize" not in rv.__all__ and "initialize" not in dir(rv)
    with pytest.warns(DeprecationWarning, match="use railvti.initialise"):
        rv.initialize(np.full(30, 1e-3), np.zeros(30))


# --------------------------------------------------------------------------- a bad-input matrix of our own
_LOCO = rv.Vehicle.locomotive()
_COACH = rv.Car.coach()

API = [
    # (label, call, parts of the message)
    ("rail E in GPa", lambda: rv.Rail(E=210.0), ["Rail.E = 210.0 Pa", "in GPa?"]),
    ("rail I in cm^4", lambda: rv.Rail(I=3055.0), ["Rail.I = 3055.0 m^4", "in cm^4?"]),
    ("rail A in cm^2", lambda: rv.Rail(A=76.86), ["Rail.A", "in cm^2?"]),
    ("rail density in g/cm^3", lambda: rv.Rail(density=7.85), ["Rail.density", "in g/cm^3?"]),
    ("stiffness in kN/mm", lambda: rv.Track(stiffness=np.full(30, 64.7)), ["stiffness (median 64.7 N/m)",
                                                                             "in kN/mm?"]),
    ("stiffness in MN/m, one soft spot", lambda: rv.Track(stiffness=np.r_[np.full(29, 80.0), 5.0]),
     ["stiffness", "kN/mm"]),
    ("spacing in mm", lambda: rv.Track(stiffness=np.full(30, 40e6), spacing=600.0), ["spacing = 600.0 m", "in mm?"]),
    ("heights in mm", lambda: rv.Track(stiffness=np.full(30, 40e6), height=np.linspace(-3, 3, 30)),
     ["height (largest magnitude 3 m)", "in mm?"]),
    ("support damping in N s/mm", lambda: rv.Track(stiffness=np.full(30, 40e6), damping=5e10), ["damping"]),
    ("support damping in kN s/m", lambda: rv.Track(stiffness=np.full(30, 40e6), damping=50.0),
     ["damping (largest value 50 N s/m)", "in kN s/m?"]),
    ("wheel mass in t", lambda: dataclasses.replace(_LOCO, wheel_mass=1.264), ["Vehicle.wheel_mass = 1.264 kg",
                                                                                "in t?"]),
    ("primary stiffness in MN/m", lambda: dataclasses.replace(_LOCO, primary_stiffness=1.1),
     ["Vehicle.primary_stiffness"]),
    ("wheel radius in mm", lambda: dataclasses.replace(_LOCO, wheel_radius=460.0), ["Vehicle.wheel_radius", "in mm?"]),
    ("car length in mm", lambda: dataclasses.replace(_COACH, length=26400.0), ["Car.length = 26400.0 m", "in mm?"]),
    ("train gap in mm", lambda: rv.Train([_COACH, _COACH], gaps=[3400.0]), ["gaps[0] = 3400.0 m", "in mm?"]),
    ("tonnage in MGT/day", lambda: rv.Traffic(tonnage_per_day=0.07, axle_load=206e3), ["tonnage_per_day = 0.07"]),
    ("axle load in t", lambda: rv.Traffic(tonnage_per_day=7e7, axle_load=21.0), ["axle_load = 21.0 N", "in t?"]),
    ("mgt per year", lambda: rv.Traffic.from_mgt(25.0, 21.0), ["mgt_per_day = 25.0 MGT/day", "MGT/year?"]),
    ("axle load in kg", lambda: rv.Traffic.from_mgt(0.07, 21000.0), ["axle_load_tonnes = 21000.0 t", "in kg?"]),
    ("trains per year", lambda: rv.TrafficClass(_COACH, 40.0, trains_per_day=21900.0),
     ["TrafficClass.trains_per_day = 21900.0", "per year?"]),
    ("class tonnage per year", lambda: rv.TrafficClass(_COACH, 40.0, mgt_per_day=30.0), ["MGT/year?"]),
    ("class axle load in kN", lambda: rv.TrafficClass(_COACH, 40.0, mgt_per_day=0.05, axle_load_tonnes=206.0),
     ["axle_load_tonnes = 206.0 t", "in kN?"]),
    ("class speed 300 km/h as m/s", lambda: rv.TrafficClass(_COACH, 300.0, trains_per_day=20.0), ["km/h?"]),
    ("simulate speed in km/h", lambda: rv.simulate(_track(), _LOCO, 360.0, rv.LinearHettler(4e-9),
                                                  rv.Traffic.from_mgt(0.07, 21.0), 10.0),
     ["speed = 360.0 m/s", "km/h?"]),
    ("time step in ms", lambda: rv.simulate_pass(_track(), _LOCO, speed=1.0, dt=0.1), ["dt = 0.1 s", "in ms?"]),
    ("measurement load in kN", lambda: rv.static_deflection(_track(), load=103.0), ["load = 103.0 N", "in kN?"]),
    ("deflection in mm", lambda: rv.initialise(np.full(30, 1.2), np.zeros(30)),
     ["deflection (median 1.2 m)", "in mm?"]),
    ("geometry in mm", lambda: rv.initialise(np.full(30, 1.2e-3), 0.5 * np.sin(np.arange(30.0))),
     ["geometry (largest deviation", "in mm?"]),
    ("measured deflection in mm", lambda: rv.MeasuredSection("s", np.arange(30) * 0.6, np.full(30, 1.1), [0.0],
                                                             np.zeros((1, 30))), ["deflection", "in mm?"]),
    ("peak limit in mm", lambda: rv.QualityLimits(immediate_action_peak=28.0), ["immediate_action_peak = 28.0 m"]),
    ("sub-section length in mm", lambda: rv.Maintenance(rv.PostTamping(0.5), subsection_length=200000.0),
     ["subsection_length = 200000.0 m", "in mm?"]),
    ("initialise spacing in mm", lambda: rv.initialise(np.full(30, 1.2e-3), np.zeros(30), 600.0),
     ["spacing = 600.0 m", "in mm?"]),
    ("settlement coefficient in other units", lambda: rv.LinearHettler(4e-3), ["s = 0.004", "check the unit"]),
    ("Hettler r in other units", lambda: rv.Hettler(r=30.0), ["r = 30.0", "check the unit"]),
    ("record spacing in mm", lambda: rv.d1_bandpass(np.zeros(400), 250.0), ["spacing = 250.0 m", "in mm?"]),
    ("sub-section length in km", lambda: rv.subsection_statistics(np.zeros(400), 0.6, 0.2),
     ["length = 0.2 m", "in km?"]),
    ("positions in mm", lambda: rv.MeasuredSection("s", np.arange(30) * 600.0, np.full(30, 1.1e-3), [0.0],
                                                   np.zeros((1, 30))), ["positions (median step 600 m)", "in mm?"]),
    ("wheel radius of the contact in mm", lambda: rv.hertz_coefficient(460.0), ["wheel_radius = 460.0 m"]),
    ("tamping ramp in mm", lambda: rv.PostTamping(0.5, ramp=10000.0), ["ramp = 10000.0 m"]),
    ("weld depth in mm", lambda: rv.RailIrregularity.welds(0.0, 100.0, spacing=20.0, depth=0.3, length=1.0),
     ["depth = 0.3 m", "in mm?"]),
    ("weld depth in um", lambda: rv.RailIrregularity.welds(0.0, 100.0, spacing=20.0, depth=3e-7, length=1.0),
     ["depth = 3e-07 m"]),
    ("spectrum rms in mm", lambda: rv.RailIrregularity.from_spectrum(0.0, 100.0, rms=0.1, seed=1), ["rms = 0.1 m"]),
    ("profile far below a micrometre",
     lambda: rv.RailIrregularity(np.arange(100) * 0.01, 1e-7 * np.sin(np.arange(100.0))),
     ["largest elevation", "below 1e-6 m"]),
]


@pytest.mark.parametrize("call, parts", [c[1:] for c in API], ids=[c[0] for c in API])
def test_api_unit_slips_are_refused_or_warned(call, parts):
    _refused_or_warned(call, *parts)


CONFIG = [
    # (label, changes to the built-in study, field, parts of the message)
    ("rail E in GPa", {"rail": {"E_Pa": 210.0}}, "rail.E_Pa", ["210.0 Pa", "in GPa?"]),
    ("rail I in cm^4", {"rail": {"I_m4": 3055.0}}, "rail.I_m4", ["in cm^4?"]),
    ("wheel mass in t", {"vehicle": {"wheel_mass_kg": 1.264}}, "vehicle.wheel_mass_kg", ["in t?"]),
    ("primary stiffness in kN/m", {"vehicle": {"primary_stiffness_N_per_m": 1100.0}},
     "vehicle.primary_stiffness_N_per_m", ["1100.0 N/m"]),
    ("wheel radius in mm", {"vehicle": {"wheel_radius_m": 500.0}}, "vehicle.wheel_radius_m", ["in mm?"]),
    ("load in N", {"measurement": {"load_kN": 103000.0}}, "measurement.load_kN", ["in N?"]),
    ("load in t", {"measurement": {"load_kN": 10.5}}, "measurement.load_kN", ["10.5 kN"]),
    ("tonnage per year", {"traffic": {"mgt_per_day": 25.0}}, "traffic.mgt_per_day", ["MGT/year?"]),
    ("axle load in kN", {"traffic": {"axle_load_t": 206.0}}, "traffic.axle_load_t", ["in kN?"]),
    ("speed in m/s", {"run": {"speed_kmh": 2.5}}, "run.speed_kmh", ["m/s"]),
    ("largest increment in m", {"run": {"updates": "auto", "max_increment_mm": 0.00005}}, "run.max_increment_mm",
     ["5e-05 mm", "in m?"]),
    ("support damping in N s/m", {"track": {"support_damping_kNs_per_m": 50000.0}}, "track.support_damping_kNs_per_m",
     ["50000.0 kN s/m", "in N s/m?"]),
    ("class trains per year", {"traffic": [{"vehicle": "coach", "speed_kmh": 120.0, "trains_per_day": 21900.0}]},
     "traffic[0].trains_per_day", ["per year?"]),
    ("class car length in mm", {"traffic": [{"vehicle": {"preset": "coach", "length_m": 26400.0}, "speed_kmh": 120.0,
                                             "trains_per_day": 20.0}]}, "traffic[0].vehicle.length_m", ["in mm?"]),
    ("peak limit in m", {"forecast": {"years": 5, "immediate_action_peak_mm": 0.006}},
     "forecast.immediate_action_peak_mm", ["0.006 mm", "in m?"]),
    ("limit in um", {"forecast": {"years": 5, "alert_sigma_mm": 1500.0, "intervention_sigma_mm": 2000.0}},
     "forecast.alert_sigma_mm", ["1500.0 mm", "above 60 mm"]),
    ("offset in m", {"forecast": {"years": 5}, "maintenance": {"residual": 0.5, "residual_offset_mm": 0.0003}},
     "maintenance.residual_offset_mm", ["0.0003 mm", "in m?"]),
    ("rms in um", {"rail_irregularity": {"spectrum": "german", "rms_mm": 95.0}}, "rail_irregularity.rms_mm",
     ["95.0 mm", "in um?"]),
    ("weld length in mm", {"rail_irregularity": {"spectrum": "german", "welds": {"spacing_m": 60.0, "depth_mm": 0.2,
                                                                                 "length_m": 1000.0}}},
     "rail_irregularity.welds.length_m", ["in mm?"]),
]


@pytest.mark.parametrize("changes, field, parts", [c[1:] for c in CONFIG], ids=[c[0] for c in CONFIG])
def test_config_unit_slips_are_refused_or_warned(changes, field, parts):
    try:
        cfg = _builtin(changes)
    except ConfigError as exc:
        msgs = [m for f, m in exc.problems if f == field]
    else:
        msgs = [w for w in cfg.warnings if w.startswith(field)]
    assert msgs, f"{field}: accepted silently"
    for p in parts:
        assert p in msgs[0], msgs[0]


def test_api_and_config_judge_alike():
    # the same slip, given to each path in its own unit, gets the same verdict from the one table
    for quantity, si_value, unit, scale in (("speed", 1000 / 3.6 * 3.6, "km/h", 1 / 3.6),
                                            ("quality_limit", 1.5e-6, "mm", 1e-3),
                                            ("tamping_offset", 8e-3, "mm", 1e-3),
                                            ("axle_load", 21.0, "kN", 1e3)):
        api = judge(quantity, si_value)
        cfg = judge(quantity, si_value / scale, unit=unit, scale=scale)
        assert (api is None) == (cfg is None) and (api is None or api[0] == cfg[0]), quantity


def test_the_papers_defaults_and_the_bundled_data_pass_every_guard():
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        for make in (rv.Rail.uic60, rv.Rail.rail_a, rv.Rail.rail_b, rv.Vehicle.locomotive, rv.Vehicle.vehicle_a,
                     rv.Vehicle.vehicle_b, rv.Car.locomotive, rv.Car.coach, rv.Car.freight_wagon):
            make()
        rv.Traffic.from_mgt(0.07, 21.0)
        cfg = builtin_config()
        secs = cfg.read_sections()
        for s in secs:
            track, _ = rv.initialise(s.deflection, s.geometry[0], s.spacing)
            rv.simulate_pass(track, rv.Vehicle.locomotive(), 100 / 3.6, 1e-4)
        cfg.rail_irregularities(secs)
        from railvti.limits import speed_classes, trafikverket_speed_classes
        for sc in speed_classes():
            for bound in ("lower", "upper"):
                rv.QualityLimits.en13848_5(sc, bound=bound, warn=False)
        for sc in trafikverket_speed_classes():
            rv.QualityLimits.trafikverket(sc)
    assert cfg.warnings == ()


def test_settled_heights_are_not_judged_as_an_input():
    # a forecast past the model's range may settle by metres: the loop's validity checks judge that
    track = rv.Track(stiffness=np.full(30, 40e6))
    assert track.with_height(np.full(30, -2.0)).height[0] == -2.0
    with pytest.raises(ValueError, match="height"):
        rv.Track(stiffness=np.full(30, 40e6), height=np.full(30, -2.0))


def test_every_range_is_ordered():
    for q, r in RANGES.items():
        bounds = [b for b in (r.lo, r.warn_lo, r.warn_hi, r.hi) if b is not None]
        assert bounds == sorted(bounds) and all(b > 0 for b in bounds), q
        assert r.unit in {u for u, _ in r.units} or not r.units, q


def test_the_theory_page_shows_the_table():
    from pathlib import Path

    from railvti._plausible import markdown_table
    text = (Path(__file__).parents[1] / "docs" / "theory.md").read_text(encoding="utf-8")
    assert markdown_table() in text


def test_simulate_loop_settings_in_the_wrong_unit_are_refused():
    # settings of the loop itself, before any pass: an increment in mm, a horizon in hours
    # (the sub-section length is not judged here: railvti.lines passes 1e9 m for 'none')
    track, veh, law = _track(), rv.Vehicle.locomotive(), rv.LinearHettler(s=4e-9)
    traffic = rv.Traffic.from_mgt(0.07, axle_load_tonnes=21.0)
    _refused_or_warned(lambda: rv.simulate(track, veh, 100 / 3.6, law, traffic, 30.0, max_increment=0.05),
                       "max_increment", "was it given in mm?")
    _refused_or_warned(lambda: rv.simulate(track, veh, 100 / 3.6, law, traffic, 20 * 365.25 * 24),
                       "days", "last output day")


@pytest.mark.parametrize("call, parts", [
    (lambda: __import__("railvti.sleeper").sleeper.TwoLayer(pad_stiffness=200e3), ("pad_stiffness", "kN/m")),
    (lambda: __import__("railvti.sleeper").sleeper.TwoLayer(pad_stiffness=200e9), ("pad_stiffness",)),
    (lambda: __import__("railvti.sleeper").sleeper.TwoLayer(pad_damping=28e6), ("pad_damping",)),
    (lambda: __import__("railvti.sleeper").sleeper.TwoLayer(pad_damping=28.0), ("pad_damping",)),
    (lambda: __import__("railvti.sleeper").sleeper.TwoLayer(sleeper_mass=0.14), ("sleeper_mass",)),
    (lambda: __import__("railvti.sleeper").sleeper.usp_stiffness(0.1e-3, 0.28), ("bedding_modulus",)),
    (lambda: __import__("railvti.sleeper").sleeper.usp_stiffness(0.1, 2800.0), ("bearing_area",)),
    (lambda: rv.Recording(position=np.arange(0, 1000, 0.25), level=np.sin(np.arange(4000) / 7.0), day=0.0,
                          name="r", metadata={}), ("Recording.level", "mm")),
    (lambda: rv.Recording(position=np.arange(0, 1000, 0.25) / 1e3, level=1e-3 * np.sin(np.arange(4000) / 7.0),
                          day=0.0, name="r", metadata={}), ("Recording.position",)),
    (lambda: rv.QualityLimits.trafikverket(speed=300.0), ("speed = 300.0 m/s", "km/h")),
], ids=["pad_k_kN_per_m", "pad_k_x1000", "pad_c_x1000", "pad_c_kNs", "sleeper_t", "usp_x1e-3", "area_cm2",
        "level_mm", "position_km", "trv_speed_kmh"])
def test_two_layer_recording_and_limit_inputs_in_the_wrong_unit(call, parts):
    _refused_or_warned(call, *parts)


def test_synchronise_max_offset_in_the_wrong_unit_is_refused():
    x = np.arange(0, 600, 0.25)
    recs = [rv.Recording(position=x, level=1e-3 * np.sin(x / 7.0), day=0.0, name="a", metadata={})] * 2
    for bad in (20e3, 0.02):  # 20 km, and 20 m given in km
        _refused_or_warned(lambda: rv.synchronise(recs, max_offset=bad), "max_offset")


@pytest.mark.parametrize("field, value, said", [
    ("smoothing", 3000.0, "given in mm"),      # 3 m given in mm
    ("height_mean", 2.0, "given in mm"),       # 2 mm given as m
    ("tolerance", 0.01, "given in mm"),        # 0.01 mm given as m
    ("max_iterations", 0, ">= 1"),
    ("datum", "relative", "allowed are"),
])
def test_initialisation_settings_in_the_wrong_unit_are_refused(field, value, said):
    with pytest.raises(ValueError, match=f"{field} = .*{said}"):
        rv.InitialisationSettings(**{field: value})
    deflection, geometry = np.full(40, 1.2e-3), np.zeros(40)
    with pytest.raises(ValueError, match=field):   # the keywords of initialise() take the same path
        rv.initialise(deflection, geometry, **{field: value})


@pytest.mark.parametrize("field, value, said", [
    ("map_smoothing", 12000.0, "given in mm"),
    ("subsection_length", 25000.0, "given in mm"),
    ("smoothing", 3000.0, "given in mm"),
    ("s0", -3e-9, "> 0"),
    ("tol", 2.0, "0 < tol < 1"),
])
def test_calibration_settings_in_the_wrong_unit_are_refused(field, value, said):
    with pytest.raises(ValueError, match=f"{field} = .*{said}"):
        rv.CalibrationSettings(**{field: value})


def test_the_settings_defaults_are_accepted():
    assert rv.CalibrationSettings(map_smoothing=0.0).map_smoothing == 0.0   # 0: no moving average
    assert rv.InitialisationSettings(smoothing=3.0, height_mean=-1e-3).smoothing == 3.0


@pytest.mark.parametrize("cls, field, value", [
    ("InitialisationSettings", "tolerance", 1e-4),      # 0.1 um given in mm
    ("InitialisationSettings", "tolerance", 1e-10),
    ("InitialisationSettings", "height_mean", 1.0),     # 1 mm given as m
    ("CalibrationSettings", "s0", 3e-12),               # the search (s0/100 .. 100 s0) misses 1e-9 .. 5e-9
])
def test_settings_outside_their_usual_range_are_warned_about(cls, field, value):
    with pytest.warns(PlausibilityWarning, match=field):
        getattr(rv, cls)(**{field: value})


def test_a_starting_s_in_the_wrong_unit_is_refused():
    with pytest.raises(ValueError, match="s0 = .*largest plausible settlement parameter"):
        rv.CalibrationSettings(s0=3e-6)
