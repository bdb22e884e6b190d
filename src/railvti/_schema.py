"""Declared fields of the study config: type, unit, range, choices, default and description, once.

A table of the config is a pydantic model (:func:`table`) whose fields come from the declarators
:func:`number`, :func:`quantity`, :func:`choice`, :func:`flag`, :func:`text` and :func:`custom`.
pydantic checks the types (strictly: a TOML ``true`` is no number), the ranges, the choices, the
required and the unknown keys, and reports every problem at once; :func:`validate` turns its
errors into the config's messages, each naming the TOML path of the field, the value and what
is allowed (with a "did you mean" for a misspelt key or choice), and judges the fields declared
with a ``quantity`` by the unit-slip table :data:`railvti._plausible.RANGES`. The same
declarations give the normalised values of ``to_toml`` (:func:`dump`) and the comments of the
example config (:func:`describe`). Only rules between fields remain hand-written, in
:mod:`railvti.config`.

pydantic v2 rather than msgspec or attrs + cattrs: it collects all errors of a table with their
location, input and the violated constraint (msgspec stops at the first), its strict mode
refuses a ``true`` or a text where a number belongs, and its field metadata carry the unit and
description that the messages and the example config need.
"""
from __future__ import annotations

import difflib
import math
import re
from types import SimpleNamespace
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BeforeValidator, ConfigDict, Field, ValidationError, create_model
from pydantic_core import PydanticUndefined

from ._plausible import RANGES, judge

#: conversion factors from the config's units to SI -- the ONE place where units are converted
UNITS = {
    "m": 1.0, "s": 1.0, "kg": 1.0, "Pa": 1.0, "m^4": 1.0, "m^2": 1.0, "kg/m^3": 1.0, "1/s": 1.0,
    "N/m": 1.0, "N s/m": 1.0, "kg m^2": 1.0, "d": 1.0, "1/d": 1.0, "days": 1.0, "1": 1.0, "MGT/day": 1.0,
    "km/h": 1.0 / 3.6,         # -> m/s
    "mm": 1e-3,                # -> m
    "kN": 1e3,                 # -> N
    "kN s/m": 1e3,             # -> N s/m
    "t": 1e3,                  # -> kg
    "MN/m": 1e6,               # -> N/m
    "kN/mm": 1e6,              # -> N/m
}

REQUIRED = PydanticUndefined


class Refused(ValueError):
    """A field's own check failed: ``text`` follows ``name = value:``, or ``name + at``."""

    def __init__(self, text: str, at: str | None = None):
        super().__init__(text)
        self.text, self.at = text, at


def to_si(value: float, unit: str) -> float:
    """A value in the config's ``unit`` (see :data:`UNITS`) in SI."""
    return float(value) * UNITS[unit]


def show(value) -> str:
    """A config value as it reads in a message (shortened)."""
    if isinstance(value, dict):
        return "a table"
    s = repr(value)
    return s if len(s) <= 60 else s[:57] + "..."


def range_text(lo, hi, unit, lo_incl=False, hi_incl=True) -> str:
    u = f" {unit}" if unit and unit != "1" else ""
    a, b = (">=" if lo_incl else ">"), ("<=" if hi_incl else "<")
    if lo is None:
        return f"{b} {hi:g}{u}"
    if hi is None:
        return f"{a} {lo:g}{u}"
    return f"{a} {lo:g} and {b} {hi:g}{u}"


def hint(value, allowed, cutoff=0.4) -> str:
    close = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1, cutoff=cutoff)
    return f"; did you mean {close[0]!r}?" if close else ""


def unknown(name: str, key, allowed, what="unknown key", listed="allowed") -> str:
    """The message of an unknown ``key`` at ``name``: a "did you mean" and the ``allowed`` keys."""
    return f"{name}: {what}" + hint(key, allowed, 0.5) + f" ({listed}: {', '.join(allowed)})"


def _field(typ, default, meta: dict, **constraints):
    return (typ, Field(default, description=meta.get("doc", ""), json_schema_extra=meta, **constraints))


def number(default=None, unit="1", lo=None, hi=None, *, lo_incl=False, hi_incl=True, integer=False, doc="",
           attr=None):
    """A number in ``unit`` within ``lo``-``hi`` (None: no bound); ``default`` REQUIRED: required."""
    rng = range_text(lo, hi, unit, lo_incl, hi_incl)
    what = "a number" if unit in ("", "1") else f"a number in {unit},"
    kw = {}
    if lo is not None:
        kw["ge" if lo_incl else "gt"] = lo
    if hi is not None:
        kw["le" if hi_incl else "lt"] = hi
    meta = dict(kind="number", unit=unit, range=rng, what=f"{what} {rng}", integer=integer, doc=doc, attr=attr)
    return _field(float | None, default, meta, **kw)


def quantity(q: str, unit: str, default=None, *, scale=None, doc="", attr=None):
    """A number in ``unit`` whose range is that of the plausible-range table's ``q`` (refused
    there, or warned about, after the type and sign checks); ``scale``: its factor to the
    table's unit (default ``UNITS[unit]``, to SI)."""
    r, f = RANGES[q], (UNITS[unit] if scale is None else scale)
    lo = 0.0 if r.lo is None else r.lo / f
    rng = range_text(lo, None if r.hi is None else r.hi / f, unit, r.zero and r.lo is None)
    rng = f"0 or {rng}" if r.zero and r.lo is not None else rng
    meta = dict(kind="number", unit=unit, range=rng, what=f"a number in {unit}, {rng}", quantity=q, scale=f,
                doc=doc, attr=attr)
    return _field(float | None, default, meta, **({"ge": 0.0} if r.zero else {"gt": 0.0}))


def choice(default, choices: dict, *, doc="", normalise=None):
    """One of ``choices`` (``{value: what it means}``); ``normalise`` maps a given text to its
    choice (e.g. spelling, case) before the check."""
    meta = dict(kind="choice", choices=choices, doc=doc, what="one of " + ", ".join(map(repr, choices)))
    typ = Literal[tuple(choices)]
    if normalise is not None:
        typ = Annotated[typ, BeforeValidator(lambda v: normalise(v) if isinstance(v, str) else v)]
    return _field(typ, default, meta)


def flag(default, *, doc=""):
    return _field(bool, default, dict(kind="flag", doc=doc, what="true or false"))


def text(default=None, *, doc="", empty=False):
    return _field(str | None, default, dict(kind="text", doc=doc, what="a text in quotes"), min_length=int(not empty))


def custom(default, check, what: str, *, doc="", unit="", quantity=None):
    """A field of its own form, checked by ``check(value) -> value`` (raising :class:`Refused`);
    a numeric value is judged as the plausible-range table's ``quantity`` (in ``unit``)."""
    meta = dict(kind="custom", doc=doc, what=what, unit=unit, quantity=quantity, scale=UNITS.get(unit, 1.0))
    return _field(Annotated[Any, AfterValidator(check)], default, meta)


def sub(model, default=None, *, many=False, one=False, doc="", what=None):
    """A sub-table of the declared ``model`` (``[track.usp]``); ``many``: a list of them, at
    least one (``one``: a single table too, as a list of one)."""
    keys = ", ".join(model.model_fields)
    what = what or (f"a table ({keys})" + (" or a list of such tables" if one else "") if not many or one
                    else f"a list of tables ({keys})")
    typ = list[model] if many else model
    if one:
        typ = Annotated[typ, BeforeValidator(lambda v: [v] if isinstance(v, dict) else v)]
    meta = dict(kind="sub", model=model, doc=doc, what=what)
    return _field(typ if default is REQUIRED else typ | None, default, meta, **({"min_length": 1} if many else {}))


_STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, str_strip_whitespace=True, frozen=True,
                     defer_build=True)  # a table's validator is built when first used, not at import


def table(title: str, /, **fields):
    """The pydantic model of the config table ``title`` from declared ``fields``."""
    return create_model(title, __config__=_STRICT, **fields)


def meta(model, key) -> dict:
    return model.model_fields[key].json_schema_extra or {}


def _locate(model, prefix: str, loc: tuple, raw):
    """``(TOML path, model, key)`` of an error's location: its last key in the (sub-)table that
    declares it (an index of a single table given for a list of them is left out)."""
    name, key = prefix, ""
    for i, x in enumerate(loc):
        if isinstance(x, int):
            if isinstance(raw, list):
                name, raw = f"{name}[{x}]", raw[x] if x < len(raw) else None
            continue
        key, name = str(x), f"{name}.{x}" if name else str(x)
        m = meta(model, key) if key in model.model_fields else {}
        raw = raw.get(key) if isinstance(raw, dict) else None
        if m.get("model") and any(isinstance(y, str) for y in loc[i + 1:]):
            model = m["model"]
    return name, model, key


def _message(model, prefix: str, err: dict, raw: dict) -> tuple[str, str]:
    name, model, key = _locate(model, prefix, err["loc"], raw)
    kind, v = err["type"], err.get("input")
    if kind == "extra_forbidden":
        return name, unknown(name, key, list(model.model_fields))
    m = meta(model, key) if key in model.model_fields else {}
    if kind == "missing":
        return name, f"{name} is required ({m.get('what', 'a value')})"
    if isinstance(err.get("ctx", {}).get("error"), Refused):
        r = err["ctx"]["error"]
        return name, f"{name}{r.at}{r.text}" if r.at is not None else f"{name} = {show(v)}: {r.text}"
    k = m.get("kind")
    if k == "sub":
        keys = ", ".join(m["model"].model_fields)
        what = {"too_short": "at least one table", "model_type": f"a table ({keys})"}.get(kind, m["what"])
        return name, f"{name} = {show(v)}: must be {what}"
    if k == "number":
        if kind in ("float_type", "int_type") or isinstance(v, bool):
            what = "a number" if m["unit"] in ("", "1") else f"a number in {m['unit']}"
            return name, f"{name} = {show(v)}: must be {what} ({m['range']})"
        u = f" {m['unit']}" if m["unit"] not in ("", "1") else ""
        return name, f"{name} = {show(float(v))}{u}: outside the allowed range ({m['range']})"
    if k == "choice":
        c = m["choices"]
        *first, last = [f"{x!r} ({w})" if w else repr(x) for x, w in c.items()]
        allowed = f"{', '.join(first)} or {last}" if first else last
        return name, f"{name} = {show(v)}: allowed {allowed}" + hint(v, c)
    if k == "flag":
        return name, f"{name} = {show(v)}: must be true or false"
    if k == "text":
        return name, f"{name} = {show(v)}: must be a non-empty text in quotes"
    return name, f"{name} = {show(v)}: {err['msg']}"


def validate(model, raw, prefix: str, problems: list, warnings: list):
    """``raw`` (a dict of the TOML) as an instance of ``model``, or None: each problem
    ``(TOML path, message)`` appended to ``problems``, each plausibility warning to ``warnings``."""
    try:
        obj, bad = model.model_validate(raw), set()
    except ValidationError as exc:
        errors = exc.errors(include_url=False)
        problems += [_message(model, prefix, e, raw) for e in errors]
        obj, bad = None, {e["loc"][0] for e in errors if e["loc"]}
    judged = _judge(model, raw, prefix, bad, problems, warnings)
    return obj if obj is not None and judged else None


def _judge(model, raw: dict, prefix: str, bad, problems: list, warnings: list) -> bool:
    """The fields of ``raw`` that passed (not in ``bad``), sub-tables included: whole numbers
    where declared so, and plausible (:func:`railvti._plausible.judge`); False on a problem."""
    ok = True
    for key in model.model_fields.keys() & raw.keys() - bad:
        m, name = meta(model, key), f"{prefix}.{key}" if prefix else key
        if m.get("model"):
            items = raw[key] if isinstance(raw[key], list) else [raw[key]]
            for j, item in enumerate(items):
                at = f"{name}[{j}]" if isinstance(raw[key], list) else name
                ok = _judge(m["model"], item, at, set(), problems, warnings) and ok
            continue
        v = finite(raw[key])
        if v is None:
            continue
        if m.get("integer") and v != int(v):
            problems.append((name, f"{name} = {show(v)}: must be a whole number"))
            ok = False
        elif m.get("quantity"):
            verdict = judge(m["quantity"], v, unit=m["unit"], scale=m["scale"])
            if verdict is not None:
                msg = f"{name} = {show(v)} {m['unit']}: {verdict[1]}"
                if verdict[0] == "error":
                    problems.append((name, msg))
                    ok = False
                else:
                    warnings.append(msg)
    return ok


def dump(obj) -> dict:
    """The values of a table, every default filled in (TOML types: floats, lists)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in obj.model_dump().items()}


_UNIT_SUFFIX = re.compile(r"_(kmh|s|mm|m|days|kN|kg|MN_per_m|kNs_per_m)$")


class SI(SimpleNamespace):
    """A table's values in SI, each named as its field without the unit if it has one
    (``speed_kmh`` -> ``speed`` [m/s]), or its ``attr``; read-only."""

    def __setattr__(self, key, value):
        raise AttributeError(f"{key}: a config is read-only")

    def __hash__(self):
        return hash(tuple(vars(self).items()))


def si(obj, **extra) -> SI:
    """The values of the table ``obj`` (a validated instance) in SI (:func:`to_si`, lists as
    tuples), and ``extra`` values; the one conversion of a table's units."""
    out = {}
    for key, v in obj:
        m = meta(type(obj), key)
        unit = m.get("unit", "")
        v = to_si(v, unit) if unit in UNITS and finite(v) is not None else tuple(v) if isinstance(v, list) else v
        out[m.get("attr") or (_UNIT_SUFFIX.sub("", key) if unit not in ("", "1") else key)] = v
    return SI(**{**out, **extra})


def number_fields(model) -> dict:
    """``{key: (attribute, unit)}`` of the fields declared with an ``attr``."""
    return {k: (meta(model, k)["attr"], meta(model, k)["unit"]) for k in model.model_fields
            if meta(model, k).get("attr")}


def describe(model, key) -> str:
    """The comment of a field in the example config: its description and unit."""
    m = meta(model, key)
    doc, unit = m.get("doc", ""), m.get("unit", "")
    return doc + (f" [{unit}]" if doc and unit not in ("1", "") and "[" not in doc else "")


def finite(v) -> float | None:
    """A TOML number as a finite float, None for anything else (bool, text, inf, nan)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        v = float(v)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def toml_value(v) -> str:
    """``v`` as a TOML value as people write it: inline lists and tables, 1.0e-4 rather than 0.0001."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, float) and v and not 0.01 <= abs(v) < 1e7:
        m, e = f"{v:.6e}".split("e")
        m = m.rstrip("0")
        return f"{m}0e{int(e)}" if m.endswith(".") else f"{m}e{int(e)}"
    import tomli_w
    return tomli_w.dumps({"x": v})[4:].strip()


def example_lines(model, given: dict, commented: dict = (), notes: dict = (), own: bool = False) -> list:
    """The lines of a table of the example config: each ``given`` key as ``key = value``, each
    ``commented`` one commented out (a value None: the key alone), with the field's
    description (or ``notes[key]``; ``own``: only these) as comment, wrapped at 118 characters
    below column 30."""
    import textwrap
    out = []
    for keys, lead in ((given, ""), (commented, "# ")):
        for key, v in dict(keys).items():
            if key not in model.model_fields and key not in dict(notes):
                raise KeyError(f"the example's {key!r} is not a field of the declared table {model.__name__!r}")
            line = f"{lead}{key}" + ("" if v is None else f" = {toml_value(v)}")
            note = dict(notes).get(key, describe(model, key) if key in model.model_fields and not own else "")
            if not note:
                out.append(line)
                continue
            col = max(30, len(line) + 1)
            first, *rest = textwrap.wrap(note, 116 - col) or [""]
            rest = textwrap.wrap(" ".join(rest), 86) if rest else []
            out += [f"{line:<{col - 1}} # {first}"] + [" " * 30 + f"# {r}" for r in rest]
    return out
