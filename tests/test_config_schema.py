"""The declared config fields (railvti._schema): pydantic's errors as the config's messages, the
plausibility judgement, the example config from the declarations, the contact period."""
import math
import re

import pytest

import railvti as rv
from railvti import config as c
from railvti._schema import (REQUIRED, Refused, choice, custom, dump, flag, number, quantity, table, text,
                             toml_value, validate)
from railvti.contact import contact_period, hertz_coefficient



def _odd(v):
    if isinstance(v, int) and v % 2:
        return v
    raise Refused("must be odd")


T = table("demo", n=number(REQUIRED, "m", 0.0, 5.0), k=number(1.0, "1", 0.0, 10.0, lo_incl=True, integer=True),
          load=quantity("measurement_load", "kN", 103.0), mode=choice("a", {"a": "first", "b": "second"}),
          on=flag(True), label=text("x"), odd=custom(1, _odd, "an odd number"))


def _check(raw):
    problems, warnings = [], []
    obj = validate(T, raw, "demo", problems, warnings)
    return obj, dict(problems), warnings


def test_every_kind_of_problem_names_the_path_the_value_and_what_is_allowed():
    obj, p, _ = _check({"m": 1, "k": True, "load": -3, "mode": "c", "on": "yes", "label": "  ", "odd": 2})
    assert obj is None
    assert p["demo.m"] == "demo.m: unknown key (allowed: n, k, load, mode, on, label, odd)"
    assert p["demo.n"] == "demo.n is required (a number in m, > 0 and <= 5 m)"
    assert p["demo.k"] == "demo.k = True: must be a number (>= 0 and <= 10)"
    # a quantity's range is that of the plausible-range table (railvti._plausible), in the field's unit
    assert p["demo.load"] == "demo.load = -3.0 kN: outside the allowed range (> 10 and <= 300 kN)"
    assert p["demo.mode"] == "demo.mode = 'c': allowed 'a' (first) or 'b' (second)"
    assert p["demo.on"] == "demo.on = 'yes': must be true or false"
    assert p["demo.label"] == "demo.label = '  ': must be a non-empty text in quotes"
    assert p["demo.odd"] == "demo.odd = 2: must be odd"
    _, p, _ = _check({"n": 7, "nn": 1})
    assert p["demo.n"] == "demo.n = 7.0 m: outside the allowed range (> 0 and <= 5 m)"
    assert "did you mean 'n'?" in p["demo.nn"]
    _, p, _ = _check({"n": float("nan")})
    assert p["demo.n"].startswith("demo.n = nan m: outside the allowed range")


def test_defaults_whole_numbers_and_the_unit_slip_table():
    obj, p, w = _check({"n": 2})
    assert p == {} and w == [] and dump(obj) == {"n": 2.0, "k": 1.0, "load": 103.0, "mode": "a", "on": True,
                                                  "label": "x", "odd": 1}
    assert isinstance(obj.n, float)  # a TOML integer is a number
    # a whole-number field is checked even when another field of the table fails
    _, p, _ = _check({"k": 2.5, "mode": "c"})
    assert p["demo.k"] == "demo.k = 2.5: must be a whole number" and "demo.mode" in p
    # the load is judged by railvti._plausible: 103000 kN is one given in N
    _, p, _ = _check({"n": 2, "load": 103000})
    assert "demo.load = 103000.0 kN" in p["demo.load"] and "300 kN" in p["demo.load"]


def test_toml_values_read_back_as_written():
    import tomllib
    for v in (1e-4, 2.1e11, 7.686e-3, 0.05, 200.0, [3.0, 25.0], "a \"q\"", True, {"file": "a.csv", "x": [1, 2]}):
        assert tomllib.loads(f"k = {toml_value(v)}")["k"] == v
    assert toml_value(1e-4) == "1.0e-4" and toml_value(2.1e11) == "2.1e11"


def test_the_example_comments_are_the_declared_descriptions():
    # a declared field's description is the comment of its line in the example config
    text_ = c.EXAMPLE_TOML
    for model, keys in ((c.RUN, ("dt_s", "days", "max_increment_mm")), (c.TRAFFIC, ("mgt_per_day",)),
                        (c.MEASUREMENT, ("load_kN", "smoothing_m"))):
        for key in keys:
            (line,) = [x for x in text_.splitlines() if x.startswith(f"{key} = ")]
            doc = model.model_fields[key].description
            assert doc and doc.split(" [")[0][:40] in line, (key, line)
    # the settlement laws of the comment are those of the registry
    (line,) = [x for x in text_.splitlines() if x.startswith("law = ")]
    assert all(f'"{name}"' in line or f'"{name}"' in text_ for name in rv.settlement.LAWS)
    # and every key the example sets or shows is a declared one
    tables = {"[study]": c.STUDY, "[measurement]": c.MEASUREMENT, "[track]": c.TRACK, "[run]": c.RUN,
              "[traffic]": c.TRAFFIC, "[forecast]": c.FORECAST, "[maintenance]": c.MAINTENANCE, "[output]": c.OUTPUT}
    current = None
    for x in text_.splitlines():
        head = x.split("#")[0].strip()
        if head.startswith("["):
            current = tables.get(head)
        m = re.match(r"(\w+) = ", head)
        if current is not None and m:
            assert m.group(1) in current.model_fields, (head, x)


def test_the_example_templates_values_are_valid_for_the_declared_tables():
    # the templates (railvti/templates/example_*.toml.j2) hold the prose; every key they set or show
    # is a declared field (else rendering fails), and its value, shown or commented out, passes the
    # table's declared checks (the rules between fields are the config's, checked by loading it)
    for name in ("example_study", "example_recording"):
        shown = {}

        def record(model, given, commented=(), notes=(), own=False):
            for key, v in {**dict(given), **dict(commented)}.items():
                if key in model.model_fields:
                    shown.setdefault(model, {})[key] = v
            return []

        c._example(name, record)
        assert len(shown) >= 10
        for model, values in shown.items():
            problems, warnings = [], []
            validate(model, values, model.__name__, problems, warnings)
            assert [p for p in problems if "is required" not in p[1]] == [], (name, model.__name__, problems)
    with pytest.raises(KeyError, match="'speed' is not a field of the declared table 'run'"):
        c.example_lines(c.RUN, {"speed": 100.0})


def test_contact_period_is_that_of_the_linearised_hertz_spring():
    # independent: the slope of P = (delta / G)^1.5 at the static load by a central difference
    v = rv.Vehicle.locomotive()
    G = hertz_coefficient(v.wheel_radius)
    d0 = G * v.static_wheel_load ** (2.0 / 3.0)
    h = 1e-4 * d0
    k = (((d0 + h) / G) ** 1.5 - ((d0 - h) / G) ** 1.5) / (2 * h)
    period, k_h = contact_period(v.wheel_mass, v.wheel_radius, v.static_wheel_load)
    assert k_h == pytest.approx(k, rel=1e-6)  # O(h^2) difference error: ~1e-9
    assert period == pytest.approx(2 * math.pi * math.sqrt(v.wheel_mass / k), rel=1e-6)
    # the config's: the shortest period of a train's wheels, here the coach's lighter load or wheel
    train = rv.Train([rv.Car.locomotive(), rv.Car.coach()])
    each = [contact_period(car.wheel_mass, car.wheel_radius, float(max(car.static_wheel_loads)))
            for car in train.cars]
    assert c.contact_period(train) == min(each)
    assert c.contact_period(v) == (period, k_h)
