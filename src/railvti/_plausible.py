"""Plausible ranges of the physical quantities that enter railvti: the one table of unit-slip guards.

A value far outside the range its quantity has on real track (a speed of 1000 m/s, a limit of
1 m, a rail irregularity of 0.1 um) is almost always a value in another unit: km/h given as m/s,
metres given as millimetres. Both entry paths judge such values against :data:`RANGES`: the
Python API in SI (the constructors of :class:`~railvti.Rail`, :class:`~railvti.Track`,
:class:`~railvti.Vehicle`, :class:`~railvti.TrafficClass`, ... and :func:`~railvti.simulate_pass`)
and the study config in its engineering units (:mod:`railvti.config`, which converts with its
``UNITS``). A value outside ``lo``-``hi`` is refused with the field, the value, the range and the
unit mistake that would explain it; a value inside the range but outside ``warn_lo``-``warn_hi``
(a range with legitimate outliers) is warned about.

The ranges are generous bounds on published data, not design limits (docs/theory.md, "Inputs
and their plausible ranges", which shows the table): speeds up to 540 km/h (the study config
allows 5 to 500 km/h, the model's range); support stiffness 0.1-100000 kN/mm per rail seat
(typical 20-200 kN/mm); static deflections 0.01-50 mm (typical 0.5-3 mm); vehicle masses,
suspension and rail section properties spanning trams to heavy haul; axle loads 1-50 t; traffic
up to 2 MGT a day (the heaviest heavy-haul lines carry about 1); quality limits 0.01-60 mm,
warned about below 0.05 mm (EN 13848-5 and -6 span 0.5-30 mm); a post-tamping offset up to
5 mm; rail irregularities and weld depths from 1 um up.

References
----------
.. [1] C. Esveld, Modern Railway Track, 2nd ed., MRT-Productions, 2001, ch. 4 (support stiffness).
.. [2] S. Iwnicki (ed.), Handbook of Railway Vehicle Dynamics, CRC Press, 2006, ch. 4.
.. [3] M. Audley, J. D. Andrews, Proc IMechE Part F 227 (2013) 376-391 (post-tamping offset
   0.1-1.4 mm).
.. [4] EN 13848-5 and EN 13848-6 (quality limits); docs/theory.md, "Inputs and their plausible
   ranges".
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np


class PlausibilityWarning(UserWarning):
    """A value inside the refused bounds of its quantity but outside its usual range."""


@dataclass(frozen=True)
class Range:
    """The plausible range of one quantity, in SI ``unit``.

    ``lo`` / ``hi``: values below / above are refused (None: no bound); ``warn_lo`` /
    ``warn_hi``: values below / above are warned about. ``units``: the units the quantity is
    commonly given in, ``{name: factor to SI}``, which name the probable mistake; ``shown``: a
    unit in which the bounds are also stated (e.g. km/h for a speed); ``zero``: 0 is allowed
    besides ``lo``-``hi`` (none of it, e.g. no post-tamping offset).
    """

    quantity: str
    unit: str
    lo: float | None = None
    hi: float | None = None
    warn_lo: float | None = None
    warn_hi: float | None = None
    units: tuple = ()
    shown: tuple | None = None
    zero: bool = False


_LENGTH = (("m", 1.0), ("mm", 1e-3))
_SMALL_LENGTH = (("m", 1.0), ("mm", 1e-3), ("um", 1e-6))  # rail surfaces are also measured in um
_MASS = (("kg", 1.0), ("t", 1e3))
_SPRING = (("N/m", 1.0), ("kN/m", 1e3), ("kN/mm", 1e6), ("MN/m", 1e6))
_DAMPER = (("N s/m", 1.0), ("kN s/m", 1e3))
_DAILY = (("1/day", 1.0), ("per year", 1.0 / 365.25))

#: quantity -> :class:`Range` (SI). The config judges its fields by the same entries.
RANGES = {
    "speed": Range("speed", "m/s", hi=150.0, units=(("m/s", 1.0), ("km/h", 1.0 / 3.6)),
                   shown=("km/h", 3.6)),
    "dt": Range("time step", "s", hi=1e-2, warn_lo=1e-6, units=(("s", 1.0), ("ms", 1e-3), ("us", 1e-6))),
    "support_stiffness": Range("support stiffness per rail seat", "N/m", lo=1e5, hi=1e11, warn_lo=5e6,
                               warn_hi=2e9, units=_SPRING, shown=("kN/mm", 1e-6)),
    "support_damping": Range("support damping per rail seat", "N s/m", hi=1e7, warn_lo=1e3, warn_hi=1e6, units=_DAMPER,
                             zero=True),
    "support_height": Range("support height", "m", hi=1.0, warn_hi=0.1, units=_LENGTH, shown=("mm", 1e3)),
    "sleeper_spacing": Range("sleeper spacing", "m", lo=0.1, hi=5.0, units=_LENGTH),
    "sample_spacing": Range("sample spacing of a geometry record", "m", lo=1e-3, hi=10.0, units=_LENGTH),
    "deflection": Range("static deflection", "m", lo=1e-5, hi=0.05, warn_lo=5e-5, warn_hi=0.02, units=_LENGTH,
                        shown=("mm", 1e3)),
    "geometry": Range("vertical geometry", "m", hi=0.1, units=_LENGTH, shown=("mm", 1e3)),
    "measurement_load": Range("wheel load", "N", lo=1e4, hi=3e5, warn_lo=3e4, warn_hi=2.5e5,
                              units=(("N", 1.0), ("kN", 1e3), ("t", 9.81e3), ("kg", 9.81)), shown=("kN", 1e-3)),
    "rail_E": Range("Young's modulus of the rail", "Pa", lo=5e10, hi=5e11,
                    units=(("Pa", 1.0), ("MPa", 1e6), ("GPa", 1e9))),
    "rail_I": Range("second moment of area of the rail", "m^4", lo=5e-6, hi=2e-4,
                    units=(("m^4", 1.0), ("cm^4", 1e-8), ("mm^4", 1e-12))),
    "rail_A": Range("cross-section area of the rail", "m^2", lo=2e-3, hi=2e-2,
                    units=(("m^2", 1.0), ("cm^2", 1e-4), ("mm^2", 1e-6))),
    "rail_density": Range("density of the rail", "kg/m^3", lo=2000.0, hi=20000.0,
                          units=(("kg/m^3", 1.0), ("g/cm^3", 1e3))),
    "rail_p": Range("mass-proportional damping of the rail", "1/s", hi=100.0, zero=True),
    "rail_q": Range("stiffness-proportional damping of the rail", "s", hi=1e-2, units=(("s", 1.0), ("ms", 1e-3)),
                    zero=True),
    "car_body_mass": Range("car body mass", "kg", lo=100.0, hi=2e5, units=_MASS),
    "bogie_mass": Range("bogie mass", "kg", lo=10.0, hi=5e4, units=_MASS),
    "wheel_mass": Range("wheel mass", "kg", lo=10.0, hi=1e4, units=_MASS),
    "primary_stiffness": Range("primary suspension stiffness", "N/m", lo=1e4, hi=1e9, units=_SPRING),
    "secondary_stiffness": Range("secondary suspension stiffness", "N/m", lo=1e3, hi=1e9, units=_SPRING),
    "suspension_damping": Range("suspension damping", "N s/m", hi=1e7, units=_DAMPER, zero=True),
    "wheel_radius": Range("wheel radius", "m", lo=0.2, hi=1.0, units=_LENGTH),
    "car_body_pitch_inertia": Range("car body pitch inertia", "kg m^2", lo=10.0, hi=1e10, warn_hi=1e8,
                                    units=(("kg m^2", 1.0), ("t m^2", 1e3))),
    "bogie_pitch_inertia": Range("bogie pitch inertia", "kg m^2", lo=1.0, hi=1e9, warn_hi=1e6,
                                 units=(("kg m^2", 1.0), ("t m^2", 1e3))),
    "bogie_centre_distance": Range("bogie centre distance", "m", lo=1.0, hi=1e3, warn_hi=40.0, units=_LENGTH),
    "wheelbase": Range("bogie wheelbase", "m", lo=0.1, hi=1e3, warn_hi=6.0, units=_LENGTH),
    "car_length": Range("length over buffers", "m", lo=2.0, hi=1e3, warn_hi=60.0, units=_LENGTH),
    "car_gap": Range("gap between cars", "m", hi=200.0, units=_LENGTH),
    "tonnage_per_day": Range("daily tonnage", "kg/day", lo=1e3, hi=2e9,
                             units=(("kg/day", 1.0), ("t/day", 1e3), ("MGT/day", 1e9), ("MGT/year", 1e9 / 365.25)),
                             shown=("MGT/day", 1e-9)),
    "mgt_per_day": Range("daily tonnage", "MGT/day", hi=2.0,
                         units=(("MGT/day", 1.0), ("MGT/year", 1.0 / 365.25), ("t/day", 1e-6))),
    "trains_per_day": Range("trains a day", "1/day", hi=1e4, units=_DAILY),
    "axle_load": Range("axle load", "N", lo=9.81e3, hi=4.905e5,
                       units=(("N", 1.0), ("t", 9.81e3), ("kN", 1e3), ("kg", 9.81)), shown=("t", 1 / 9.81e3)),
    "axle_load_tonnes": Range("axle load", "t", lo=1.0, hi=50.0, units=(("t", 1.0), ("kg", 1e-3), ("kN", 1 / 9.81))),
    "quality_limit": Range("quality limit", "m", lo=1e-5, hi=0.06, warn_lo=5e-5, units=_LENGTH, shown=("mm", 1e3)),
    "tamping_offset": Range("post-tamping offset", "m", lo=1e-6, hi=5e-3, units=_LENGTH, shown=("mm", 1e3),
                             zero=True),
    "tamping_ramp": Range("tamping ramp length", "m", hi=200.0, units=_LENGTH, zero=True),
    "rail_irregularity": Range("rail irregularity", "m", lo=1e-6, hi=1e-2, warn_hi=1e-3, units=_SMALL_LENGTH,
                               shown=("mm", 1e3)),
    "weld_depth": Range("weld depth", "m", lo=1e-6, hi=5e-3, units=_SMALL_LENGTH, shown=("mm", 1e3)),
    "weld_length": Range("weld length", "m", lo=0.01, hi=5.0, units=_LENGTH),
    "max_increment": Range("largest settlement increment of an update", "m", lo=1e-6, hi=1e-3, units=_LENGTH,
                           shown=("mm", 1e3)),
    "wavelength": Range("smoothing wavelength of a geometry", "m", lo=0.1, hi=1000.0,
                        units=(("m", 1.0), ("mm", 1e-3), ("km", 1e3))),
    "fit_tolerance": Range("misfit tolerance of the support fit", "m", hi=1e-3, warn_lo=1e-9, warn_hi=1e-5,
                           units=_SMALL_LENGTH, shown=("mm", 1e3)),
    "settlement_s": Range("settlement parameter s", "mm per pass per kN^alpha", hi=1e-6, warn_lo=1e-11,
                          warn_hi=1e-7),
    "subsection_length": Range("sub-section length", "m", lo=1.0, hi=1e4,
                               units=(("m", 1.0), ("km", 1e3), ("mm", 1e-3))),
    "pad_stiffness": Range("rail pad stiffness per rail seat", "N/m", lo=1e6, warn_lo=1e7, warn_hi=1e10,
                           units=_SPRING),
    "pad_damping": Range("rail pad damping per rail seat", "N s/m", hi=1e7, warn_lo=1e2, warn_hi=2e6, units=_DAMPER,
                         zero=True),
    "sleeper_mass": Range("sleeper mass per rail seat (half a sleeper)", "kg", hi=2000.0, warn_lo=20.0,
                          units=_MASS),
    "bedding_modulus": Range("USP bedding modulus (EN 16730)", "N/mm^3", lo=1e-3, hi=5.0, warn_lo=0.02,
                             warn_hi=1.0, units=(("N/mm^3", 1.0), ("N/cm^3", 1e-3), ("MN/m^3", 1e-3))),
    "bearing_area": Range("bearing area of half a sleeper", "m^2", lo=0.01, hi=2.0, warn_lo=0.1, warn_hi=0.6,
                          units=(("m^2", 1.0), ("cm^2", 1e-4), ("mm^2", 1e-6))),
    "max_offset": Range("largest positional offset between recording runs", "m", lo=0.1, hi=2000.0,
                        units=(("m", 1.0), ("km", 1e3), ("mm", 1e-3))),
    "horizon": Range("horizon", "days", hi=36500.0,
                     units=(("days", 1.0), ("hours", 1 / 24), ("s", 1 / 86400.0))),
}

#: the speeds a study config allows [km/h]: the model's range (slower is a speed in m/s)
CONFIG_SPEED_KMH = (5.0, 500.0)
SPEED_RANGE_TEXT = f"allowed {CONFIG_SPEED_KMH[0]:g} to {CONFIG_SPEED_KMH[1]:g} km/h"


def _num(x: float) -> str:
    return f"{x:.4g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _bound(r: Range, x: float, unit: str, scale: float) -> str:
    """A bound ``x`` [SI] in the entry unit, with the range's ``shown`` unit in brackets."""
    text = f"{_num(x / scale)} {unit}".rstrip()
    if r.shown is not None and r.shown[0] != unit:
        text += f" ({_num(x * r.shown[1])} {r.shown[0]})"
    return text


def _slip(r: Range, v: float, unit: str, scale: float, lo: float | None, hi: float | None) -> str:
    """``"; was it given in km/h?"``: the common unit that brings ``v`` (as given, in ``unit``)
    closest into ``lo``-``hi`` [SI], if it comes closer than ``unit`` itself."""
    def distance(si):
        if si <= 0:
            return math.inf
        d = 0.0
        if lo is not None and si < lo:
            d = math.log(lo / si)
        if hi is not None and si > hi:
            d = math.log(si / hi)
        return d

    best, best_d = None, distance(v * scale)
    for name, factor in r.units:
        if name == unit:
            continue
        d = distance(v * factor)
        if d < best_d - 1e-12:
            best, best_d = name, d
    if best is None:
        return ""
    return f"; was it given {best}?" if best.startswith("per ") else f"; was it given in {best}?"


def judge(quantity: str, value: float, *, unit: str | None = None, scale: float = 1.0):
    """``(kind, text)`` for ``value`` given in ``unit`` (``scale``: its factor to SI): kind
    ``"error"`` (outside ``lo``-``hi``), ``"warning"`` (outside ``warn_lo``-``warn_hi``), or
    None when plausible. ``text`` names the bound and the probable unit mistake, e.g.
    ``"above 150 m/s (540 km/h), the largest plausible speed; was it given in km/h?"``."""
    r = RANGES[quantity]
    unit = r.unit if unit is None else unit
    v = float(value)
    si = v * scale
    if not math.isfinite(si):
        return None
    for kind, lo, hi in (("error", r.lo, r.hi), ("warning", r.warn_lo, r.warn_hi)):
        low = lo is not None and 0 < si < lo
        if low or (hi is not None and si > hi):
            b = _bound(r, lo if low else hi, unit, scale)
            side = ("below", "smallest") if low else ("above", "largest")
            slip = _slip(r, v, unit, scale, lo, hi)
            if kind == "error":
                return kind, f"{side[0]} {b}, the {side[1]} plausible {r.quantity}{slip}"
            return kind, f"{side[0]} {b}, the usual {side[1]} {r.quantity}; check the unit{slip}"
    return None


def typical(values) -> float:
    """The value a unit slip shifts: the median magnitude of the non-zero ``values``."""
    a = np.abs(np.asarray(values, dtype=float)).ravel()
    a = a[np.isfinite(a) & (a > 0)]
    return float(np.median(a)) if a.size else 0.0


def largest(values) -> float:
    """The largest magnitude of ``values`` (0 for none)."""
    a = np.abs(np.asarray(values, dtype=float)).ravel()
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else 0.0


def check(quantity: str, name: str, value, *, unit: str | None = None, what: str = "", stacklevel: int = 3):
    """Refuse (ValueError) or warn about (:class:`PlausibilityWarning`) an implausible ``value``
    of ``quantity`` given in SI as argument ``name``; returns ``value``. ``what`` describes a
    statistic of an array (``"median"``, ``"largest value"``) for the message."""
    if value is None:
        return value
    r = RANGES[quantity]
    u = r.unit if unit is None else unit
    verdict = judge(quantity, value, unit=u)
    if verdict is None:
        return value
    kind, text = verdict
    subject = f"{name} ({what} {float(value):.4g} {u})" if what else f"{name} = {float(value)!r} {u}"
    msg = f"{subject}: {text}" + ("" if "; was it given" in text else f"; the Python API takes SI units ({u})")
    if kind == "error":
        raise ValueError(msg)
    warnings.warn(msg, PlausibilityWarning, stacklevel=stacklevel)
    return value


def markdown_table() -> str:
    """:data:`RANGES` as the Markdown table of docs/theory.md ("Inputs and their plausible ranges")."""
    def b(x, unit):
        return "" if x is None else f"{_num(x)} {unit}"

    rows = ["| quantity | unit | refused below | warned below | warned above | refused above |",
            "| --- | --- | --- | --- | --- | --- |"]
    for key, r in RANGES.items():
        rows.append(f"| {r.quantity} (`{key}`) | {r.unit} | {b(r.lo, r.unit)} | {b(r.warn_lo, r.unit)} | "
                    f"{b(r.warn_hi, r.unit)} | {b(r.hi, r.unit)} |")
    return "\n".join(rows)
