"""Study configuration: one TOML file describes a whole study (``railvti run study.toml``).

Every table is declared once, below, with :mod:`railvti._schema`: each field's type, unit,
range, choices, default and description (the settlement laws' from
:data:`railvti.settlement.LAWS`). From the declarations come the messages (the field as its TOML
path, the value, what is allowed), the normalised values of :meth:`StudyConfig.to_toml`, the
example config (``railvti init-config``, :data:`EXAMPLE_TOML`: its prose in a template, its keys
from the declarations) and the one conversion to SI (:func:`railvti._schema.si`): the config
objects hold SI values only. The functions of this module add the rules between fields. Relative
paths are relative to the config file's folder.

A traffic mix (``[[traffic]]``, :class:`railvti.TrafficMix`) replaces ``[vehicle]``,
``run.speed_kmh`` and ``[traffic]``: rail variants run the whole mix, vehicle variants are
refused, the calibration of ``s`` runs the whole mix. A section of recording-car exports gives
``recordings`` instead of ``file``; ``[forecast]`` and ``[maintenance]`` make a maintenance
forecast. ``railvti run`` without a config file runs :func:`builtin_config`.

A new table is validated here into a field of :class:`StudyConfig` and used in one place of the
pipeline, :func:`railvti.runner.section_result`, which builds every track and runs every loop.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tomli_w

from ._plausible import CONFIG_SPEED_KMH, SPEED_RANGE_TEXT
from ._schema import (REQUIRED, SI, UNITS, Refused, choice, custom, dump, example_lines, finite, flag, hint,
                      meta, number, number_fields, quantity, range_text, show, si, sub, table, text, to_si, unknown,
                      validate)
from ._store import atomic_write
from .contact import shortest_contact_period
from .initialisation import ASSUMED_STIFFNESS_MAX_COV
from .integrator import LEAD_IN_CLEAR, LEAD_OUT, axle_span
from .settlement import LAWS
from .track import Rail
from .traffic import Traffic, TrafficClass, TrafficMix
from .vehicle import Car, Train, Vehicle

__all__ = ["ConfigError", "StudyConfig", "SectionConfig", "SettlementConfig", "VariantConfig", "load_config", "loads",
           "from_dict", "builtin_config", "write_example", "to_si", "UNITS", "EXAMPLE_TOML", "contact_period",
           "RailIrregularityConfig", "PASS_LEAD_IN", "PASS_LEAD_OUT", "TrafficClassConfig", "CAR_PRESETS"]

MIN_SLEEPERS = 20
SECTION_TABLE = "section"


def contact_period(vehicle) -> tuple[float, float]:
    """Period [s] of the wheel on the linearised Hertz contact spring, and that stiffness [N/m]
    (:func:`railvti.contact.contact_period`). A :class:`~railvti.Car` or :class:`~railvti.Train`:
    the shortest period of its wheels (:func:`railvti.contact.shortest_contact_period`)."""
    return shortest_contact_period(vehicle)[0]


class ConfigError(ValueError):
    """The study config cannot be used. ``problems`` lists ``(field, message)``; the string is one
    paragraph naming each field and value."""

    def __init__(self, source, problems):
        self.source = str(source)
        self.problems = list(problems)
        if len(self.problems) == 1:
            text = f"{self.source}: {self.problems[0][1]}"
        else:
            text = f"{self.source}: {len(self.problems)} problems: " + " ".join(
                f"({i}) {m}" for i, (_, m) in enumerate(self.problems, 1))
        super().__init__(text)


# --------------------------------------------------------------------------- config objects
@dataclass(frozen=True)
class SectionConfig:
    """One measured section: its file(s) and how to read them (see :mod:`railvti.io`)."""

    name: str
    file: str                       # as written in the config
    path: Path | None               # resolved (None for measurements given in memory)
    spacing: float | None = None    # [m]
    interpolate_gaps: bool = False
    geometry_files: tuple = ()      # ((day, str as written), ...)
    base_dir: Path = Path(".")
    data: object = field(default=None, compare=False, repr=False)  # a MeasuredSection given in memory
    rail_irregularity: object = None  # RailIrregularityConfig or None
    recordings: tuple = ()          # ((day, file as written, ISO date or None), ...): recording-car exports
    recording_columns: tuple = ()   # ((keyword, value), ...) of railvti.read_recording_section: [measurement]
    synchronise: bool = False       # [measurement] synchronise = true: align the runs (railvti.synchronise)

    @property
    def slug(self) -> str:
        return slugify(self.name)

    def input_files(self) -> list:
        """The measurement files of the section (none for measurements given in memory)."""
        if self.data is not None:
            return []
        runs = self.recording_files() if self.recordings else [self.path] + list(self._geometry_paths().values())
        return runs + self.rail_irregularity_files()

    def rail_irregularity_files(self) -> list:
        """The rail irregularity file of the section, if it has one."""
        irr = self.rail_irregularity
        return [irr.path] if irr is not None and irr.path is not None else []

    def recording_files(self) -> list:
        """The recording-car exports of a section of recordings (resolved paths), by day."""
        return [_path(self.base_dir, f) for _, f, _ in self.recordings]

    def _geometry_paths(self) -> dict:
        return {d: _path(self.base_dir, f) for d, f in self.geometry_files}

    def read(self):
        """The section's :class:`railvti.io.MeasuredSection` (raises MeasurementFileError)."""
        if self.data is not None:
            return self.data
        if self.recordings:
            from .recording import read_recording_section
            return read_recording_section(self.recording_files(), [d for d, _, _ in self.recordings], self.spacing,
                                          name=self.name, interpolate_gaps=self.interpolate_gaps,
                                          dates=[w for _, _, w in self.recordings], **dict(self.recording_columns))
        from .io import read_measurements
        return read_measurements(self.path, self.name, spacing=self.spacing, interpolate_gaps=self.interpolate_gaps,
                                 geometry_files=self._geometry_paths() or None, synchronise=self.synchronise)


@dataclass(frozen=True)
class SettlementConfig:
    """Settlement law and parameters in the law's own units (see :mod:`railvti.settlement`).

    ``s`` is ``None`` for a linear_hettler law to be calibrated (``method``)."""

    law: str = "linear_hettler"
    params: tuple = ()            # ((key, value), ...) in the units of railvti.settlement
    method: str | None = "synchronised"

    @property
    def calibrate(self) -> bool:
        return self.law == "linear_hettler" and dict(self.params).get("s") is None

    @property
    def alpha(self) -> float:
        return float(dict(self.params).get("alpha", 1.6))

    def build(self, s=None):
        """The :class:`railvti.settlement.SettlementLaw` of :data:`railvti.settlement.LAWS`
        (``s``: the calibrated value, or a per-sleeper array, for a linear Hettler law)."""
        p = dict(self.params)
        if self.law == "linear_hettler":
            p["s"] = p.get("s") if s is None else s
            if p["s"] is None:
                raise ValueError("settlement.s is to be calibrated: pass the calibrated s")
        return LAWS[self.law].build(p)


@dataclass(frozen=True)
class VariantConfig:
    """One run of each section: the base (config's rail and vehicle) or a rail/vehicle variant."""

    kind: str            # "base", "rail", "vehicle" or "s_map"
    name: str
    rail: Rail
    vehicle: Vehicle

    @property
    def label(self) -> str:
        """``base``, ``rail-<name>``, ``vehicle-<name>`` or ``s_map`` (file names, result keys)."""
        if self.kind in ("base", "s_map"):
            return self.kind
        return f"{self.kind}-{slugify(self.name)}"


@dataclass(frozen=True)
class TrafficClassConfig:
    """One ``[[traffic]]`` class, SI: its vehicle (a 1/8 car, a car, or cars coupled into a train
    with ``gaps`` [m] between them), ``speed`` [m/s], and ``trains_per_day`` [1/d] or
    ``mgt_per_day`` [MGT/d] with an optional nominal ``axle_load_t`` [t]
    (:class:`railvti.TrafficClass`). ``field`` is the config's name of the table
    (``traffic[i]``), ``car_fields`` that of each car (for messages)."""

    name: str
    field: str
    cars: tuple                      # (Vehicle or Car,) for vehicle = ...; the Cars of cars = [...]
    car_fields: tuple
    train: bool                      # cars = [...]: a Train (also of one car)
    gaps: tuple | None               # [m] between the cars of a train; None: buffers touching
    speed: float
    trains_per_day: float | None = None
    mgt_per_day: float | None = None
    axle_load_t: float | None = None

    @property
    def vehicle(self):
        """The class's :class:`~railvti.Vehicle`, :class:`~railvti.Car` or :class:`~railvti.Train`."""
        if self.train:
            return Train(self.cars, gaps=None if self.gaps is None else list(self.gaps), name=self.name)
        return self.cars[0]

    def build(self) -> TrafficClass:
        """The :class:`railvti.TrafficClass`."""
        return TrafficClass(self.vehicle, self.speed, trains_per_day=self.trains_per_day,
                            mgt_per_day=self.mgt_per_day, axle_load_tonnes=self.axle_load_t, name=self.name)

    def axle_distances(self) -> list:
        """``[(distance [m], config field, what)]`` between neighbouring axles, in order (the
        distances are those of the vehicle's ``axle_offsets``, which the pass uses)."""
        labels = []
        for j, (car, fld) in enumerate(zip(self.cars, self.car_fields)):
            if isinstance(car, Car):
                wb, b = car.wheelbase, car.bogie_centre_distance
                labels += [(f"{fld}.wheelbase_m", f"the wheelbase of {fld}"),
                           (f"{fld}.bogie_centre_distance_m",
                            f"the distance between the bogies' inner axles of {fld} (bogie_centre_distance_m "
                            f"{b:g} m - wheelbase_m {wb:g} m)"),
                           (f"{fld}.wheelbase_m", f"the wheelbase of {fld}")]
            if self.train and j < len(self.cars) - 1:
                what = (f"gaps_m[{j}], between cars[{j}] and cars[{j + 1}]" if self.gaps is not None else
                        f"the gap between cars[{j}] and cars[{j + 1}] (their overhangs: buffers touching)")
                labels.append((f"{self.field}.gaps_m", f"{self.field}: {what}"))
        dist = np.diff(np.asarray(self.vehicle.axle_offsets, float))
        return [(float(d), fld, what) for d, (fld, what) in zip(dist, labels)]


@dataclass(frozen=True)
class StudyConfig:
    """A validated study, SI units. Build with :func:`load_config` or :func:`loads`."""

    name: str
    description: str
    sections: tuple
    rail: Rail
    vehicle: Vehicle | None          # None for a traffic mix ([[traffic]])
    run: SI                          # [run] in SI (speed [m/s], dt, days, updates, max_increment, ...)
    traffic: Traffic | None          # None for a traffic mix
    settlement: SettlementConfig
    measurement_load: float          # [N]
    smoothing: float | None          # [m]
    support_damping: float           # [N s/m]
    variants: tuple                  # VariantConfig of kind rail/vehicle/s_map (the base excluded)
    output: SI                       # [output]: folder (resolved), folder_text, figures, report, markdown
    base_dir: Path = field(default=Path("."), compare=False)
    source: str = field(default="<string>", compare=False)
    values: dict = field(default_factory=dict, compare=False, repr=False)
    warnings: tuple = field(default=(), compare=False, repr=False)
    forecast: SI | None = None       # [forecast] in SI, with its QualityLimits (limits), or None
    maintenance: SI | None = None    # [maintenance] in SI (residual, offset [m], ramp, ...), or None
    supports: str = "linear"         # the support model of every track ([track] supports)
    geometry_band: tuple | None = None  # [m] wavelength band of the recorded geometry, or None
    traffic_classes: tuple = ()      # TrafficClassConfig of [[traffic]]: a traffic mix (then vehicle and
                                     # traffic are None and run.speed is the highest class speed)
    assumed_stiffness: object = None  # AssumedStiffness of [track] assumed_*, for sections without deflection
    two_layer: object = None         # railvti.sleeper.TwoLayer of [track] model = "two-layer", or None
    usp_stiffness: float | None = None  # [N/m] per rail seat of [track.usp] (railvti.sleeper.usp_stiffness)

    @property
    def traffic_mix(self) -> TrafficMix | None:
        """The :class:`railvti.TrafficMix` of ``[[traffic]]``, or None (one vehicle, ``[traffic]``)."""
        return TrafficMix([c.build() for c in self.traffic_classes]) if self.traffic_classes else None

    def loop_inputs(self, variant: VariantConfig | None = None) -> tuple:
        """``(vehicle, speed, traffic)`` of :func:`railvti.simulate` for a variant (default the
        base): the variant's vehicle, ``run.speed`` and the :class:`~railvti.Traffic`, or
        ``(None, None, TrafficMix)`` for a traffic mix."""
        if self.traffic_classes:
            return None, None, self.traffic_mix
        return (self.vehicle if variant is None else variant.vehicle), self.run.speed, self.traffic

    @property
    def first_vehicle(self):
        """The vehicle of a section's first pass: the study's, or the first traffic class's."""
        return self.traffic_classes[0].vehicle if self.traffic_classes else self.vehicle

    @property
    def cycles_per_day(self) -> float:
        """Load cycles (axle passes) per day on each sleeper, of every class of a mix [1/d]."""
        return self.traffic_mix.cycles_per_day if self.traffic_classes else self.traffic.passes_per_day

    @property
    def max_axle_span(self) -> float:
        """The longest distance from a vehicle's first to its last axle in the study [m]."""
        return max([axle_span(c.vehicle) for c in self.traffic_classes], default=0.0)

    @property
    def base_variant(self) -> VariantConfig:
        what = (f"traffic mix ({len(self.traffic_classes)} classes)" if self.traffic_classes
                else self.vehicle.name)
        return VariantConfig("base", f"{self.rail.name} / {what}", self.rail, self.vehicle)

    def all_variants(self) -> list:
        """The base variant first, then the variants that differ from it."""
        out = [self.base_variant]
        for v in self.variants:
            if v.kind == "s_map" or (v.rail, v.vehicle) != (self.rail, self.vehicle):
                out.append(v)
        return out

    def to_toml(self, output: bool = True) -> str:
        """The full config (every default filled in) as TOML text; :func:`loads` reads it back
        (not for sections given in memory, which have no file)."""
        vals = {k: v for k, v in self.values.items() if output or k != "output"}
        return tomli_w.dumps(_drop_none(vals))

    def read_sections(self) -> list:
        """Read and check every section's data (the checks that need the data); raises ConfigError."""
        from .io import MeasurementFileError
        problems, sections = [], []
        for i, sc in enumerate(self.sections):
            where = f"section[{i}] ({sc.name!r})"
            try:
                sec = sc.read()
            except MeasurementFileError as exc:
                problems.append((f"section[{i}].file", f"{where}: {exc}"))
                continue
            n = sec.positions.size
            if n < MIN_SLEEPERS:
                problems.append((f"section[{i}].file", f"{where}: {sc.path}: {n} sleepers; a section needs at "
                                 f"least {MIN_SLEEPERS}"))
                continue
            band = self.geometry_band
            if band is not None and not (band[0] > 2 * sec.spacing and band[1] <= (n - 1) * sec.spacing):
                problems.append(("measurement.geometry_band_m", f"measurement.geometry_band_m = {list(band)} m: "
                                 f"{where} needs a short wavelength above twice its sleeper spacing "
                                 f"({2 * sec.spacing:.4g} m) and a long one within its length "
                                 f"({(n - 1) * sec.spacing:.4g} m)"))
            if self.smoothing is not None and self.smoothing <= 2 * sec.spacing:
                problems.append(("measurement.smoothing_m", f"measurement.smoothing_m = {show(self.smoothing)} m: "
                                 f"must be longer than twice the sleeper spacing of {where} "
                                 f"({2 * sec.spacing:.4g} m), or false for no smoothing"))
            if self.settlement.calibrate and sec.days.size < 2:
                problems.append(("settlement.s", f"settlement.s = 'calibrate': {where} has {sec.days.size} "
                                 f"geometry run; calibration needs at least 2 runs per section (or give s)"))
            if self.run.days is None and sec.days.size < 2:
                problems.append(("run.days", f"run.days = 'measurements': {where} has a single geometry run, "
                                 "so there is no later day to predict; give run.days (a horizon in days)"))
            L = self.run.subsection_length
            if self.forecast is not None and n < int(round(L / sec.spacing)):
                problems.append(("run.subsection_length_m", f"run.subsection_length_m = {L:g} m: {where} is "
                                 f"{n * sec.spacing:.4g} m long, shorter than one sub-section, so its forecast "
                                 "has no sub-section to judge against the limits; give a sub-section length "
                                 "within the section"))
            for c in self.traffic_classes:  # the first axles closer than a sleeper bay (each axle one load cycle)
                for d, fld, what in [a for a in c.axle_distances() if a[0] < sec.spacing][:1]:
                    problems.append((fld, f"{fld}: {what} is {d:.4g} m, shorter than the sleeper bay of {where} "
                                          f"({sec.spacing:g} m); neighbouring axles must be at least one sleeper "
                                          "spacing apart"))
            if sec.deflection is None and self.assumed_stiffness is None:
                problems.append((f"section[{i}].file", f"{where}: the measurements have no 'deflection_mm' column, so "
                                 "the support stiffness is unknown; give [track] assumed_stiffness_kN_per_mm (1-2000 "
                                 "kN/mm) or assumed_deflection_mm (0.01-50 mm under the measurement load), optionally "
                                 "assumed_stiffness_cov"))
            sections.append(sec)
        if problems:
            raise ConfigError(self.source, problems)
        return sections

    def rail_irregularities(self, sections, span: float | None = None) -> list:
        """Build every section's rail irregularity from the config (None for a section without),
        in track coordinates, and check it against the data: a file must be readable (no NaN,
        increasing positions) and cover the wheel range of every pass, from 30 m + ``span``
        before the first sleeper to 6 m + ``span`` after the last, ``span`` [m] being the
        longest first-to-last axle distance of the study's vehicles (default
        :attr:`max_axle_span`: 0 for the 1/8 car, the longest train of a traffic mix).
        ``sections``: :meth:`read_sections`. Raises ConfigError naming the field; the
        plausibility warning of a profile (rms of several mm in 0.1-3 m) is a RuntimeWarning
        naming the field."""
        import warnings

        from .io import MeasurementFileError
        problems, out = [], []
        vehicle = None
        if span is None and self.max_axle_span > 0:
            c = max(self.traffic_classes, key=lambda c: axle_span(c.vehicle))
            vehicle = f"{c.field} ({c.name!r})"  # the class of the longest axle span
        for i, (sc, sec) in enumerate(zip(self.sections, sections)):
            irr, where = sc.rail_irregularity, f"section[{i}] ({sc.name!r})"
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    out.append(irr and irr.build(sec, self.max_axle_span if span is None else span, vehicle))
            except (MeasurementFileError, ValueError) as exc:
                problems.append((f"{irr.field}.file" if irr.file is not None else irr.field,
                                 f"{irr.describe()} ({where}): {exc}"))
                out.append(None)
                continue
            for w in caught:
                warnings.warn(f"{irr.describe()} ({where}): {w.message}", RuntimeWarning, stacklevel=2)
        if problems:
            raise ConfigError(self.source, problems)
        return out


def slugify(name: str) -> str:
    """A file-name-safe form of a name (letters, digits, '.', '_', '-')."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name).strip()).strip("._-")
    return s or "x"


# --------------------------------------------------------------------------- track model: supports, rail irregularity
# [track] supports and the [rail_irregularity] table (for every section) or a section's own
# [section.rail_irregularity] table (for that section; it replaces the study-wide one).
RAIL_IRREGULARITY_TABLE = "rail_irregularity"
#: wheel range of a pass of the 1/8 car [m]: lead-in before the first sleeper, lead-out after the
#: last (the defaults of railvti.simulate_pass, which the study never changes; a vehicle with
#: several axles adds its axle span to both, see railvti.integrator.wheel_range)
PASS_LEAD_IN, PASS_LEAD_OUT = LEAD_IN_CLEAR, LEAD_OUT


@dataclass(frozen=True)
class RailIrregularityConfig:
    """The rail irregularity of one section: a file, or a spectrum realisation, plus welds (SI).

    Positions of a file and ``first`` of the welds are in the chainage of the section's
    measurement file (``position_m``); :meth:`build` returns the profile in the coordinates of
    the section's track (0 = first sleeper). ``field`` is the config's name of the table.
    """

    field: str
    file: str | None = None
    path: Path | None = None
    spectrum: str | None = None
    level: object = None             # "low"/"high" (german) or the coefficient A [rad^2] (sato)
    band: tuple = (0.1, 3.0)         # [m]
    rms: float | None = None         # [m]
    seed: int = 0
    sample_spacing: float = 0.01     # [m]
    welds: tuple = ()

    def describe(self) -> str:
        """The config's words for this profile (for messages)."""
        if self.file is not None:
            return f"{self.field}.file = {self.file!r}"
        if self.spectrum is not None:
            what = f"{self.field}.rms_mm = {self.rms * 1e3:g} mm" if self.rms is not None else self.field
            return f"{what} (spectrum {self.spectrum!r}, seed {self.seed})"
        return f"{self.field}.welds"

    def build(self, measured, span: float = 0.0, vehicle: str | None = None):
        """The section's :class:`~railvti.RailIrregularity` in track coordinates
        (:func:`railvti.rail_irregularity.section_rail_irregularity`)."""
        from .rail_irregularity import section_rail_irregularity
        spectrum = None if self.spectrum is None else dict(spectrum=self.spectrum, level=self.level, band=self.band,
                                                             rms=self.rms, seed=self.seed)
        return section_rail_irregularity(measured, span, file=self.path, spectrum=spectrum, vehicle=vehicle,
                                         welds=[vars(w) for w in self.welds], sample_spacing=self.sample_spacing)


# --------------------------------------------------------------------------- field checks of their own form
def _bounded(v, unit, lo, hi, lo_incl=False, what="a number"):
    """``v`` a finite number within ``lo``-``hi``, or Refused with the range."""
    rng = range_text(lo, hi, unit, lo_incl)
    x = finite(v)
    if x is None:
        raise Refused(f"must be {what} in {unit} ({rng})")
    if not ((x >= lo if lo_incl else x > lo) and (hi is None or x <= hi)):
        raise Refused(f"outside the allowed range ({rng})", at=f" = {show(x)} {unit}: ")
    return x


def _speed_kmh(v):
    """:data:`railvti._plausible.CONFIG_SPEED_KMH` (5 to 500 km/h); below it, a speed in m/s."""
    lo, hi = CONFIG_SPEED_KMH
    x = finite(v)
    if x is None:
        raise Refused(f"must be a number in km/h ({SPEED_RANGE_TEXT})")
    at = f" = {show(x)} km/h: "
    if x <= 0:
        raise Refused(f"the speed must be positive ({SPEED_RANGE_TEXT})", at)
    if x < lo:
        raise Refused(f"below {lo:g} km/h this looks like a speed in m/s ({x:g} m/s = {x * 3.6:.4g} km/h); give "
                      f"the speed in km/h ({SPEED_RANGE_TEXT})", at)
    if x > hi:
        raise Refused(f"above {hi:g} km/h, outside the model's range ({SPEED_RANGE_TEXT})", at)
    return x


def _word_or_number(words: tuple, unit: str, hi: float, text: str, lists=None):
    """A field that is one of the texts ``words`` (``text``: what is allowed, for another text),
    a number in ``unit`` > 0 and <= ``hi``, or a list checked by ``lists``."""
    def check(v):
        if isinstance(v, str):
            if v not in words:
                raise Refused(text + hint(v, words))
            return v
        return lists(v) if lists is not None and isinstance(v, list) else _bounded(v, unit, 0.0, hi)
    return check


def _day_list(v):
    bad = [d for d in v if finite(d) is None or not 0 <= d <= 36500]
    if not v or bad:
        raise Refused("a list of days must hold numbers >= 0 and <= 36500 d"
                      + (f" ({bad[0]!r} is not)" if bad else " (it is empty)"))
    dd = _increasing([float(d) for d in v], "days")
    if dd[-1] <= 0:
        raise Refused("needs a day > 0 d")
    return dd


def _smoothing(v):
    if v is False:
        return v
    if v is True:
        raise Refused("give a wavelength in m (> 0 and <= 200 m) or false for no smoothing", " = true: ")
    return _bounded(v, "m", 0.0, 200.0)


def _pair(lo, hi, what):
    """Two numbers ``[a, b]`` with ``lo < a < b <= hi`` (a wavelength band, percentiles)."""
    def check(v):
        ok = isinstance(v, list) and len(v) == 2 and all(finite(b) is not None for b in v)
        if not ok or not (lo < v[0] < v[1] <= hi if lo is not None else 0 <= v[0] < v[1] <= hi):
            raise Refused(what)
        return [float(b) for b in v]
    return check


def _or_false(check):
    return lambda v: v if v is False else check(v)


def _no_traffic(unit, hi):
    """``trains_per_day`` / ``mgt_per_day`` of a class: > 0 (a class with no traffic is refused)."""
    def check(v):
        if finite(v) == 0:
            raise Refused(f"a class with no traffic; give a value > 0 and <= {hi:g} {unit}, or remove the class",
                          f" = 0 {unit}: ")
        return _bounded(v, unit, 0.0, None)
    return check


def _gaps(v):
    if not (isinstance(v, list) and all(finite(x) is not None and 0 < x <= 200 for x in v)):
        raise Refused("the distance from the last axle of each car to the first axle of the next, a list of "
                      "numbers in m (> 0 and <= 200 m)")
    return [float(x) for x in v]


def _seed(v):
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**63:
        raise Refused("must be a whole number >= 0 (the same seed gives the same profile on every machine)")
    return v


def _geometry_files(v):
    if not isinstance(v, dict):
        raise Refused("must be a table { \"0\" = \"day0.csv\", \"21\" = \"day21.csv\" } (day = file)")
    out = []
    for day, f in v.items():
        try:
            d = float(day)
        except ValueError:
            d = float("nan")
        if not (math.isfinite(d) and d >= 0):
            raise Refused(f"key {day!r} must be a day number >= 0", ": ")
        if not isinstance(f, str) or not f.strip():
            raise Refused("must be a file name", f".{day} = {show(f)}: ")
        out.append((d, f))
    return tuple(sorted(out))


def _columns(one: bool, pair: bool, text: str):
    """A column name (``one``) or a pair of names (``pair``) of a recording-car export."""
    def check(v):
        if one and isinstance(v, str) and v.strip() or pair and isinstance(v, list) and len(v) == 2 and all(
                isinstance(c, str) and c.strip() for c in v):
            return v
        raise Refused(text)
    return check


def _tamping_days(v):
    if not isinstance(v, list):
        raise Refused("a list of days, e.g. [3650, 7300]")
    for i, d in enumerate(v):
        if finite(d) is None or d <= 0:
            raise Refused("a tamping day must be a number of days > 0", f"[{i}] = {show(d)}: ")
    return _increasing([float(d) for d in v], "tamping days")


def _increasing(days: list, what: str) -> list:
    for i in range(1, len(days)):
        if days[i] <= days[i - 1]:
            raise Refused(f"{what} must be strictly increasing (previous {days[i - 1]!r} d)",
                          f"[{i}] = {days[i]!r} d: ")
    return days


def _any(v):
    return v


def _choice_key(s: str) -> str:
    return re.sub(r"[^a-z0-9]", "", s.lower())


# --------------------------------------------------------------------------- the tables, declared
STUDY = table("study", name=text("railvti study"), description=text("", empty=True))
OUTPUT = table("output", folder=text("railvti-output", doc="NetCDF results, CSV tables, PNG figures, report.html"),
               figures=flag(True), report=flag(True), markdown=flag(False, doc="the tables also as Markdown (.md)"))
TRAFFIC = table("traffic", mgt_per_day=quantity("mgt_per_day", "MGT/day", REQUIRED, doc="gross traffic"),
                axle_load_t=quantity("axle_load_tonnes", "t", 21.0, scale=1.0,
                                     doc="axle load [t]; one pass = one axle"))
_BAND = ("must be two wavelengths [short, long] in m with 0 < short < long <= 1000 m (e.g. [3.0, 25.0] for "
         "recordings filtered to EN 13848 D1), or false")
_POSITION = ("give the chainage column, e.g. \"position_m\" or \"chainage_km\" (the unit at the end of the name), "
             "or a kilometre and a metre column, [\"km\", \"m\"]")
_RECORDING_KEYS = ("position_columns", "level_column", "rail_columns")
MEASUREMENT = table(
    "measurement",
    position_columns=custom(None, _columns(True, True, _POSITION), "a column name or [km, m]", doc=(
        "the chainage: [\"km\", \"m\"] (kilometre and metre columns), or one column whose name ends in its unit: "
        "\"position_m\", \"chainage_km\"")),
    level_column=custom(None, _columns(True, False, "give the level column (e.g. \"geometry_mm\", \"left_mm\") or "
                                                     "\"mean\" (of measurement.rail_columns)"), "a column name",
                        doc="the loaded level [mm if the name ends in _mm]: one column (\"left_mm\"), or"),
    rail_columns=custom(None, _columns(False, True, "give the left and the right rail's level columns, e.g. "
                                                    "[\"left_mm\", \"right_mm\"]"), "[left, right] column names",
                        doc="\"mean\" of the left and the right rail's columns (default: the one pair of columns "
                            "whose names differ only by \"left\" / \"right\")"),
    load_kN=quantity("measurement_load", "kN", 103.0, doc="wheel load of the deflection and geometry measurements"),
    smoothing_m=custom(3.0, _smoothing, "a number in m, > 0 and <= 200 m, or false",
                       doc="treat measured geometry waves shorter than this as noise [m]; false = none"),
    geometry_band_m=custom(False, _or_false(_pair(0.0, 1000.0, _BAND)), "[short, long] in m, or false",
                           doc="the recordings are filtered to this band [m] (EN 13848 D1); the model's geometry is "
                               "filtered the same way where it is compared with them; false = none"),
    synchronise=flag(None, doc="align each section's runs with its first (odometer offset, scale, jumps: "
                               "railvti.synchronise); recordings are synchronised unless false"))
_ASSUMED = dict(
    assumed_stiffness_kN_per_mm=number(None, "kN/mm", 1.0, 2000.0, lo_incl=True,
                                       doc="support stiffness per sleeper [kN/mm], 1-2000"),
    assumed_deflection_mm=number(None, "mm", 0.01, 50.0, lo_incl=True,
                                 doc="or the deflection under the measurement load [mm], 0.01-50"),
    assumed_stiffness_cov=number(0.0, "1", 0.0, ASSUMED_STIFFNESS_MAX_COV, lo_incl=True,
                                 doc="its scatter from sleeper to sleeper [-], 0-2 (the band draws it)"),
    assumed_stiffness_correlation_length_m=number(0.0, "m", 0.0, 1e4, lo_incl=True))
USP = table("usp", bedding_modulus_N_per_mm3=number(REQUIRED, "N/mm^3", 0.0, 5.0),
            bearing_area_m2=number(REQUIRED, "m^2", 0.0, 2.0))
_TWO_LAYER = dict(
    model=choice("single-layer", {"single-layer": "the paper's support",
                                  "two-layer": "rail pad, sleeper mass, the layer below the sleeper"}),
    pad_stiffness_MN_per_m=number(200.0, "MN/m", 1.0, 10000.0), pad_damping_kNs_per_m=number(
        28.0, "kN s/m", 0.0, 10000.0, lo_incl=True), sleeper_mass_kg=number(140.0, "kg", 0.0, 1000.0),
    usp=sub(USP))
TRACK = table(
    "track", support_damping_kNs_per_m=quantity("support_damping", "kN s/m", 50.0,
                                                doc="damping of each rail-seat support"),
    supports=choice("linear", {"linear": "the paper's spring-damper, which also pulls",
                               "tensionless": "pushes only, a lifted sleeper is free"},
                    doc="\"linear\" (the paper's spring-damper) or \"tensionless\" (pushes, never pulls)"),
    **_ASSUMED, **_TWO_LAYER)
RUN = table(
    "run", speed_kmh=custom(100.0, _speed_kmh, f"a number in km/h, {SPEED_RANGE_TEXT}",
                            doc="vehicle speed [km/h] (5-500)", unit="km/h"),
    dt_s=number(1e-4, "s", 1e-6, 1e-2, lo_incl=True, doc="time step of a pass [s]; must resolve the wheel-rail "
                                                         "contact (about 3e-4 s or less)"),
    days=custom("measurements", _word_or_number(("measurements",), "days", 36500.0, (
        "must be 'measurements', a horizon in days (> 0 and <= 36500 d) or a list of increasing days"), _day_list),
                "'measurements', a horizon in days or a list of days",
                doc="output days: \"measurements\", a horizon (e.g. 350) or a list [0, 100, 350]"),
    updates=custom("days", _word_or_number(("days", "auto"), "days", 3650.0, (
        "allowed 'days' (one update per output interval), 'auto' (adaptive, bounded by max_increment_mm) or a "
        "number of days (> 0 and <= 3650 d)")), "'days', 'auto' or a number of days",
                   doc="\"days\": one settlement update per output interval (the paper's way); \"auto\": adaptive, "
                       "at most max_increment_mm per update; or a number of days"),
    max_increment_mm=quantity("max_increment", "mm", 0.05,
                              doc="largest settlement of a sleeper in one \"auto\" update"),
    subsection_length_m=number(200.0, "m", 1.0, 10000.0, lo_incl=True,
                               doc="length of the sub-sections of the quality ranges"))
SECTION = table("section", name=text(), file=text(REQUIRED), spacing_m=number(
    None, "m", 0.3, 1.5, lo_incl=True, doc="sleeper grid [m]; default: the median step of position_m"),
                interpolate_gaps=flag(False, doc="true: bridge steps > 1.5 spacings by linear interpolation"),
                geometry_files=custom((), _geometry_files, "a table day = file"),
                rail_irregularity=custom(None, _any, "a table"))
RECORDING = table("recording", file=text(REQUIRED), date=custom(None, _any, "a date"),
                  day=number(None, "d", 0.0, 1e5, lo_incl=True))
RECORDING_SECTION = table("section", name=text(), recordings=sub(RECORDING, REQUIRED, many=True, what=(
    "a list of tables [{ file = \"run1.csv\", date = \"2017-01-10\" }, ...], one per run")),
                          spacing_m=number(REQUIRED, "m", 0.3, 1.5, lo_incl=True), interpolate_gaps=flag(False),
                          rail_irregularity=custom(None, _any, "a table"))
WELDS = table("welds", spacing_m=number(REQUIRED, "m", 0.0, 10000.0), depth_mm=quantity("weld_depth", "mm", REQUIRED),
              length_m=quantity("weld_length", "m", REQUIRED),
              kind=choice("dip", {"dip": "below the rail surface", "peak": "a crown above it"},
                          doc="\"peak\" (a crown) or \"dip\""),
              first_m=number(None, "m", -1e7, 1e7))
RAIL_IRREGULARITY = table(
    "rail_irregularity", file=text(),
    spectrum=choice(None, {"german": "Claus & Schiehlen 1998, extrapolated below 3 m",
                           "sato": "Sato 1977, give coefficient_rad2"},
                    doc="\"german\" (level = \"low\" | \"high\") or \"sato\" (coefficient_rad2 = ...)"),
    level=custom(None, _any, "'low' or 'high'"), coefficient_rad2=number(None, "rad^2", 0.0, 1e-5),
    band_m=custom([0.1, 3.0], _pair(0.0, 25.0, "must be two wavelengths [short, long] in m with 0 < short < long "
                                               "<= 25 m (default [0.1, 3.0])"), "[short, long] in m",
                  doc="wavelengths [m]"),
    rms_mm=quantity("rail_irregularity", "mm", doc="optional: rescale the profile to this rms"),
    seed=custom(0, _seed, "a whole number >= 0", doc="section i (0, 1, ...) gets the realisation of seed + i"),
    sample_spacing_m=number(0.01, "m", 0.0, 0.05), welds=sub(WELDS, many=True, one=True))
RAIL_PRESETS = {"uic60": ("UIC60", Rail.uic60), "raila": ("rail_a", Rail.rail_a), "railb": ("rail_b", Rail.rail_b)}
VEHICLE_PRESETS = {"locomotive": ("locomotive", Vehicle.locomotive), "vehiclea": ("vehicle_a", Vehicle.vehicle_a),
                   "vehicleb": ("vehicle_b", Vehicle.vehicle_b)}
#: the four-axle cars (:class:`railvti.Car`) of a traffic class, alone or coupled into a train
CAR_PRESETS = {"locomotivecar": ("locomotive_car", Car.locomotive), "coach": ("coach", Car.coach),
               "freightwagon": ("freight_wagon", Car.freight_wagon),
               "highspeedemu": ("high_speed_emu", Car.high_speed_emu)}
# the ranges are those of the API, railvti._plausible.RANGES; attr: the Rail / Vehicle / Car attribute
_RAIL = dict(E_Pa=quantity("rail_E", "Pa", attr="E"), I_m4=quantity("rail_I", "m^4", attr="I"),
             A_m2=quantity("rail_A", "m^2", attr="A"),
             density_kg_m3=quantity("rail_density", "kg/m^3", attr="density"),
             damping_p_per_s=quantity("rail_p", "1/s", attr="p"), damping_q_s=quantity("rail_q", "s", attr="q"))
_VEHICLE = dict(
    car_body_mass_kg=quantity("car_body_mass", "kg", attr="car_body_mass"),
    bogie_mass_kg=quantity("bogie_mass", "kg", attr="bogie_mass"),
    wheel_mass_kg=quantity("wheel_mass", "kg", attr="wheel_mass"),
    primary_stiffness_N_per_m=quantity("primary_stiffness", "N/m", attr="primary_stiffness"),
    primary_damping_Ns_per_m=quantity("suspension_damping", "N s/m", attr="primary_damping"),
    secondary_stiffness_N_per_m=quantity("secondary_stiffness", "N/m", attr="secondary_stiffness"),
    secondary_damping_Ns_per_m=quantity("suspension_damping", "N s/m", attr="secondary_damping"),
    wheel_radius_m=quantity("wheel_radius", "m", attr="wheel_radius"))
# the half car on one rail (see railvti.Car): the 1/8 car's masses, suspension and wheel, the pitch
# inertias and the geometry
_CAR = dict(
    _VEHICLE,
    car_body_pitch_inertia_kg_m2=quantity("car_body_pitch_inertia", "kg m^2", attr="car_body_pitch_inertia"),
    bogie_pitch_inertia_kg_m2=quantity("bogie_pitch_inertia", "kg m^2", attr="bogie_pitch_inertia"),
    bogie_centre_distance_m=quantity("bogie_centre_distance", "m", attr="bogie_centre_distance"),
    wheelbase_m=quantity("wheelbase", "m", attr="wheelbase"), length_m=quantity("car_length", "m", attr="length"))
_COMPONENT = dict(preset=custom(None, _any, "a preset name"), name=text())
RAIL_TABLE = table("rail", **_COMPONENT, **_RAIL)
VEHICLE_TABLE = table("vehicle", **_COMPONENT, **_VEHICLE)
CAR_TABLE = table("car", **_COMPONENT, **_CAR)
_PRESETS = {"rail": (RAIL_PRESETS, RAIL_TABLE, Rail), "vehicle": (VEHICLE_PRESETS, VEHICLE_TABLE, Vehicle),
            "car": (CAR_PRESETS, CAR_TABLE, Car)}
TRAFFIC_CLASS = table(
    "traffic_class", name=text(), vehicle=custom(None, _any, "a preset or a table", doc=(
        "one vehicle: a preset, or a table of a preset and the parameters it changes (those of [vehicle] for a 1/8 "
        "car)")), cars=custom(None, _any, "a list of cars", doc="a train, from the front (four-axle cars)"),
    gaps_m=custom(None, _gaps, "a list of numbers in m",
                  doc="last axle of a car to the first of the next [m]; default: buffers touching"),
    speed_kmh=custom(REQUIRED, _speed_kmh, f"a number in km/h, {SPEED_RANGE_TEXT}", unit="km/h", doc="(5-500)"),
    trains_per_day=custom(None, _no_traffic("1/d", 1e4), "a number in 1/d", unit="1/d", quantity="trains_per_day",
                          doc="or mgt_per_day (the train's own mass converts it to trains)"),
    mgt_per_day=custom(None, _no_traffic("MGT/day", 2.0), "a number in MGT/day", unit="MGT/day",
                       quantity="mgt_per_day", doc="gross tonnage [MGT/day] ..."),
    axle_load_t=quantity("axle_load_tonnes", "t", scale=1.0, doc="... converted with this nominal axle load [t] "
                                                                 "(optional)"))
_LIMIT_KEYS = {f"{lv}_{ix}_mm": (lv, ix) for lv in ("alert", "intervention", "immediate_action")
               for ix in ("sigma", "peak")}
FORECAST = table(
    "forecast", years=number(REQUIRED, "years", 0.0, 100.0, doc="horizon [years of 365.25 days]"),
    output_interval_days=number(30.0, "days", 0.0, 3650.0, doc="output (and, with run.updates = \"days\", "
                                                               "settlement update) interval [days]"),
    speed_class=custom("auto", _any, "a speed class or 'auto'",
                       doc="EN 13848-5 class of run.speed_kmh, or \"V<=80\", \"80<V<=120\", ..."),
    limit_bound=choice("lower", {"lower": "the strict end of the standard's ranges", "upper": "the lenient end"},
                       doc="the strict end of the standard's alert/intervention ranges (\"upper\": lenient)"),
    **{k: quantity("quality_limit", "mm") for k in _LIMIT_KEYS},
    band_realisations=number(0.0, "1", 0.0, 1000.0, lo_incl=True, integer=True, doc=(
        "an uncertainty band of the crossing days: this many more runs per section with s drawn around the "
        "calibrated value (its standard uncertainty)")),
    band_seed=number(1.0, "1", 0.0, 2.0 ** 63, lo_incl=True, integer=True),
    band_percentiles=custom([5.0, 95.0], _pair(None, 100.0, "two percentiles in % with 0 <= low < high <= 100, "
                                                            "e.g. [5, 95]"), "[low, high] in %"),
    band_relative_std=number(None, "1", 0.0, 10.0, lo_incl=True),
    band_settlement_cov=number(0.0, "1", 0.0, 5.0, lo_incl=True),
    band_correlation_length_m=number(0.0, "m", 0.0, 1e4, lo_incl=True), extrapolate=flag(False),
    limit_set=choice("en13848_5", {"en13848_5": "the shipped EN 13848-5 set",
                                   "trafikverket": "Trafikverket TRVINFRA-00013, speed classes H0-H5"}),
    stop_when_invalid=flag(False), allow_ill_posed_calibration=flag(False))
_ILL_POSED = "allow_ill_posed_calibration"
_RESIDUAL = ("the post-tamping residual is the fraction of the D1 standard deviation before tamping that remains, "
             "sigma_after = residual_offset_mm + residual * sigma_before")
MAINTENANCE = table(
    "maintenance", tamping_days=custom([], _tamping_days, "a list of days", doc="planned tampings [days]"),
    automatic=flag(True, doc="tamp a sub-section when it reaches the intervention limit"),
    strategy=choice("subsection", {"subsection": "the sub-sections concerned alone", "section": "the whole section"},
                    doc="or \"section\": the whole section at once"),
    residual=number(REQUIRED, "1", 0.0, 1.0, doc="after tamping: sigma_after = residual_offset_mm + residual * "
                                                 "sigma_before, (0, 1];"),
    residual_offset_mm=quantity("tamping_offset", "mm", 0.0, attr="offset",
                                doc="these are your track's and tamping machine's: there is no default"),
    ramp_m=number(10.0, "m", 0.0, 200.0, lo_incl=True, doc="length of the run-in between a tamped and an untamped "
                                                           "sub-section"))
_TABLES = {"study": STUDY, "section": SECTION, "measurement": MEASUREMENT, "track": TRACK,
           "rail_irregularity": RAIL_IRREGULARITY, "rail": RAIL_TABLE, "vehicle": VEHICLE_TABLE, "run": RUN,
           "traffic": TRAFFIC, "settlement": None, "variants": None, "output": OUTPUT, "forecast": FORECAST,
           "maintenance": MAINTENANCE}


# --------------------------------------------------------------------------- validation
class _Checker:
    def __init__(self):
        self.problems: list[tuple[str, str]] = []
        self.warnings: list[str] = []

    def error(self, fld, msg):
        self.problems.append((fld, msg))

    def bad(self, fld, value, text):
        """A problem of field ``fld`` with ``value``: "fld = value: text"."""
        self.problems.append((fld, f"{fld} = {show(value)}: {text}"))

    def say(self, fld, text):
        """A problem of field ``fld``: "fld: text"."""
        self.problems.append((fld, f"{fld}: {text}"))

    def unique(self, seen: dict, name: str, fld: str, label: str, text: str) -> bool:
        """``name`` (at ``label``) differs, as a file name, from those ``seen``; ``text.format(label
        of the other)`` says so otherwise."""
        other = seen.setdefault(slugify(name), label)
        if other != label:
            self.bad(fld, name, text.format(other))
        return other == label

    def file(self, fld, base_dir: Path, file: str, shown: str | None = None) -> Path:
        """The path of ``file``; noted if it is not a file."""
        path = _path(base_dir, file)
        if not _is_file(path):
            self.error(fld, f"{shown or fld} = {file!r}: file not found ({path})")
        return path

    def table(self, doc: dict, name: str) -> dict:
        t = doc.get(name, {})
        if not isinstance(t, dict):
            self.error(name, f"{name} = {show(t)}: must be a table ([{name}] with keys below it)")
            return {}
        return t

    def check(self, model, raw: dict, prefix: str):
        """``raw`` as the declared table ``model`` (None, the problems noted, if it is not one)."""
        return validate(model, raw, prefix, self.problems, self.warnings)


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):
        return False


def _path(base_dir: Path, file: str) -> Path:
    return Path(file) if Path(file).is_absolute() else base_dir / file


def _component(ck: _Checker, t, prefix, kind, default=None):
    """(Rail, Vehicle or Car, normalised values) from a preset name or a table like [rail]/[vehicle]."""
    presets, model, cls = _PRESETS[kind]
    t = {"preset": t} if isinstance(t, str) else t
    if not isinstance(t, dict):
        ck.bad(prefix, t, f"must be a {kind} preset name or a table")
        return None, None
    preset = t.get("preset", default)
    known = isinstance(preset, str) and _choice_key(preset) in presets
    if not known:
        ck.bad(f"{prefix}.preset", preset, f"unknown {kind}; allowed: {_presets_text(presets)}"
               + hint(preset, [v[0] for v in presets.values()]))
    given = ck.check(model, t, prefix)
    if not known or given is None:
        return None, None
    label, make = presets[_choice_key(preset)]
    base, fields = make(), number_fields(model)
    kw = {a: to_si(getattr(given, k), u) for k, (a, u) in fields.items() if getattr(given, k) is not None}
    merged = {**{a: getattr(base, a) for a, _ in fields.values()}, **kw}
    if cls is Car and not _car_geometry_ok(ck, prefix, merged):
        return None, None
    try:
        obj = cls(**merged, name=given.name or (base.name if not kw else f"{base.name} (modified)"))
    except ValueError as exc:
        ck.say(prefix, exc)
        return None, None
    return obj, {"preset": label, "name": obj.name, **{k: getattr(obj, a) / UNITS[u] for k, (a, u) in fields.items()}}


def _car_geometry_ok(ck: _Checker, prefix, a) -> bool:
    """The geometry of a car: the bogies' axles do not overlap, the buffers are beyond the axles."""
    b, wb, length = a["bogie_centre_distance"], a["wheelbase"], a["length"]
    if wb >= b:
        ck.error(f"{prefix}.wheelbase_m", f"{prefix}.wheelbase_m = {wb:g} m: must be shorter than "
                                          f"bogie_centre_distance_m = {b:g} m (the bogies would overlap)")
        return False
    if length <= b + wb:
        ck.error(f"{prefix}.length_m", f"{prefix}.length_m = {length:g} m: the length over buffers must exceed the "
                                       f"distance between the outer axles, bogie_centre_distance_m + wheelbase_m "
                                       f"= {b + wb:g} m")
        return False
    return True


def _presets_text(presets) -> str:
    return ", ".join(repr(v[0]) for v in presets.values())


def _class_vehicle(ck: _Checker, item, prefix: str, cars_only: bool = False):
    """A traffic class's vehicle (or a car of its train): a preset name, or a table of a preset
    and the parameters it changes (those of [vehicle] for the 1/8-car presets, those of a
    :class:`railvti.Car` for the car presets). ``(Vehicle or Car, normalised values)``."""
    t = {"preset": item} if isinstance(item, str) else item
    allowed = (f"the four-axle cars {_presets_text(CAR_PRESETS)}" if cars_only else
               f"the 1/8 cars {_presets_text(VEHICLE_PRESETS)} or the four-axle cars {_presets_text(CAR_PRESETS)}")
    if not isinstance(t, dict):
        ck.bad(prefix, item, f"must be a preset name ({allowed}) or a table with preset = ... and the parameters "
                             "it changes")
        return None, None
    if "preset" not in t:
        ck.error(f"{prefix}.preset", f"{prefix}.preset is required: the preset that the parameters of the table "
                                     f"change ({allowed})")
        return None, None
    key = _choice_key(t["preset"]) if isinstance(t["preset"], str) else None
    kind = "car" if key in CAR_PRESETS else "vehicle" if key in VEHICLE_PRESETS else None
    if kind == "car" or kind == "vehicle" and not cars_only:
        return _component(ck, t, prefix, kind)
    names = [v[0] for v in CAR_PRESETS.values()] + ([] if cars_only else [v[0] for v in VEHICLE_PRESETS.values()])
    ck.bad(f"{prefix}.preset", t["preset"], "a 1/8 car has one axle and cannot be coupled into a train; the cars "
           f"of a train are {allowed}" if kind else f"unknown vehicle; allowed: {allowed}" + hint(t["preset"], names))
    return None, None


def _traffic_classes(ck: _Checker, raw) -> tuple[tuple, list]:
    """``[[traffic]]``: the classes of a traffic mix (TrafficClassConfig) and their values."""
    if not raw or not all(isinstance(t, dict) for t in raw):
        ck.bad("traffic", raw, "a traffic mix is one or more [[traffic]] tables (name, vehicle or cars, speed_kmh, "
                               "trains_per_day or mgt_per_day)")
        return (), []
    out, vals, names = [], [], {}
    for i, t in enumerate(raw):
        p, n0 = f"traffic[{i}]", len(ck.problems)
        c = ck.check(TRAFFIC_CLASS, t, p)
        v, train, one = {}, "cars" in t, ("vehicle" in t) != ("cars" in t)
        if not one:
            ck.say(p, "give vehicle = \"coach\" (one vehicle: a preset or a table) or cars = [\"locomotive_car\", "
                      "\"coach\", ...] (a train), " + ("not both" if train else "the class has no vehicle"))
        items = (t["cars"] if train else [t["vehicle"]]) if one else []
        if one and train and (not isinstance(items, list) or not items):
            ck.bad(f"{p}.cars", items, "must be a list of cars from the front, e.g. [\"locomotive_car\", \"coach\", "
                                       "\"coach\"] (presets or tables)")
            items = []
        fields = [f"{p}.cars[{j}]" if train else f"{p}.vehicle" for j in range(len(items))]
        cars, car_vals = (), ()
        if items:
            cars, car_vals = zip(*[_class_vehicle(ck, x, f, train) for x, f in zip(items, fields)])
        if one:
            v["cars" if train else "vehicle"] = list(car_vals) if train else car_vals[0]
        if "gaps_m" in t and one and not train:
            ck.say(f"{p}.gaps_m", "the gaps between the cars of a train (cars = [...]); a class with one vehicle "
                                  "has none")
        g = c.gaps_m if c is not None and one and train else None
        if g is not None and items and len(g) != len(items) - 1:
            ck.error(f"{p}.gaps_m", f"{p}.gaps_m has {len(g)} value(s): one fewer than the {len(items)} cars "
                                    f"({len(items) - 1})")
        if "trains_per_day" in t and "mgt_per_day" in t:
            ck.say(p, "give trains_per_day or mgt_per_day, not both")
        elif "trains_per_day" not in t and "mgt_per_day" not in t:
            ck.say(p, "a class with no traffic; give trains_per_day (> 0 and <= 10000 trains a day) or mgt_per_day "
                      "(> 0 and <= 2 MGT/day), or remove the class")
        if "axle_load_t" in t and "mgt_per_day" not in t:
            ck.say(f"{p}.axle_load_t", "the nominal axle load that converts mgt_per_day into trains; only with "
                                       "mgt_per_day")
        if len(ck.problems) > n0 or None in cars:
            vals.append(v)
            continue
        name = c.name or (cars[0].name if not train else f"train {i}")
        vals.append({"name": name, **v, **{k: x for k, x in dump(c).items() if k not in ("name", "vehicle", "cars")
                                           and x is not None}})
        if not ck.unique(names, name, f"{p}.name", p, "traffic class names must differ (also {}); give each class "
                                                      "its own name"):
            continue
        cc = TrafficClassConfig(name=name, field=p, cars=cars, car_fields=tuple(fields), train=train,
                                gaps=None if c.gaps_m is None else tuple(c.gaps_m), speed=to_si(c.speed_kmh, "km/h"),
                                trains_per_day=c.trains_per_day, mgt_per_day=c.mgt_per_day, axle_load_t=c.axle_load_t)
        try:
            cc.build()
        except (TypeError, ValueError) as exc:
            ck.say(p, exc)
            continue
        out.append(cc)
    return tuple(out), vals


_UNIQUE_SECTION = "section names must be unique (also {})"


def _sections(ck: _Checker, doc, base_dir: Path, columns):
    raw = doc.get(SECTION_TABLE)
    if raw is None:
        close = hint(SECTION_TABLE, [k for k in doc if k not in _TABLES], 0.6)
        ck.error("section", "no [[section]] given: a study needs at least one section with its measurement "
                            "file ([[section]] name = \"...\" file = \"....csv\")"
                 + close.replace("did you mean", "did you mean [[section]] instead of"))
        return (), []
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        ck.bad("section", raw, "must be one or more [[section]] tables")
        return (), []
    out, values, names = [], [], {}
    for i, t in enumerate(raw):
        p = f"section[{i}]"
        if not isinstance(t, dict):
            ck.bad(p, t, "must be a table with name and file")
            continue
        if "recordings" in t:  # recording-car exports instead of a measurement file
            _recording_section(ck, t, p, columns, base_dir, names, out, values)
            continue
        s = ck.check(SECTION, t, p)
        if s is None:
            continue
        name = s.name or Path(s.file).stem
        if not ck.unique(names, name, f"{p}.name", p, _UNIQUE_SECTION):
            continue
        path = ck.file(f"{p}.file", base_dir, s.file)
        for d, f in s.geometry_files:
            ck.file(f"{p}.geometry_files", base_dir, f, f"{p}.geometry_files.{d:g}")
        out.append(SectionConfig(name=name, file=s.file, path=path, spacing=s.spacing_m,
                                 interpolate_gaps=s.interpolate_gaps, geometry_files=s.geometry_files,
                                 base_dir=base_dir))
        values.append({"name": name, "file": s.file, **({} if s.spacing_m is None else {"spacing_m": s.spacing_m}),
                       "interpolate_gaps": s.interpolate_gaps,
                       **({"geometry_files": {f"{d:g}": f for d, f in s.geometry_files}} if s.geometry_files else {})})
    return tuple(out), values


def _dt_warnings(ck: _Checker, dt, vehicle, speed, where: str = ""):
    """Warnings of a time step too coarse for the contact dynamics or the sleeper bay."""
    (period, k_h), (m_w, _, load) = shortest_contact_period(vehicle)
    if dt > period / 20:
        ck.warnings.append(
            f"{where}run.dt_s = {dt:g} s is coarse for the wheel-on-rail contact dynamics: the wheel "
            f"({m_w:g} kg) on the linearised Hertz contact spring k_H = 1.5 P0^(1/3)/G = "
            f"{k_h:.3g} N/m (P0 = {load / 1e3:.4g} kN) resonates with a period of "
            f"{period * 1e3:.3g} ms; dt should resolve it with at least 20 steps (dt <= {period / 20:.2g} s), "
            "otherwise the contact and sleeper forces are not converged")
    step = speed / 3.6 * dt
    if step > 0.06:
        ck.warnings.append(f"{where}run.dt_s = {dt:g} s: the wheel moves {step * 1e3:.3g} mm per step at "
                           f"{speed:g} km/h, more than a tenth of a sleeper bay; use a smaller dt")


def _run(ck: _Checker, t, vehicle, classes=None):
    """``[run]``; ``vehicle`` the study's (checks of the time step), or ``classes``: the
    TrafficClassConfig of a traffic mix (none if a class is invalid), whose classes give the speeds."""
    mix = classes is not None
    if mix and "speed_kmh" in t:
        ck.error("run.speed_kmh", f"run.speed_kmh = {show(t['speed_kmh'])}: with [[traffic]] classes each class "
                                  "has its own speed (traffic[i].speed_kmh); remove run.speed_kmh")
    r = ck.check(RUN, {k: v for k, v in t.items() if not mix or k != "speed_kmh"}, "run")
    vals = dump(r) if r is not None else {}
    if mix:
        vals["speed_kmh"] = None
    if r is None or mix and not classes:
        return None, vals
    runs = [(f"{c.field}: ", c.vehicle, c.speed * 3.6) for c in classes] if mix else [("", vehicle, r.speed_kmh)]
    for where, veh, speed in runs:
        if veh is not None:
            _dt_warnings(ck, r.dt_s, veh, speed, where)
    days = None if r.days == "measurements" else tuple(r.days) if isinstance(r.days, list) else r.days
    return si(r, speed=to_si(max(v for _, _, v in runs), "km/h"), days=days), vals


def _law_table(spec):
    """The declared ``[settlement]`` table of a law of :data:`railvti.settlement.LAWS`."""
    fields = {p.key: p.field() for p in spec.parameters}
    if spec.name == "linear_hettler":
        s = fields["s"][1].json_schema_extra
        fields["s"] = custom("calibrate", _word_or_number(("calibrate",), s["unit"], 1e-6, (
            f"must be 'calibrate' or a number in {s['unit']} ({range_text(0.0, 1e-6, s['unit'])}; typical 1e-9 to "
            "5e-9)")), "'calibrate' or " + s["what"],
                             doc=f"[{s['unit']}], e.g. 4e-9, or \"calibrate\" on the geometry runs")
        fields["method"] = choice("synchronised", {"synchronised": "sleeper by sleeper", "sigma": "the paper's"},
                                  normalise=lambda m: "synchronised" if _choice_key(m) == "synchronized" else m,
                                  doc="calibration: \"synchronised\" (sleeper by sleeper) or \"sigma\" (the paper's)")
    laws = ", ".join(f"\"{n}\" ({', '.join(p.key for p in sp.parameters)})" for n, sp in LAWS.items())
    return table(spec.name, law=custom(spec.name, _any, "a law", doc=laws), **fields)


_LAW_TABLES = {name: _law_table(spec) for name, spec in LAWS.items()}


def _settlement(ck: _Checker, t):
    law = t.get("law", "linear_hettler")
    laws = {_choice_key(k): k for k in LAWS}
    if not isinstance(law, str) or _choice_key(law) not in laws:
        ck.error("settlement.law", f"settlement.law = {show(law)}: unknown law; allowed: "
                                   f"{', '.join(repr(k) for k in LAWS)}" + hint(law, LAWS))
        return None, {"law": law}
    law = laws[_choice_key(law)]
    model = _LAW_TABLES[law]
    spec = [k for k in model.model_fields if k != "law"]
    for key in [k for k in t if k not in model.model_fields]:
        ck.error(f"settlement.{key}", unknown(f"settlement.{key}", key, spec, f"not a parameter of law {law!r}",
                                              "its parameters"))
    st = ck.check(model, {k: v for k, v in t.items() if k in model.model_fields and k != "law"}, "settlement")
    if st is None:
        return None, {"law": law}
    vals = {**dump(st), "law": law}
    params = tuple((k, None if v == "calibrate" else v) for k, v in vals.items() if k not in ("law", "method"))
    calibrate = vals.get("s") == "calibrate"
    if law == "linear_hettler" and "method" in t and not calibrate:
        ck.warnings.append("settlement.method is ignored: s is given, not calibrated")
    return SettlementConfig(law=law, params=params, method=st.method if calibrate else None), vals


VARIANTS = table("variants", rails=custom([], _any, "a list"), vehicles=custom([], _any, "a list"), s_map=flag(
    False, doc="also predict with the calibrated per-sleeper map of s (synchronised)"))


def _variants(ck: _Checker, t):
    out, vals = [], {}
    given = ck.check(VARIANTS, t, "variants")
    if given is None:
        return out, vals
    if given.s_map:
        out.append(("s_map", None))
        vals["s_map"] = True
    for key, kind, default, e_g in (("rails", "rail", "UIC60", '["rail_a", "UIC60", "rail_b"]'),
                                    ("vehicles", "vehicle", "locomotive", '["vehicle_a", "locomotive", "vehicle_b"]')):
        items, seen = getattr(given, key), {}
        if not isinstance(items, list):
            ck.bad(f"variants.{key}", items, f"must be a list, e.g. {e_g}")
            continue
        vals[key] = []
        for i, item in enumerate(items):
            obj, v = _component(ck, item, f"variants.{key}[{i}]", kind, default)
            if obj is not None and ck.unique(seen, obj.name, f"variants.{key}[{i}]", f"[{i}]",
                                             "the name is used twice (also {}); give each variant its own name"):
                out.append((kind, obj))
                vals[key].append(item if isinstance(item, str) else v)
    return out, vals


def _rail_irregularity(ck: _Checker, t, prefix: str, base_dir: Path):
    """A ``[rail_irregularity]`` table: (RailIrregularityConfig or None, normalised values)."""
    if not isinstance(t, dict):
        ck.bad(prefix, t, "must be a table (file = \"...\", or spectrum = \"german\", plus optional welds)")
        return None, None
    n_problems = len(ck.problems)
    c = ck.check(RAIL_IRREGULARITY, t, prefix)
    if "file" in t and "spectrum" in t:
        ck.say(prefix, "give file (a measured profile) or spectrum (a generated one), not both")
    if not any(k in t for k in ("file", "spectrum", "welds")):
        ck.say(prefix, "give file = \"....csv\" (columns position_m, rail_irregularity_mm), or spectrum = \"german\" "
                       "| \"sato\", and/or welds")
    for key in ("level", "coefficient_rad2", "band_m", "rms_mm", "seed") if "file" in t else ():
        if key in t:
            ck.say(f"{prefix}.{key}", "belongs to a generated profile (spectrum = ...); a profile from a file takes "
                                      "only welds besides the file")
    if c is None:
        return None, None
    vals = {"file": c.file} if c.file is not None else {}
    vals["sample_spacing_m"] = c.sample_spacing_m
    path = None if c.file is None else ck.file(f"{prefix}.file", base_dir, c.file)
    level = None
    if c.spectrum == "german":
        level = vals["level"] = c.level if "level" in t else "low"
        if level not in ("low", "high"):
            ck.bad(f"{prefix}.level", level, "the German spectrum has the levels 'low' and 'high' (disturbance)")
        if "coefficient_rad2" in t:
            ck.say(f"{prefix}.coefficient_rad2", "the coefficient of the Sato spectrum; the German spectrum takes "
                                                 "level = 'low' | 'high'")
    elif c.spectrum == "sato":
        if "level" in t:
            ck.say(f"{prefix}.level", "the Sato spectrum takes its coefficient as coefficient_rad2 [m^2 (rad/m)^2 = "
                                      "rad^2], not a level")
        level = vals["coefficient_rad2"] = c.coefficient_rad2
        if level is None:
            ck.error(f"{prefix}.coefficient_rad2", f"{prefix}.coefficient_rad2 is required "
                                                   f"({meta(RAIL_IRREGULARITY, 'coefficient_rad2')['what']})")
    band = tuple(c.band_m)
    if c.spectrum is not None:
        if band[0] < 2 * c.sample_spacing_m:
            ck.error(f"{prefix}.band_m", f"{prefix}.band_m = {list(band)}: the short wavelength {band[0]:g} m must "
                                         f"be at least twice sample_spacing_m = {c.sample_spacing_m:g} m (Nyquist)")
        elif band[1] > 3.0:
            ck.warnings.append(f"{prefix}.band_m = {list(band)}: waves longer than 3 m are part of the "
                               "recording car's D1 geometry (3-25 m), which the support heights already hold; "
                               "in the rail irregularity too they are counted twice")
        vals["band_m"] = list(band)
        if c.rms_mm is not None:
            vals["rms_mm"] = c.rms_mm
        vals.update(spectrum=c.spectrum, seed=c.seed)
    for j, w in enumerate(c.welds or ()):  # several weld families: a list of tables
        p = f"{prefix}.welds" + ("" if isinstance(t["welds"], dict) else f"[{j}]")
        if w.length_m > w.spacing_m:
            ck.error(f"{p}.length_m", f"{p}.length_m = {w.length_m:g} m: longer than {p}.spacing_m = "
                                      f"{w.spacing_m:g} m (the bumps of neighbouring welds would overlap)")
    if c.welds:
        vals["welds"] = [dump(w) for w in c.welds]
    if len(ck.problems) > n_problems:
        return None, vals
    return RailIrregularityConfig(field=prefix, file=c.file, path=path, spectrum=c.spectrum, level=level, band=band,
                                  rms=None if c.rms_mm is None else to_si(c.rms_mm, "mm"), seed=c.seed,
                                  sample_spacing=c.sample_spacing_m, welds=tuple(si(w) for w in c.welds or ())), vals


def _section_rail_irregularities(ck: _Checker, doc, raw_sections, sections, sec_vals, base_dir):
    """Each section's rail irregularity: its own [section.rail_irregularity] table or the study's
    [rail_irregularity] table, whose generated profile gets the seed ``seed + i`` in section ``i``
    (independent realisations). Returns the sections with it and the study table's values."""
    common, common_vals = None, None
    if RAIL_IRREGULARITY_TABLE in doc:
        common, common_vals = _rail_irregularity(ck, doc[RAIL_IRREGULARITY_TABLE], RAIL_IRREGULARITY_TABLE,
                                                 base_dir)
    own = {}
    raw_sections = [raw_sections] if isinstance(raw_sections, dict) else raw_sections
    for i, t in enumerate(raw_sections if isinstance(raw_sections, list) else []):
        if isinstance(t, dict) and RAIL_IRREGULARITY_TABLE in t:
            own[i] = _rail_irregularity(ck, t[RAIL_IRREGULARITY_TABLE], f"section[{i}].{RAIL_IRREGULARITY_TABLE}",
                                        base_dir)
    out = []
    for i, sc in enumerate(sections):
        if i in own:
            irr, v = own[i]
            if v is not None and i < len(sec_vals):
                sec_vals[i][RAIL_IRREGULARITY_TABLE] = v
        elif common is not None:
            irr = replace(common, seed=common.seed + i) if common.spectrum is not None else common
        else:
            irr = None
        out.append(replace(sc, rail_irregularity=irr))
    return tuple(out), common_vals


def _memory_sections(ck: _Checker, doc, data):
    """Sections given in memory (MeasuredSection objects) instead of [[section]] files."""
    if SECTION_TABLE in doc:
        ck.error("section", "[[section]] and sections given in memory: give one or the other")
    out, values, names = [], [], {}
    for i, sec in enumerate(data):
        if not ck.unique(names, sec.name, f"section[{i}].name", f"section[{i}]", _UNIQUE_SECTION):
            continue
        out.append(SectionConfig(name=sec.name, file="", path=None, data=sec))
        values.append({"name": sec.name, "file": f"(in memory, {sec.n_sleepers} sleepers)"})
    return tuple(out), values


def _validate(doc: dict, base_dir: Path, source: str, data=None) -> StudyConfig:
    ck = _Checker()
    for key in [k for k in doc if k not in _TABLES]:
        ck.error(key, unknown(key, key, list(_TABLES), "unknown table"))
    study = ck.check(STUDY, ck.table(doc, "study"), "study")
    raw_meas = ck.table(doc, "measurement")
    meas = ck.check(MEASUREMENT, raw_meas, "measurement")
    columns = None
    if meas is not None:
        if meas.rail_columns is not None and meas.level_column != "mean":
            ck.error("measurement.rail_columns", f"measurement.rail_columns = {show(meas.rail_columns)} is used with "
                     f"measurement.level_column = \"mean\" only (level_column = {show(meas.level_column)} names one "
                     "column)")
        else:
            pos, rails = meas.position_columns or "position_m", meas.rail_columns
            columns = (("position", tuple(pos) if isinstance(pos, list) else pos),
                       ("level", meas.level_column or "geometry_mm"), ("rails", rails and tuple(rails)),
                       ("synchronise", meas.synchronise is not False))
    sections, sec_vals = (_sections(ck, doc, base_dir, columns) if data is None else _memory_sections(ck, doc, data))
    damping, supports, assumed, (two_layer, usp), track_v = _track(ck, ck.table(doc, "track"))
    sections, irr_v = _section_rail_irregularities(ck, doc, doc.get(SECTION_TABLE) if data is None else None,
                                                   sections, sec_vals, base_dir)
    # [measurement] synchronise: given, it applies to every section read from files (a table's runs
    # are then aligned with its first day's, railvti.read_measurements(..., synchronise=True));
    # not given, recordings are synchronised and tables are not (the paper's data are synchronised)
    if meas is not None and meas.synchronise:
        sections = tuple(replace(s, synchronise=True) if s.data is None and not s.recordings else s
                         for s in sections)
    rail, rail_v = _component(ck, ck.table(doc, "rail"), "rail", "rail", "UIC60")
    mix = isinstance(doc.get("traffic"), list)  # [[traffic]] classes instead of [vehicle] and [traffic]
    traffic = None
    if mix:
        classes, traffic_v = _traffic_classes(ck, doc["traffic"])
        if "vehicle" in doc:
            ck.error("vehicle", "[vehicle] with [[traffic]] classes: each class names its own vehicle "
                                "(traffic[i].vehicle or traffic[i].cars); remove the [vehicle] table")
        vehicle = veh_v = None
        run, run_v = _run(ck, ck.table(doc, "run"), None, classes if len(classes) == len(doc["traffic"]) else ())
    else:
        vehicle, veh_v = _component(ck, ck.table(doc, "vehicle"), "vehicle", "vehicle", "locomotive")
        run, run_v = _run(ck, ck.table(doc, "run"), vehicle)
        classes = ()
        if "traffic" not in doc:
            ck.error("traffic", "no traffic given: a study needs a [traffic] table (mgt_per_day = ..., axle_load_t "
                                "= ...) for its one vehicle, or [[traffic]] tables (a traffic mix: name, vehicle or "
                                "cars, speed_kmh, trains_per_day or mgt_per_day); 'railvti init-config' writes an "
                                "example")
        tr = ck.check(TRAFFIC, ck.table(doc, "traffic"), "traffic") if "traffic" in doc else None
        traffic_v = dump(tr) if tr is not None else {}
        traffic = Traffic.from_mgt(tr.mgt_per_day, tr.axle_load_t) if tr is not None else None
    settlement, set_v = _settlement(ck, ck.table(doc, "settlement"))
    variants, var_v = _variants(ck, ck.table(doc, "variants"))
    if mix and var_v.get("vehicles"):
        ck.error("variants.vehicles", f"variants.vehicles = {show(doc['variants']['vehicles'])}: a vehicle variant "
                                      "replaces the study's one vehicle, and a traffic mix ([[traffic]]) has none: "
                                      "each class names its own; compare fleets as studies of their own (a copy of "
                                      "the config with a class's vehicle changed). variants.rails and s_map work "
                                      "with a mix")
    if var_v.get("s_map") and settlement is not None and not (settlement.calibrate
                                                               and settlement.method == "synchronised"):
        ck.error("variants.s_map", "variants.s_map = true: the per-sleeper map of s comes from the "
                                   "synchronised calibration; it needs settlement.s = 'calibrate' and "
                                   "settlement.method = 'synchronised'")
    out = ck.check(OUTPUT, ck.table(doc, "output"), "output")
    forecast, maintenance, fm_vals = _forecast_tables(ck, doc, run)
    if ck.problems:
        raise ConfigError(source, ck.problems)

    vcfg = tuple(VariantConfig("s_map", "calibrated s map", rail, vehicle) if kind == "s_map" else
                 VariantConfig(kind, obj.name, obj if kind == "rail" else rail, obj if kind == "vehicle" else vehicle)
                 for kind, obj in variants)
    meas_v = {k: v for k, v in dump(meas).items() if k in raw_meas or k not in (*_RECORDING_KEYS, "synchronise")}
    values = {"study": dump(study), "section": sec_vals, "measurement": meas_v, "track": track_v,
              "rail_irregularity": irr_v, "rail": rail_v, **({} if mix else {"vehicle": veh_v}), "run": run_v,
              "traffic": traffic_v, "settlement": set_v, "variants": var_v, "output": dump(out), **fm_vals}
    band = meas.geometry_band_m
    return StudyConfig(name=study.name, description=study.description, sections=sections, rail=rail,
                       vehicle=vehicle, run=run, traffic=traffic, settlement=settlement,
                       measurement_load=to_si(meas.load_kN, "kN"),
                       smoothing=None if meas.smoothing_m is False else meas.smoothing_m,
                       support_damping=to_si(damping, "kN s/m"), variants=vcfg,
                       output=si(out, folder=_path(base_dir, out.folder), folder_text=out.folder),
                       base_dir=base_dir, source=source, values=values, warnings=tuple(ck.warnings),
                       forecast=forecast, maintenance=maintenance, supports=supports,
                       geometry_band=None if band is False else tuple(band), traffic_classes=classes,
                       assumed_stiffness=assumed, two_layer=two_layer, usp_stiffness=usp)


def _track(ck: _Checker, t):
    """``[track]``: ``(support damping [kN s/m], supports, AssumedStiffness, (TwoLayer, USP stiffness
    [N/m]), values)``."""
    tr = ck.check(TRACK, t, "track")
    if tr is None:
        return None, None, None, (None, None), {}
    assumed, layers = _assumed_stiffness(ck, t, tr), _two_layer(ck, t, tr)
    used = [*(_ASSUMED if assumed is not None else ()), *(_TWO_LAYER if layers[0] is not None else ())]
    return tr.support_damping_kNs_per_m, tr.supports, assumed, layers, {
        k: v for k, v in dump(tr).items() if k in ("support_damping_kNs_per_m", "supports", *used) and v is not None}


def _assumed_stiffness(ck: _Checker, t, tr):
    """The ``[track] assumed_*`` keys: an AssumedStiffness or None."""
    from .initialisation import AssumedStiffness
    given = [k for k in _ASSUMED if k in t]
    if not given:
        return None
    k, w = tr.assumed_stiffness_kN_per_mm, tr.assumed_deflection_mm
    if k is not None and w is not None:
        ck.error("track.assumed_deflection_mm", "track.assumed_stiffness_kN_per_mm and track.assumed_deflection_mm "
                                                "both given: give one (the stiffness, or the deflection under the "
                                                "measurement load it follows from)")
        return None
    if k is None and w is None:
        ck.error("track.assumed_stiffness_kN_per_mm", f"track.{given[0]} without an assumed stiffness: give "
                 "track.assumed_stiffness_kN_per_mm (1-2000 kN/mm) or track.assumed_deflection_mm (0.01-50 mm)")
        return None
    if tr.supports == "tensionless":
        ck.error("track.supports", "track.supports = 'tensionless' with an assumed stiffness: without a deflection "
                                   "run a gap under a sleeper cannot be told from a soft support; use 'linear'")
    return AssumedStiffness(stiffness=None if k is None else to_si(k, "kN/mm"),
                            deflection=None if w is None else to_si(w, "mm"), cov=tr.assumed_stiffness_cov,
                            correlation_length=tr.assumed_stiffness_correlation_length_m)


def _two_layer(ck: _Checker, t, tr):
    """``[track] model``: "single-layer" (the paper's, default) or "two-layer", with the rail pad,
    the mass per rail seat (half a sleeper) and ``[track.usp]``. Defaults: railFE's B70
    (:meth:`railvti.sleeper.TwoLayer.railfe_b70`)."""
    from .sleeper import TwoLayer, usp_stiffness
    extra = [k for k in list(_TWO_LAYER)[1:] if k in t]
    if tr.model == "single-layer":
        if extra:
            ck.error(f"track.{extra[0]}", f"track.{extra[0]}: only with track.model = 'two-layer'")
        return None, None
    u = tr.usp
    usp = None if u is None else usp_stiffness(u.bedding_modulus_N_per_mm3, u.bearing_area_m2)
    layers = si(tr)
    return TwoLayer(layers.pad_stiffness, layers.pad_damping, layers.sleeper_mass), usp


def _limits(ck: _Checker, f, run):
    """The :class:`railvti.limits.QualityLimits` of ``[forecast]``: the shipped set of the speed
    class, the limits given replacing its own."""
    from .limits import (QualityLimits, order_problems, speed_class_of, speed_classes, trafikverket_speed_classes,
                         unverified_message)
    tv = f.limit_set == "trafikverket"
    by_class = trafikverket_speed_classes() if tv else speed_classes()
    sc = f.speed_class
    if not isinstance(sc, str) or (sc != "auto" and sc not in by_class):
        ck.error("forecast.speed_class", f"forecast.speed_class = {show(sc)}: unknown speed class; allowed: "
                                         + ", ".join(repr(c) for c in by_class) + " or 'auto' (from run.speed_kmh, "
                                         "or the fastest [[traffic]] class)" + hint(sc, by_class))
        return None
    if run is None:
        return None
    try:
        name = speed_class_of(run.speed, by_class) if sc == "auto" else sc
    except ValueError as exc:
        ck.error("forecast.speed_class", f"forecast.speed_class = 'auto': {exc}; give forecast.speed_class "
                                         "and the limits")
        return None
    base = QualityLimits.trafikverket(name) if tv else QualityLimits.en13848_5(name, bound=f.limit_bound, warn=False)
    over = {k: getattr(f, k) * 1e-3 for k in _LIMIT_KEYS if getattr(f, k) is not None}
    merged = {_LIMIT_KEYS[k]: over.get(k, getattr(base, "_".join(_LIMIT_KEYS[k]))) for k in _LIMIT_KEYS}
    set_name = "Trafikverket" if tv else "EN 13848-5"
    probs = order_problems(merged, name=lambda lv, ix: f"forecast.{lv}_{ix}_mm", unit="mm", scale=1e3)
    for fld, msg in probs:
        ck.error(fld, msg + f" (speed class {name!r}: the limits not given are the shipped {set_name} ones)")
    if probs:
        return None
    try:
        limits = base.replace(**{"_".join(_LIMIT_KEYS[k]): v for k, v in over.items()})
    except ValueError as exc:  # e.g. above Trafikverket's UH2, which has no key here
        ck.error("forecast", f"forecast: {exc} (speed class {name!r}, shipped {set_name} limits)")
        return None
    if limits.unverified:
        ck.warnings.append(unverified_message(limits, f"forecast: the shipped {set_name} limits of speed "
                                                      f"class {name!r} (data/en13848_5_d1_limits.toml)")
                           + " in [forecast] (forecast.alert_sigma_mm, ...)")
    return limits


def _forecast_tables(ck: _Checker, doc, run):
    """``(forecast or None, maintenance or None, values)`` of [forecast] and [maintenance], in SI."""
    if "forecast" not in doc:
        if "maintenance" in doc:
            ck.error("maintenance", "[maintenance] needs a [forecast] table (e.g. [forecast] years = 20): tamping "
                                    "is part of a multi-year forecast")
        return None, None, {}
    raw = ck.table(doc, "forecast")
    f = ck.check(FORECAST, raw, "forecast")
    vals, fc, mc = {}, None, None
    if f is not None:  # the limits and the ill-posed switch only as given (the resume key of older runs)
        vals["forecast"] = {k: v for k, v in dump(f).items() if k in raw or k not in (*_LIMIT_KEYS, _ILL_POSED)}
    if f is not None and f.band_realisations == 1:
        ck.error("forecast.band_realisations", "forecast.band_realisations = 1: the band needs 0 (no band) or "
                                               "at least 2 realisations")
    limits = None if f is None else _limits(ck, f, run)
    if limits is not None and f.band_realisations != 1:
        fc = si(f, limits=limits, band_realisations=int(f.band_realisations), band_seed=int(f.band_seed))
    if "maintenance" not in doc:
        return fc, mc, vals
    n0 = len(ck.problems)
    m = ck.check(MAINTENANCE, ck.table(doc, "maintenance"), "maintenance")
    for i, (fld, msg) in enumerate(ck.problems[n0:], n0):
        if fld == "maintenance.residual":
            ck.problems[i] = (fld, f"{msg}: {_RESIDUAL}")
    if m is None:
        return fc, mc, vals
    horizon, tdays = f.years * 365.25 if f is not None else None, m.tamping_days
    for i, d in enumerate(tdays if horizon is not None else ()):
        if d > horizon + 1e-9:
            ck.error("maintenance.tamping_days", f"maintenance.tamping_days[{i}] = {d:g} d: outside the horizon "
                                                 f"(0, {horizon:g}] d of forecast.years = {f.years:g}")
    if m.strategy == "subsection" and tdays and limits is not None and not limits.has_level("alert"):
        ck.error("maintenance.strategy", "maintenance.strategy = 'subsection' with tamping_days tamps the "
                                         "sub-sections at or above the alert limit; there is no alert limit")
    vals["maintenance"] = dump(m)
    mc = si(m)
    return fc, mc, vals


def _recording_section(ck: _Checker, t, p, columns, base_dir: Path, names: dict, out: list, values: list):
    """Validate one ``[[section]]`` of recordings (``recordings = [{ file = "...", date =
    "2017-01-10" }, ...]`` instead of ``file``: one export per run, its columns named in
    ``[measurement]``; day 0 is the first run); append its SectionConfig and values."""
    from .recording import parse_date

    if "file" in t:
        ck.error(f"{p}.file", f"{p}: give either file (a measurement table) or recordings (one export per run), "
                              "not both")
    s = ck.check(RECORDING_SECTION, {k: v for k, v in t.items() if k != "file"}, p)
    if s is None:
        return
    items, ok = [], True
    for j, r in enumerate(s.recordings):
        q, when = f"{p}.recordings[{j}]", None
        if (r.date is None) == (r.day is None):
            ck.say(q, "give the run's date (year-month-day, e.g. date = \"2017-01-10\") or its day (day = 21), one of "
                      "them")
            ok = False
        elif r.date is not None:
            try:
                when = parse_date(r.date, f"{q}.date")
            except ValueError as exc:
                ck.error(f"{q}.date", str(exc))
                ok = False
        ck.file(f"{q}.file", base_dir, r.file)
        items.append((when, r.day, r.file, q))
    if not ok:
        return
    if len({w is None for w, _, _, _ in items}) > 1:
        ck.error(f"{p}.recordings", f"{p}.recordings: give every run a date, or every run a day; a mix has no "
                                    "common day 0")
        return
    if items[0][0] is not None:
        first = min(w for w, _, _, _ in items)
        items = [(w, float((w - first).days), f, q) for w, _, f, q in items]
    seen = {}
    for w, d, f, q in items:
        if d in seen:
            ck.error(f"{q}", f"{q}: day {d:g} is also the day of {seen[d]}; each run needs its own day")
            return
        seen[d] = q
    items.sort(key=lambda it: it[1])
    name = s.name or Path(items[0][2]).stem
    if not ck.unique(names, name, f"{p}.name", p, _UNIQUE_SECTION) or columns is None:
        return
    recs = tuple((d, f, w.isoformat() if w is not None else None) for w, d, f, _ in items)
    out.append(SectionConfig(name=name, file=", ".join(f for _, f, _ in recs), path=None, spacing=s.spacing_m,
                             interpolate_gaps=s.interpolate_gaps, base_dir=base_dir, recordings=recs,
                             recording_columns=columns))
    values.append({"name": name, "spacing_m": s.spacing_m, "interpolate_gaps": s.interpolate_gaps,
                   "recordings": [{"file": f, **({"date": w} if w is not None else {"day": d})} for d, f, w in recs]})


# --------------------------------------------------------------------------- entry points
def loads(text: str, base_dir=".", source: str = "<string>") -> StudyConfig:
    """Validate a study config given as TOML text; relative paths are taken from ``base_dir``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, [("", f"not valid TOML: {exc}")]) from None
    return _validate(doc, Path(base_dir), source)


def from_dict(doc: dict, base_dir=".", source: str = "<dict>", sections=None) -> StudyConfig:
    """Validate a study config given as the dict that :mod:`tomllib` makes of the TOML text.

    ``sections``: measured sections (:class:`railvti.io.MeasuredSection`) given in memory
    instead of the ``[[section]]`` files of ``doc``.
    """
    if not isinstance(doc, dict):
        raise ConfigError(source, [("", f"a study config is a table of tables, got {type(doc).__name__}")])
    return _validate(doc, Path(base_dir), source, None if sections is None else list(sections))


def _update(doc: dict, changes: dict) -> dict:
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(doc.get(key), dict):
            _update(doc[key], value)
        else:
            doc[key] = value
    return doc


def builtin_config(files=(), changes: dict | None = None, *, sections=None, base_dir=".",
                   source: str = "railvti run (built-in config)") -> StudyConfig:
    """The built-in study of ``railvti run`` without a config file: the paper's study.

    It is :data:`EXAMPLE_TOML` -- two sections, UIC60 and the locomotive, the rail and vehicle
    variants of the paper's Tables 3 and 4, ``s`` calibrated by the synchronised method, without
    its ``[forecast]`` and ``[maintenance]`` tables unless ``changes`` give ``"forecast"`` -- on the
    bundled SYNTHETIC sections and their rail irregularity files, with the prediction with the
    calibrated per-sleeper map of ``s`` (variant ``s_map``) and the tables also in Markdown.
    Sections given as ``files`` or in memory have no rail irregularity unless ``changes`` give a
    ``[rail_irregularity]`` table.

    Parameters
    ----------
    files : sequence of path, optional
        Measurement files, one per section, instead of the bundled data (named after the file).
    changes : dict, optional
        Values that replace the built-in ones, as in a config file, e.g.
        ``{"run": {"speed_kmh": 120}, "settlement": {"s": 4e-9}}``. A list as ``"traffic"`` is
        a traffic mix (the ``[[traffic]]`` classes): it replaces the built-in ``[vehicle]``,
        ``run.speed_kmh`` and the vehicle variants.
    sections : list of MeasuredSection, optional
        Sections given in memory instead of files.
    base_dir : path
        Folder that relative paths (the files, ``[output] folder``) are relative to.
    """
    from importlib import resources
    doc = tomllib.loads(EXAMPLE_TOML.format(config_name="study.toml", usp="", no_usp="", usp_irr="", no_usp_irr=""))
    if "forecast" not in (changes or {}):
        # the paper's study runs to the last measurement day; a forecast (railvti run
        # --forecast-years N) takes the example's [forecast] and [maintenance] tables
        doc.pop("forecast", None)
        doc.pop("maintenance", None)
    data = resources.files("railvti.data")
    if files:
        doc["section"] = [{"name": Path(f).stem, "file": str(f)} for f in files]
    else:
        for sec in doc["section"]:
            sec["file"] = str(data.joinpath(f"example_{sec['name']}.csv"))
            sec[RAIL_IRREGULARITY_TABLE]["file"] = str(data.joinpath(f"example_rail_irregularity_{sec['name']}.csv"))
    if sections is not None:
        del doc["section"]
    doc["output"]["markdown"] = True
    if "s" in (changes or {}).get("settlement", {}) and "method" not in changes["settlement"]:
        del doc["settlement"]["method"]  # s is given: there is nothing to calibrate
    if isinstance((changes or {}).get("traffic"), list):
        # a traffic mix replaces the built-in study's one vehicle, its speed and its vehicle variants
        doc.pop("vehicle", None)
        doc["run"].pop("speed_kmh", None)
        doc["variants"].pop("vehicles", None)
    _update(doc, changes or {})
    st = doc.get("settlement", {})
    if st.get("s", "calibrate") == "calibrate" and st.get("method", "synchronised") == "synchronised":
        doc["variants"].setdefault("s_map", True)
    return from_dict(doc, base_dir, source, sections)


def load_config(path) -> StudyConfig:
    """Read and validate a study config file (TOML). Raises :class:`ConfigError`."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(path, [("", "config file not found")])
    if path.is_dir():
        raise ConfigError(path, [("", "is a folder, not a config file")])
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(path, [("", "not a UTF-8 text file")]) from None
    if not text.strip():
        raise ConfigError(path, [("", "the config file is empty; see 'railvti init-config' for an example")])
    return loads(text, path.resolve().parent, str(path))


def _drop_none(v):
    """TOML has no null: leave out what is not set."""
    if isinstance(v, dict):
        return {k: _drop_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, (list, tuple)):
        return [_drop_none(x) for x in v if x is not None]
    return v


# --------------------------------------------------------------------------- example
#: the declared tables that the example templates name
_EXAMPLE_TABLES = {**_TABLES, "settlement": _LAW_TABLES["linear_hettler"], "variants": VARIANTS, "welds": WELDS,
                   "traffic_class": TRAFFIC_CLASS, "recording_section": RECORDING_SECTION}


def _example(name: str, lines=example_lines) -> str:
    """The example config of the template ``railvti/templates/<name>.toml.j2`` as a ``str.format``
    template (``@key@`` a placeholder): the template holds the prose, and each ``E(table,
    given, commented, notes)`` there writes a table's keys with the example's values and the
    declared descriptions as comments (``lines``: :func:`railvti._schema.example_lines`)."""
    import jinja2
    env = jinja2.Environment(loader=jinja2.PackageLoader("railvti", "templates"), keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined)
    text = env.get_template(f"{name}.toml.j2").render(E=lambda t, given, commented=(), notes=(), own=False: "\n".join(
        lines(_EXAMPLE_TABLES[t], given, commented, notes, own)))
    return re.sub(r"@(\w+)@", r"{\1}", text.replace("{", "{{").replace("}", "}}"))


EXAMPLE_TOML = _example("example_study")


#: the examples of :func:`write_example` (``railvti init-config --example``)
EXAMPLES = ("paper", "recording")


def write_example(path="study.toml", force: bool = False, example: str = "paper") -> list:
    """Write the commented example config and the example CSVs next to it.

    ``example = "paper"``: the CSVs are the bundled SYNTHETIC example sections written by
    :func:`railvti.io.write_measurements`, in the format users' own files must have, and their
    rail irregularity files (``position_m``, ``rail_irregularity_mm``).
    ``example = "recording"``: :data:`RECORDING_EXAMPLE_TOML` and one recording-car export per
    run, generated by :func:`railvti.data.exports.write_recording_exports`.
    Returns the written paths. Raises FileExistsError if a file exists and ``force`` is False.
    """
    if example not in EXAMPLES:
        raise ValueError(f"example = {example!r}: the examples are {', '.join(map(repr, EXAMPLES))}")
    import datetime
    from importlib import resources

    from .data.exports import EXAMPLE_DAYS, EXAMPLE_START_DATE, write_recording_exports
    from .data.synthetic import load_example_data
    from .io import write_measurements

    path = Path(path)
    if path.suffix.lower() != ".toml":
        path = path / "study.toml" if path.is_dir() or not path.suffix else path
    folder = path.parent
    if example == "recording":
        data = [folder / f"recording_{(EXAMPLE_START_DATE + datetime.timedelta(days=d)).isoformat()}.csv"
                for d in EXAMPLE_DAYS]
    else:
        sections = list(load_example_data().values())
        files = {s.name: folder / f"example_{s.name}.csv" for s in sections}
        irr_files = {s.name: folder / f"example_rail_irregularity_{s.name}.csv" for s in sections}
        data = [*files.values(), *irr_files.values()]
    existing = [str(p) for p in [path, *data] if p.exists()]
    if existing and not force:
        raise FileExistsError(", ".join(existing))
    folder.mkdir(parents=True, exist_ok=True)
    if example == "recording":
        runs = write_recording_exports(folder)
        items = "".join(f'    {{ file = "{Path(r["file"]).name}", date = "{r["date"]}" }},\n' for r in runs)
        text = RECORDING_EXAMPLE_TOML.format(config_name=path.name, recordings=items)
        return [atomic_write(path, text)] + [Path(r["file"]) for r in runs]
    written = [write_measurements(sec, files[sec.name]) for sec in sections]
    written += [atomic_write(f, resources.files("railvti.data").joinpath(f.name).read_text(encoding="utf-8"))
                for f in irr_files.values()]
    text = EXAMPLE_TOML.format(config_name=path.name, usp=files["usp"].name, no_usp=files["no_usp"].name,
                               usp_irr=irr_files["usp"].name, no_usp_irr=irr_files["no_usp"].name)
    return [atomic_write(path, text)] + written



RECORDING_EXAMPLE_TOML = _example("example_recording")

