"""The study pipeline: ``railvti run [study.toml]``, :func:`run_study`.

Every study -- a config file, the built-in paper study of ``railvti run`` without a config
(:func:`railvti.config.builtin_config`), :func:`railvti.studies.paper_study` -- runs through
:func:`run_study`, in this order:

1. validates the config and reads every measurement file (no output is written before all inputs
   are known to be good);
2. calibrates the settlement parameter ``s`` on all sections together if ``s = "calibrate"``
   (kept in ``calibration.json``, with the per-sleeper map of ``s``, so a rerun does not calibrate
   again);
3. runs one task per section and variant (base rail and vehicle first, then the ``[variants]``):
   :func:`section_result`, the one function that builds a section's track from the config and
   runs its first pass and its settlement loop. It runs in this process or on a dask cluster
   (:mod:`railvti.batch`); its result, a :class:`~railvti.results.SectionResult`, is stored at once
   as ``history_<section>.nc`` (base) or ``history_<section>__<variant>.nc``;
4. makes a :class:`~railvti.results.StudyResult` of them and writes the tables
   (:mod:`railvti.tables`), the figures (:mod:`railvti.plotting`), the HTML report
   (:mod:`railvti.report`) and ``summary.json`` (written last: its presence marks a finished
   study). Every warning of the run -- the config's, the calibration's, each section's -- is in
   the StudyResult, the report and the summary.

Results are held in memory; a result file is read back only to resume (a rerun skips the tasks
whose result file holds the same input digest). Every file is written to a hidden temporary file
and renamed, so a file under its final name is always complete.

One study per folder: a run into a folder that holds another run's outputs removes, once its
own outputs are written and before its ``summary.json``, the files railvti wrote there before
-- those listed in the folder's ``summary.json``, and those of an interrupted run, which
``.railvti-outputs.json`` lists while a run is under way -- that this run did not write. Nothing
else is touched: a user's own files stay. A finished folder (one with ``summary.json``) thus
holds the outputs of one study.

Resuming: each task's loop writes a checkpoint after every settlement update
(``<output>/.checkpoints/``, see :func:`railvti.simulate`); its name carries the digest of the
task's inputs, so a task with other inputs starts afresh. The results are bit-identical to an
uninterrupted run. A checkpoint is deleted only after its result file is in place.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
from tqdm import tqdm

from . import __version__
from ._store import atomic_path, atomic_write, digest, file_sha256, remove_stale
from .config import StudyConfig, load_config
from .results import SectionResult, StudyResult

log = logging.getLogger(__name__)

__all__ = ["run_study", "run_section", "section_result", "build_track", "track_attrs", "study_tasks", "SectionTask",
           "StudyError", "result_name", "write_netcdf", "CHECKPOINTS"]

CHECKPOINTS = ".checkpoints"
SUMMARY = "summary.json"
CALIBRATION = "calibration.json"
#: the outputs railvti wrote into a folder and has not yet accounted for in a summary.json
MANIFEST = ".railvti-outputs.json"


class StudyError(ValueError):
    """A problem with the study's inputs found while running (e.g. the calibration fails);
    reported like a config error (exit code 2, no traceback)."""


def result_name(section_slug: str, variant_label: str) -> str:
    """File stem of a task's result: ``history_<section>`` or ``history_<section>__<variant>``."""
    return f"history_{section_slug}" if variant_label == "base" else f"history_{section_slug}__{variant_label}"


# --------------------------------------------------------------------------- one task
@dataclasses.dataclass(frozen=True)
class SectionTask:
    """One section under one variant: plain, picklable data (it may run on a dask worker).

    ``s``: the settlement parameter of a calibrated or given linear Hettler law (None for other
    laws); ``s_map``: the per-sleeper map of ``s`` for the ``s_map`` variant;
    ``inputs_sha256``: digest of every input; ``checkpoint``: the loop's checkpoint file or None.
    """

    name: str
    config: StudyConfig
    section: int
    variant: str
    s: float | None
    calibration: dict
    inputs_sha256: str
    output: str
    checkpoint: str | None
    s_map: np.ndarray | None = None
    resume: bool = True
    rail_irregularity: object = None  # the section's RailIrregularity (track coordinates) or None


def _section_inputs(sc) -> object:
    """What a section's result depends on beyond the config: its files' or its data's digest."""
    if sc.data is not None:
        irr = {p.name: file_sha256(p) for p in sc.rail_irregularity_files()}
        return [digest(sc.data), irr] if irr else digest(sc.data)
    return {p.name: file_sha256(p) for p in sc.input_files()}


def study_tasks(cfg: StudyConfig, s: float | None, calibration: dict, output,
                rail_irregularities=None) -> list[SectionTask]:
    """The study's tasks: one per section and variant (input of :func:`run_section`);
    ``rail_irregularities``: each section's profile (:meth:`StudyConfig.rail_irregularities`)."""
    vals = {k: v for k, v in cfg.values.items() if k != "output"}
    irrs = list(rail_irregularities) if rail_irregularities is not None else [None] * len(cfg.sections)
    tasks = []
    for i, sc in enumerate(cfg.sections):
        inputs = _section_inputs(sc)
        s_map = None
        for v in cfg.all_variants():
            if v.kind == "s_map":
                s_map = np.asarray(calibration.get("s_map", {}).get(sc.name, []), float)
                if not (s_map.size and np.all(np.isfinite(s_map)) and np.all(s_map > 0)):
                    log.warning("%s: the calibrated per-sleeper map of s is missing or has values <= 0; "
                                "no s_map prediction", sc.name)
                    continue
            name = result_name(sc.slug, v.label)
            key = digest("railvti.runner.task", vals, i, v.label, s, s_map if v.kind == "s_map" else None,
                         inputs, __version__)
            tasks.append(SectionTask(
                name=name, config=cfg, section=i, variant=v.label, s=s,
                calibration={k: x for k, x in calibration.items() if k != "s_map"}, inputs_sha256=key,
                output=str(output), checkpoint=str(Path(output) / CHECKPOINTS / f"{name}-{key[:16]}.npz"),
                s_map=s_map if v.kind == "s_map" else None, rail_irregularity=irrs[i]))
    return tasks


def build_track(cfg: StudyConfig, measured, variant, rail_irregularity=None):
    """The day-0 track of a section for a variant, initialised from its measurements
    (:func:`railvti.initialise`) with the config's support model (``[track] supports``), and
    with the section's rail irregularity (a :class:`~railvti.RailIrregularity` in track
    coordinates, from :meth:`StudyConfig.rail_irregularities`, or None); ``(track, report)``.

    The one place where a study's tracks are built: a feature of the track enters every run of
    every study (and the calibration) here.
    """
    from .initialisation import initialise
    try:
        track, rep = initialise(measured.deflection, measured.geometry[0], measured.spacing, variant.rail,
                                cfg.measurement_load, cfg.support_damping, datum="mean-free",
                                smoothing=cfg.smoothing, supports=cfg.supports,
                                assumed_stiffness=cfg.assumed_stiffness if measured.deflection is None else None,
                                two_layer=cfg.two_layer)
        _check_usp(cfg, measured, track)
    except ValueError as exc:
        if cfg.supports == "linear":
            raise
        raise StudyError(f"track.supports = {cfg.supports!r}: section {measured.name!r}, rail {variant.rail.name}: "
                         f"{exc}") from exc
    if rail_irregularity is not None:
        track = dataclasses.replace(track, rail_irregularity=rail_irregularity)
    return track, rep


def _check_usp(cfg, measured, track):
    """With ``[track.usp]``: the fitted layer below the sleeper holds the USP in series, so it
    must be softer than the USP alone (:mod:`railvti.sleeper`)."""
    usp = cfg.usp_stiffness
    if usp is not None and np.max(track.stiffness) >= usp:
        i = int(np.argmax(track.stiffness))
        raise StudyError(f"track.usp: section {measured.name!r}, sleeper {i}: the measured deflection needs a "
                         f"layer below the sleeper of {track.stiffness[i] / 1e6:.4g} MN/m, stiffer than the "
                         f"USP alone ({usp / 1e6:.4g} MN/m from track.usp): check the bedding modulus and area")


def track_attrs(track) -> dict:
    """NetCDF attributes of a study track's model: the support model and the rail irregularity
    (:meth:`railvti.RailIrregularity.to_attrs`, or ``rail_irregularity = "none"``)."""
    irr = track.rail_irregularity
    attrs = dict(track_supports=track.supports, rail_irregularity="none" if irr is None else "yes")
    if track.two_layer is not None:
        attrs.update(track_model="two-layer", **{f"track_{k}": float(np.mean(v)) for k, v in zip(
            ("pad_stiffness_N_per_m", "pad_damping_Ns_per_m", "sleeper_mass_kg"),
            track.two_layer.arrays(track.n_sleepers))})
    if irr is not None:
        attrs.update(irr.to_attrs())
    return attrs


def section_result(task: SectionTask, progress=None) -> SectionResult:
    """Compute one task: build the section's track, run the first pass and the settlement loop.

    The per-section task of every study (local or on dask). Nothing is written except the loop's
    checkpoint; every warning raised on the way is kept in the result.
    ``progress(day, n_updates)`` is called after every settlement update.
    """
    from .simulation import simulate_section

    cfg = task.config
    sc = cfg.sections[task.section]
    variant = {v.label: v for v in cfg.all_variants()}[task.variant]
    run = cfg.run
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        measured = sc.read()
        track, rep = build_track(cfg, measured, variant, task.rail_irregularity)
    if task.checkpoint:
        Path(task.checkpoint).parent.mkdir(parents=True, exist_ok=True)
    vehicle, speed, traffic = cfg.loop_inputs(variant)
    res = simulate_section(track, vehicle, speed, cfg.settlement.build(
        task.s_map if variant.kind == "s_map" else task.s), traffic, output_days(cfg, measured),
        run.updates, dt=run.dt, measurement_load=cfg.measurement_load, max_increment=run.max_increment,
        subsection_length=run.subsection_length, progress=progress, checkpoint=task.checkpoint,
        maintenance=maintenance_plan(cfg),
        stop_when_invalid=bool(cfg.forecast is not None and cfg.forecast.stop_when_invalid))
    res = _with_traffic_classes(cfg, _with_d1_quality(cfg, res))
    found = list(dict.fromkeys([str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)]
                               + list(res.warnings)))
    for w in found:
        log.warning("%s: %s", task.name, w)
    cal = task.calibration
    kind_text = f", {variant.kind} variant {variant.name}" if variant.kind != "base" else ""
    attrs = dict(
        title=f"railvti history: {cfg.name}, section {sc.name}{kind_text}",
        description=("Predicted long-term evolution of the vertical geometry of a ballasted track section "
                     "(vehicle-track interaction loop after Kumar et al. 2021): heights, loaded geometry, "
                     "settlement and peak sleeper forces over days of traffic, with the measurements, the "
                     "initialised track and the first pass. SI units; see each variable's attributes."),
        Conventions="CF-1.10", source=f"railvti {__version__}",
        references="N. Kumar, C. Kossmann, S. Scheriau, K. Six, Proc IMechE Part F (2021), "
                   "doi:10.1177/09544097211024803",
        study=cfg.name, measurement_file=sc.file,
        measurement_sha256=json.dumps(_section_inputs(sc)),
        measurement_interpolated=int(bool(measured.metadata.get("interpolated"))),
        measurement_gaps=json.dumps(measured.metadata.get("gaps", [])),
        settlement_law_name=cfg.settlement.law,
        settlement_s=float(task.s) if task.s is not None else float("nan"),
        settlement_s_source=cal.get("method", "given") if cfg.settlement.law == "linear_hettler" else "given",
        config=cfg.to_toml(output=False), **track_attrs(track))
    return dataclasses.replace(res, initialisation=rep, measured=measured, section=sc.name, variant=variant.label,
                               variant_kind=variant.kind, variant_name=variant.name, warnings=tuple(found),
                               inputs_sha256=task.inputs_sha256, attrs=attrs)


def write_netcdf(ds: xr.Dataset, path) -> Path:
    """Write ``ds`` to ``path`` atomically, floating-point arrays compressed (zlib)."""
    path = Path(path)
    enc = {name: {"zlib": True, "complevel": 4, "shuffle": True}
           for name, v in ds.variables.items() if v.dtype.kind == "f" and v.ndim}
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, encoding=enc)
    return path


def _read_result(path: Path, task: SectionTask) -> SectionResult | None:
    """The stored result of ``task`` if the file exists and holds the same input digest."""
    if not path.exists():
        return None
    try:
        with xr.open_dataset(path) as ds:
            if str(ds.attrs.get("railvti_inputs_sha256", "")) != task.inputs_sha256:
                return None
            ds = ds.load()
    except (OSError, ValueError):
        return None
    cfg = task.config
    variant = {v.label: v for v in cfg.all_variants()}[task.variant]
    return SectionResult.from_dataset(ds, variant.rail, cfg.sections[task.section].name,
                                      rail_irregularity=task.rail_irregularity)


def run_section(task: SectionTask, progress=None) -> SectionResult:
    """Run one task and store its result (``<output>/<task.name>.nc``).

    If ``task.resume`` and the result file exists with the same input digest, it is read back
    (``from_file`` is True) and nothing is computed. The loop resumes from the task's checkpoint
    if there is one; the checkpoint is deleted once the result file is in place.
    """
    path = Path(task.output) / f"{task.name}.nc"
    ckpt = Path(task.checkpoint) if task.checkpoint else None
    if task.resume:
        stored = _read_result(path, task)
        if stored is not None:
            if ckpt is not None:
                ckpt.unlink(missing_ok=True)
            return stored
    elif ckpt is not None:
        ckpt.unlink(missing_ok=True)
    result = section_result(task, progress=progress)
    write_netcdf(result.to_dataset(), path)
    if ckpt is not None:
        ckpt.unlink(missing_ok=True)  # only now: the result is in place
    return result


def _batch_dataset(task: SectionTask) -> xr.Dataset:
    """Entry point for :func:`railvti.batch.run_tasks`: the task's result as its Dataset (the
    batch client stores it)."""
    return section_result(task).to_dataset()


# --------------------------------------------------------------------------- forecast
def output_days(cfg: StudyConfig, measured) -> np.ndarray:
    """Output days of a section [d], relative to its first run: with ``[forecast]`` every
    ``output_interval_days`` up to the horizon (years of 365.25 d), the horizon and the
    measurement days within it; else those of ``run.days`` (:func:`run_output_days`)."""
    fc = cfg.forecast
    if fc is None:
        return run_output_days(cfg.run.days, measured.days)
    m = np.asarray(measured.days, float) - measured.days[0]
    horizon = fc.years * 365.25
    return np.union1d(np.union1d(np.arange(0.0, horizon, fc.output_interval), [horizon]), m[m <= horizon])


def run_output_days(days, measurement_days) -> np.ndarray:
    """The output days [d] of ``run.days`` (SI: None, a number or a tuple) for measurements on
    ``measurement_days``, relative to the first: the measurement days (None), those up to a
    horizon and the horizon (a number), or exactly the days given, day 0 added (a tuple)."""
    m = np.asarray(measurement_days, float)
    m = m - m[0]
    if days is None:
        return m
    if isinstance(days, tuple):
        d = np.asarray(days, float)
        return d if d[0] == 0 else np.concatenate([[0.0], d])
    return np.union1d(m[m <= days], [float(days)])


def maintenance_plan(cfg: StudyConfig):
    """The :class:`railvti.maintenance.Maintenance` of ``[maintenance]`` (post-tamping model
    :class:`railvti.maintenance.PostTamping`), or None."""
    from .maintenance import Maintenance, PostTamping
    m = cfg.maintenance
    if m is None:
        return None
    return Maintenance(PostTamping(m.residual, m.offset, m.ramp), tamping_days=m.tamping_days,
                       limits=cfg.forecast.limits, automatic=m.automatic, strategy=m.strategy,
                       subsection_length=cfg.run.subsection_length)


def _with_d1_quality(cfg: StudyConfig, res: SectionResult) -> SectionResult:
    """A forecast study keeps the D1 quality per sub-section in the History (and its NetCDF)."""
    if cfg.forecast is None or res.history is None or "sigma_d1" in res.history:
        return res
    from .forecasting import d1_quality
    return dataclasses.replace(res, history=res.history.merge(d1_quality(res.history, cfg.run.subsection_length)))


def _with_traffic_classes(cfg: StudyConfig, res: SectionResult) -> SectionResult:
    """A traffic mix: the History gets each class's vehicle, axles, axle span, speed and load
    cycles per day (next to the loop's per-class forces and shares), and its ``vehicle``
    attribute names the mix (the loop names the first class's vehicle, whose pass is the
    section's first pass)."""
    if not cfg.traffic_classes or res.history is None:
        return res
    from .integrator import axle_span
    classes = cfg.traffic_classes
    mix = cfg.traffic_mix
    hist = res.history.copy()
    if "traffic_class" not in hist.coords:
        # a mix of one class: the loop reports no classes (it is the single-vehicle loop); the
        # class's forces are the History's and its shares are 1
        one = classes[0]
        hist.coords["traffic_class"] = ("traffic_class", [one.name], {"long_name": "traffic class"})
        hist["class_peak_sleeper_force"] = (("day", "traffic_class", "sleeper"),
                                            hist.peak_sleeper_force.values[:, None, :],
                                            {"units": "N", "long_name": "peak sleeper force of the class's pass"})
        hist["class_contact_force_std"] = (("day", "traffic_class"), hist.contact_force_std.values[:, None],
                                           {"units": "N", "long_name": "standard deviation of the contact force of "
                                            "the class's wheels over the section"})
        hist["class_settlement_share"] = (("day", "traffic_class"), np.ones((hist.sizes["day"], 1)),
                                          {"units": "1", "long_name": "share of the settlement rate at the day's "
                                           "forces"})
        hist["class_trains_per_day"] = (("traffic_class",), np.array([mix.classes[0].trains]),
                                        {"units": "1/d", "long_name": "trains per day"})
        hist["class_cycle_share"] = (("traffic_class",), np.ones(1), {"units": "1", "long_name": "share of the load "
                                                                     "cycles"})

    def var(name, data, units, long):
        hist[name] = (("traffic_class",), np.asarray(data), {"units": units, "long_name": long})

    var("class_vehicle", np.array([getattr(c.vehicle, "name", "") for c in classes], dtype=object), "1",
        "vehicle of the class")
    var("class_axles", np.array([c.axles for c in mix], dtype=np.int32), "1", "axles of the class's vehicle")
    var("class_axle_span", [axle_span(c.vehicle) for c in classes], "m",
        "distance from the first to the last axle of the class's vehicle")
    var("class_speed", [c.speed for c in classes], "m/s", "speed of the class")
    var("class_cycles_per_day", [c.cycles_per_day for c in mix], "1/d", "load cycles (axle passes) per day")
    hist.attrs.pop("speed_m_per_s", None)
    hist.attrs.update(vehicle=f"traffic mix: {', '.join(c.name for c in classes)}",
                      first_pass_vehicle=classes[0].name, traffic_classes=len(classes))
    return dataclasses.replace(res, history=hist)


def forecast_name(section_slug: str, variant_label: str) -> str:
    """File stem of a forecast: ``forecast_<section>`` or ``forecast_<section>__<variant>``."""
    return "forecast" + result_name(section_slug, variant_label).removeprefix("history")


def _forecasts(result: StudyResult, tasks, out: Path, progress, warn):
    """With ``[forecast]``: the forecast and the intervention plan of every section and variant,
    the Monte Carlo band of each base section, and ``forecast_<section>...nc``."""
    from .forecasting import forecast
    cfg = result.config
    fc = cfg.forecast
    if fc is None:
        return
    for t in tasks:
        key = (cfg.sections[t.section].name, t.variant)
        r = result.results[key]
        origin = float(r.measured.positions[0]) if r.measured is not None else 0.0
        band = _band(result, t, r, out, progress, warn) if t.variant == "base" else None
        f = forecast(r.history, fc.limits, band=band, percentiles=fc.band_percentiles, extrapolate=fc.extrapolate,
                     origin=origin, calibration=result.calibration)
        f.attrs.update(title=f"railvti forecast: {cfg.name}, section {key[0]}, variant {key[1]}",
                       source=f"railvti {__version__}", Conventions="CF-1.10", section=key[0], variant=key[1],
                       railvti_inputs_sha256=t.inputs_sha256)
        result.forecasts[key] = f
        plan = _plan(r.history, fc, origin, result.calibration, key, warn)
        if plan is not None:
            result.plans[key] = plan
        result.files.append(write_netcdf(f, out / f"{forecast_name(cfg.sections[t.section].slug, t.variant)}.nc"))


def _plan(history, fc, origin, calibration, key, warn):
    """The intervention plan, or None (and a warning) when the calibration is ill-posed and
    ``forecast.allow_ill_posed_calibration`` is not set."""
    from .forecasting import IllPosedCalibrationError, intervention_plan
    try:
        return intervention_plan(history, fc.limits, origin=origin, calibration=calibration,
                                 allow_ill_posed=fc.allow_ill_posed_calibration)
    except IllPosedCalibrationError as exc:
        warn(f"{key[0]} ({key[1]}): {exc}")
        return None


def _band(result: StudyResult, task, r: SectionResult, out: Path, progress, warn):
    """The Monte Carlo crossing days of a base section (``forecast.band_realisations``), or None."""
    from .montecarlo import LogNormalField, forecast_band
    cfg, fc = result.config, result.config.forecast
    if fc.band_realisations < 2:
        return None
    rel = fc.band_relative_std
    if rel is None:
        s, s_std = result.calibration.get("s"), result.calibration.get("s_std")
        if s is None or s_std is None or not (np.isfinite(s_std) and s > 0):
            warn(f"{task.name.removeprefix('history_')}: no forecast band: the settlement coefficient has no "
                 "standard uncertainty (s given, or the calibration did not bound it); set forecast.band_relative_std")
            return None
        rel = float(s_std) / float(s)
    field = (LogNormalField(1.0, fc.band_settlement_cov, fc.band_correlation_length)
             if fc.band_settlement_cov > 0 else None)
    vehicle, speed, traffic = cfg.loop_inputs(cfg.base_variant)
    run = cfg.run
    # the realisations stay in out/.forecast-band: a rerun, or a killed run resumed, reads back
    # each one whose inputs are unchanged (batch.task_digest) instead of running it again
    with _bar(progress, desc=f"band {task.name.removeprefix('history_')}", total=fc.band_realisations,
              unit="run") as bar:
        def cb(done, total, name, _b=bar):
            _b.update(done - _b.n)
        return forecast_band(fc.band_realisations, seed=fc.band_seed, track=r.track, vehicle=vehicle,
                             speed=speed, settlement=cfg.settlement.build(task.s), traffic=traffic,
                             days=r.history.day.values, limits=fc.limits, relative_std=rel, updates=run.updates,
                             maintenance=maintenance_plan(cfg), settlement_field=field,
                             subsection_length=run.subsection_length, store=out / ".forecast-band" / task.name,
                             progress=cb, dt=run.dt, measurement_load=cfg.measurement_load,
                             max_increment=run.max_increment, calibration=result.calibration,
                             **_stiffness_unknown(cfg, r))


def _stiffness_unknown(cfg: StudyConfig, r: SectionResult) -> dict:
    """A section on an assumed stiffness with a coefficient of variation: the band draws it too
    (:func:`railvti.montecarlo.forecast_band` ``stiffness_field``)."""
    from .montecarlo import LogNormalField
    a = r.initialisation.assumed_stiffness if r.initialisation is not None else None
    if a is None or a.cov <= 0:
        return {}
    return dict(stiffness_field=LogNormalField(1.0, a.cov, a.correlation_length),
                loaded_geometry=r.measured.geometry[0], smoothing=cfg.smoothing)


# --------------------------------------------------------------------------- progress
def _bar(progress, **kw):
    """A tqdm bar on stderr: ``progress`` True shows it, False hides it, None: on a terminal only."""
    return tqdm(file=sys.stderr, disable=None if progress is None else not progress, leave=False,
                dynamic_ncols=True, **kw)


@contextlib.contextmanager
def _ticking(progress, desc):
    """A bar that shows the elapsed time of work that reports no progress (the calibration)."""
    bar = _bar(progress, desc=desc, total=None, bar_format="{desc} {elapsed}")
    stop = threading.Event()
    thread = threading.Thread(target=lambda: [bar.refresh() for _ in iter(lambda: stop.wait(0.5), True)],
                              daemon=True)
    thread.start()
    try:
        yield bar
    finally:
        stop.set()
        thread.join(2.0)
        bar.close()


# --------------------------------------------------------------------------- calibration
def _calibrate(cfg: StudyConfig, sections, out: Path, resume: bool, progress, warn, rail_irregularities):
    st = cfg.settlement
    if st.law != "linear_hettler":
        return None, dict(method="given", law=st.law)
    s_given = dict(st.params).get("s")
    if s_given is not None:
        return float(s_given), dict(method="given", s=float(s_given), message="s given by the user, not calibrated")
    from .calibration import calibrate_settlement
    vals = {k: v for k, v in cfg.values.items() if k not in ("output", "variants", "study")}
    key = digest("railvti.runner.calibration", vals, [_section_inputs(sc) for sc in cfg.sections], __version__)
    path = out / CALIBRATION
    if resume and path.exists():
        try:
            stored = json.loads(path.read_text())
            # a calibration stored before its quality was judged (no explained share) is redone
            if stored.get("key") == key and "explained_share" in stored:
                log.info("calibration: reusing %s (s = %.4g)", path, stored["s"])
                if stored.get("ill_posed"):
                    warn(f"calibration: {stored.get('message', 'ill-posed')}")
                return float(stored["s"]), {k: v for k, v in stored.items() if k != "key"}
        except (ValueError, KeyError, OSError):
            pass
    log.info("calibrating s (%s) on %d section(s)...", st.method, len(sections))
    t0 = time.perf_counter()
    tracks = [build_track(cfg, sec, cfg.base_variant, irr)[0] for sec, irr in zip(sections, rail_irregularities)]
    with _ticking(progress, f"calibrating s ({st.method})"):
        vehicle, speed, traffic = cfg.loop_inputs()
        cal = calibrate_settlement(sections, vehicle, speed, traffic, st.method, alpha=st.alpha,
                                   rail=cfg.rail, load=cfg.measurement_load, damping=cfg.support_damping,
                                   smoothing=cfg.smoothing, updates=cfg.run.updates, dt=cfg.run.dt,
                                   max_increment=cfg.run.max_increment, tracks=tracks,
                                   geometry_band=cfg.geometry_band)
    if not (np.isfinite(cal.s) and cal.s > 0):
        raise StudyError(f"settlement.s = 'calibrate' ({st.method}): the calibration failed: {cal.message}; "
                         "give s in the config (e.g. s = 4e-9) or use more geometry runs")
    if cal.ill_posed:
        warn(f"calibration: {cal.message}")
    else:
        log.info("calibration: %s (%.1f s)", cal.message, time.perf_counter() - t0)
    info = dict(method=cal.method, s=float(cal.s), s_std=float(cal.s_std), ill_posed=bool(cal.ill_posed),
                misfit=float(cal.misfit), iterations=int(cal.iterations), message=cal.message)
    info.update(cal.quality())  # explained share, runs, span, reasons: every forecast carries them
    s_map = {name: np.asarray(m, float).tolist() for name, m in (getattr(cal, "s_map", None) or {}).items()
             if m is not None}
    atomic_write(path, json.dumps(dict(info, s_map=s_map, key=key), indent=2))
    return float(cal.s), dict(info, s_map=s_map)


# --------------------------------------------------------------------------- study
def run_study(config, *, resume: bool = True, progress: bool | None = False, output=None,
              scheduler=None, n_workers: int | None = None) -> StudyResult:
    """Run a whole study: calibration, every section and variant, tables, figures, report.

    Parameters
    ----------
    config : StudyConfig or path
        The study (a path is read with :func:`railvti.config.load_config`).
    resume : bool
        Reuse finished results and checkpoints of an earlier (killed) run of the same inputs.
        ``False`` recomputes everything.
    progress : bool or None
        Progress bars (tqdm) on stderr: True always, False never (default), None on a terminal.
    output : path, optional
        Output folder instead of the config's ``[output] folder``.
    scheduler : str, optional
        Run the tasks with :func:`railvti.batch.run_tasks` on dask: ``"local"`` (a new local
        cluster of ``n_workers`` processes), a scheduler address (``"tcp://host:8786"``) or
        ``"sync"``. ``None`` (default): one after the other in this process.
    n_workers : int, optional
        Workers of the local dask cluster.

    Returns
    -------
    StudyResult
        Every section and variant's :class:`~railvti.results.SectionResult`, the calibration,
        the warnings of the run and the files written.

    Raises
    ------
    ConfigError, StudyError
        Bad inputs (nothing written for a ConfigError).

    References
    ----------
    .. [1] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE
       Part F (2021), DOI 10.1177/09544097211024803 (the study: initialisation, calibration,
       prediction, Tables 3 and 4).
    """
    t0 = time.perf_counter()
    cfg = config if isinstance(config, StudyConfig) else load_config(config)
    found: list[str] = []

    def warn(message):
        log.warning("%s", message)
        found.append(message)

    for w in cfg.warnings:
        warn(w)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sections = cfg.read_sections()  # every input checked before anything is written
        irrs = cfg.rail_irregularities(sections)
    for w in dict.fromkeys(str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)):
        warn(w)
    _warn_intervals(cfg, sections, warn)
    out = Path(output) if output is not None else cfg.output.folder
    out.mkdir(parents=True, exist_ok=True)
    remove_stale(out)
    earlier = _earlier_outputs(out)
    _note_outputs(out, earlier | _planned_outputs(cfg))
    if not resume:
        for f in [out / SUMMARY, out / CALIBRATION, *(out / CHECKPOINTS).glob("*")]:
            if f.is_file():
                f.unlink()
    elif (out / SUMMARY).exists():
        (out / SUMMARY).unlink()  # the study is no longer finished until this run is

    s, cal = _calibrate(cfg, sections, out, resume, progress, warn, irrs)
    tasks = [dataclasses.replace(t, resume=resume) for t in study_tasks(cfg, s, cal, out, irrs)]
    log.info("%d task(s): %d section(s) x %d variant(s)", len(tasks), len(cfg.sections), len(cfg.all_variants()))
    if scheduler is None:
        results = _run_local(tasks, sections, cfg, progress)
    else:
        results = _run_batch(tasks, out, scheduler, n_workers, resume, progress)
    for t in tasks:
        for w in results[t.name].warnings:
            found.append(f"{t.name.removeprefix('history_')}: {w}")

    result = StudyResult(config=cfg, sections=sections, s=s, calibration={k: v for k, v in cal.items()
                                                                          if k != "s_map"},
                         results={(cfg.sections[t.section].name, t.variant): results[t.name] for t in tasks},
                         warnings=found, folder=out,
                         rail_irregularities={sc.name: irr for sc, irr in zip(cfg.sections, irrs)})
    result.files = [out / f"{t.name}.nc" for t in tasks]
    _forecasts(result, tasks, out, progress, warn)
    _write_outputs(result, out)
    result.elapsed_s = time.perf_counter() - t0
    summary = dict(railvti_version=__version__, study=cfg.name, config=cfg.source,
                   sections=[sc.name for sc in cfg.sections], variants=[v.label for v in cfg.all_variants()],
                   settlement=dict(law=cfg.settlement.law, **result.calibration),
                   speed_m_per_s=None if cfg.traffic_classes else cfg.run.speed,
                   passes_per_day=cfg.cycles_per_day,
                   **({"traffic": _traffic_summary(result)} if cfg.traffic_classes else {}),
                   supports=cfg.supports,
                   initialisation_stiffness={name: r.initialisation.stiffness_source
                                             for (name, label), r in result.results.items() if label == "base"},
                   rail_irregularity={name: None if irr is None else irr.to_attrs(prefix="")
                                      for name, irr in result.rail_irregularities.items()},
                   synthetic=any(sec.metadata.get("synthetic") for sec in sections),
                   quality_trends=_trends_summary(result),
                   elapsed_s=result.elapsed_s, files=[Path(f).name for f in result.files] + [SUMMARY],
                   warnings=result.warnings, errors=result.errors, model_range=_validity_summary(result),
                   **({"forecast": _forecast_summary(result)} if result.forecasts else {}))
    if cal.get("method") not in (None, "given") and (out / CALIBRATION).is_file():
        summary["files"].insert(-1, CALIBRATION)  # kept so that a rerun need not calibrate again
    _remove_earlier(out, earlier, set(summary["files"]))
    result.files.append(atomic_write(out / SUMMARY, json.dumps(summary, indent=2, default=str)))
    (out / MANIFEST).unlink(missing_ok=True)
    ck = out / CHECKPOINTS
    if ck.is_dir():
        for f in ck.glob("*"):
            f.unlink()
        ck.rmdir()
    return result


def _trends_summary(result: StudyResult) -> list:
    """``summary.json``'s Figure-2 commentary: the measured and the model trend of sigma and
    peak-to-peak per section, whether they differ and the words (:func:`railvti.trends.quality_trends`)."""
    from .trends import quality_trends
    try:
        return [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()}
                for r in quality_trends(result)]
    except Exception as exc:  # the commentary must never cost the computed results
        result.errors.append(f"quality trends: {type(exc).__name__}: {exc}")
        return []


def _earlier_outputs(out: Path) -> set:
    """The names of the files railvti wrote into ``out`` before: those of its ``summary.json``
    and those an interrupted run listed in the manifest."""
    names = set()
    for path, key in ((out / SUMMARY, "files"), (out / MANIFEST, "files")):
        try:
            names |= {str(n) for n in json.loads(path.read_text(encoding="utf-8")).get(key, [])}
        except (OSError, ValueError, AttributeError):
            continue  # no such file, or not railvti's: nothing is known to be railvti's
    return {n for n in names if n and n == Path(n).name and n not in (".", "..")}


def _planned_outputs(cfg: StudyConfig) -> set:
    """The names of the files a run of ``cfg`` writes before its tables (results, forecasts,
    the calibration): listed in the manifest before they are written."""
    names = {CALIBRATION}
    for sc in cfg.sections:
        for v in cfg.all_variants():
            names.add(f"{result_name(sc.slug, v.label)}.nc")
            if cfg.forecast is not None:
                names.add(f"{forecast_name(sc.slug, v.label)}.nc")
    return names


def _note_outputs(out: Path, names) -> None:
    atomic_write(out / MANIFEST, json.dumps({"files": sorted(names)}, indent=1))


def _remove_earlier(out: Path, earlier: set, kept: set) -> None:
    """Delete the earlier outputs (:func:`_earlier_outputs`) this run did not write."""
    for name in sorted(earlier - kept):
        path = out / name
        if path.is_file() and not path.is_symlink():
            log.info("removing %s: an output of an earlier run that this study does not write", path)
            path.unlink()


def _validity_summary(result: StudyResult) -> dict:
    """Per section and variant: did the loop stay within its model's range (:func:`railvti.simulate`)."""
    out = {}
    for (section, variant), r in result.results.items():
        h = r.history
        if h is None or "model_valid" not in h.attrs:
            continue
        key = section if variant == "base" else f"{section}__{variant}"
        out[key] = dict(valid=bool(int(h.attrs["model_valid"])), valid_until_day=float(h.attrs["valid_until_day"]),
                        invalid_from_day=float(h.attrs["invalid_from_day"]),
                        invalid_reason=str(h.attrs.get("invalid_reason", "")))
    return out


def _forecast_summary(result: StudyResult) -> dict:
    """``summary.json``'s forecast: the limits (source, verification per value, quality classes)
    and, per section and variant, the last day of the plan that is a result."""
    lim = result.config.forecast.limits
    return dict(limits_source=lim.source, limits_verified=bool(lim.verified), limits_unverified=list(lim.unverified),
                speed_class=lim.speed_class, quality_classes={n: v * 1e3 for n, v in lim.quality_classes},
                quality_classes_unit="mm",
                plans={(s if v == "base" else f"{s}__{v}"): dict(model_valid=bool(p.attrs.get("model_valid", True)),
                                                                valid_until_day=float(p.attrs.get("valid_until_day",
                                                                                                  np.nan)))
                       for (s, v), p in result.plans.items()})


def _traffic_summary(result: StudyResult) -> dict:
    """``summary.json``'s traffic mix: the classes (:func:`railvti.tables.traffic_class_rows`)
    and, per section and variant, each class's forces and shares (:func:`railvti.tables.traffic_rows`)."""
    from .tables import traffic_class_rows, traffic_rows
    per = {}
    for row in traffic_rows(result):
        key = row["section"] if row["variant"] == "base" else f"{row['section']}__{row['variant']}"
        per.setdefault(key, []).append({k: v for k, v in row.items() if k not in ("section", "variant")})
    return dict(cycles_per_day=result.config.cycles_per_day, classes=traffic_class_rows(result), sections=per)


def _write_outputs(result: StudyResult, out: Path):
    """Tables, the config as run, figures and the report; a failed figure or report is recorded
    in ``result.errors`` and does not cost the computed results."""
    from . import plotting, report, tables
    cfg = result.config
    result.files += tables.write_tables(out, result, markdown=cfg.output.markdown)
    if all(sc.data is None for sc in cfg.sections):
        result.files.append(atomic_write(out / "study_config.toml", cfg.to_toml()))
    if cfg.output.figures:
        try:
            result.files += plotting.study_figures(out, result)
        except Exception as exc:
            log.error("figures failed: %s: %s", type(exc).__name__, exc)
            result.errors.append(f"figures: {type(exc).__name__}: {exc}")
    if cfg.output.report:
        try:
            result.files.append(report.write_report(out, result))
        except Exception as exc:
            log.error("report failed: %s: %s", type(exc).__name__, exc)
            result.errors.append(f"report: {type(exc).__name__}: {exc}")


def _warn_intervals(cfg, sections, warn):
    if cfg.run.updates != "days":
        return
    longest = max(float(np.max(np.diff(run_output_days(cfg.run.days, sec.days)), initial=0)) for sec in sections)
    if longest > 60:
        warn(f"run.updates = 'days': one settlement update per output interval, and the longest interval is "
             f"{longest:g} days; such long explicit updates are inaccurate (intervals past the stability bound "
             "are subdivided; set run.updates = 'auto' or a number of days)")


def _run_local(tasks, sections, cfg, progress) -> dict:
    results = {}
    with _bar(progress, desc="sections", total=len(tasks), unit="task") as outer:
        for t in tasks:
            sec = sections[t.section]
            horizon = float(output_days(cfg, sec)[-1])
            outer.set_postfix_str(t.name.removeprefix("history_"))
            with _bar(progress, desc="day", total=horizon, unit="d") as inner:
                def cb(day, n_up, _b=inner):
                    _b.update(float(day) - _b.n)
                    _b.set_postfix_str(f"{n_up} updates", refresh=False)
                res = run_section(t, progress=cb)
            results[t.name] = res
            log.info("%s: %s", t.name, "already done, skipped" if res.from_file else "done")
            outer.update(1)
    return results


def _run_batch(tasks, out, scheduler, n_workers, resume, progress) -> dict:
    from . import batch
    results, todo = {}, []
    for t in tasks:
        path = out / f"{t.name}.nc"
        stored = _read_result(path, t) if resume else None
        if stored is not None:
            results[t.name] = stored
            continue
        path.unlink(missing_ok=True)
        todo.append(batch.Task(name=t.name, func=_batch_dataset, kwargs={"task": t}))
    computed: dict = {}
    sched = None if scheduler == "local" else scheduler
    with _bar(progress, desc="sections", total=len(todo), unit="task") as bar:
        def cb(done, total, name):
            bar.update(done - bar.n)
            bar.set_postfix_str(name.removeprefix("history_"))
        if todo:
            batch.run_tasks(todo, out, scheduler=sched, n_workers=n_workers, progress=cb, check_inputs=resume,
                            keep=computed)
    by_name = {t.name: t for t in tasks}
    for name, ds in computed.items():
        t = by_name[name]
        variant = {v.label: v for v in t.config.all_variants()}[t.variant]
        results[name] = dataclasses.replace(SectionResult.from_dataset(ds, variant.rail,
                                                                       t.config.sections[t.section].name,
                                                                       rail_irregularity=t.rail_irregularity),
                                            from_file=False)
    for t in tasks:
        if t.name not in results:  # finished by an earlier batch run of the same inputs
            results[t.name] = _read_result(out / f"{t.name}.nc", t)
        if t.checkpoint:
            Path(t.checkpoint).unlink(missing_ok=True)
    return results
