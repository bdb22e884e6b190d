"""The vehicle-track interaction loop: pass -> peak sleeper forces -> settlement -> next pass
(docs/theory.md "Overview of the loop"; Kumar et al. 2021, Figure 5).

The settlement update is explicit: the peak forces of one pass are held fixed over the passes of
one update interval (paper: "F_i is assumed to be not changing within this time duration"). Too
long an interval overshoots (high sleepers over-settle and the geometry oscillates); past the
stability bound ``lambda_max dN < 2`` (docs/levelling.md, :mod:`railvti.stability`) the
sleeper-to-sleeper pattern grows without limit. The loop therefore never runs an update past
that bound: an interval that would is split into equal, shorter updates, and a
:class:`StabilityWarning` says so. Within the bound, the interval can be chosen adaptively: no
sleeper settles more than ``max_increment`` per update.

The loop also watches whether it is still within its model (:class:`ModelRange`): the standard
deviation of the loaded geometry and the settlement within a plausible range for the linearised
settlement law, and no more sleepers out of compression, or without positive support under the
measurement load, than on day 0. From the first update that leaves the range the History is
marked invalid (``valid_until_day``); ``stop_when_invalid`` ends the run there. Repeated warnings
of the loop are collapsed into one line with their count and first and last day
(:func:`collapse_warnings`).
"""
from __future__ import annotations

import json
import logging
import re
import warnings

import numpy as np
import xarray as xr

from ._store import digest
from ._plausible import check as check_plausible
from ._validate import check_positive
from .integrator import simulate_pass
from .quality import quality_indices, standard_deviation
from .results import SectionResult
from .loop import CHECKPOINT_FORMAT, LoopSettings, LoopState, ModelRange, support_counts
from .settlement import SettlementLaw
from .stability import STABILITY_BOUND, UPDATE_LIMIT, UpdateStability, settlement_gain
from .track import StaticState, Track
from .traffic import Traffic
from .vehicle import Vehicle

log = logging.getLogger(__name__)

__all__ = ["simulate", "simulate_section", "collapse_warnings", "LoopSettings", "LoopState", "ModelRange",
           "StabilityWarning", "ModelRangeWarning", "support_counts", "CHECKPOINT_FORMAT"]


_DAYS = re.compile(r"^days? (-?[0-9.]+(?:e[+-]?\d+)?)(?:-([0-9.]+(?:e[+-]?\d+)?))?: ")
_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?")


def collapse_warnings(messages) -> list:
    """Repeated warnings as one line each: messages that start with ``day D:`` or ``days A-B:``
    and differ only in their numbers become ``days first-last (n times): text``, where every
    number that varies is shown as its range ``lo-hi``. Others are kept once, in order."""
    groups = {}
    for m in messages:
        mt = _DAYS.match(m)
        if mt is None:
            groups.setdefault(("", m), [m])
            continue
        body = m[mt.end():]
        g = groups.setdefault((_NUMBER.sub("#", body), ""), [])
        g.append((float(mt.group(1)), float(mt.group(2) or mt.group(1)), body))
    out = []
    for (template, plain), g in groups.items():
        if plain:
            out.append(plain)
            continue
        if len(g) == 1:
            a, b, body = g[0]
            out.append(f"day {a:g}: {body}" if a == b else f"days {a:g}-{b:g}: {body}")
            continue
        nums = np.array([[float(x) for x in _NUMBER.findall(body)] for _, _, body in g])
        parts = template.split("#")
        text = parts[0]
        for k, rest in enumerate(parts[1:]):
            lo, hi = nums[:, k].min(), nums[:, k].max()
            text += (f"{lo:g}" if lo == hi else f"{lo:g}-{hi:g}") + rest
        out.append(f"days {g[0][0]:g}-{g[-1][1]:g} ({len(g)} times): {text}")
    return out

def simulate_section(track: Track, vehicle: Vehicle, speed: float, settlement: SettlementLaw | None = None,
                     traffic: Traffic | None = None, days=None, updates=None, *, settings: LoopSettings | None = None,
                     progress=None, checkpoint=None, maintenance=None, **legacy) -> SectionResult:
    """The per-section task of every study, split line and Monte Carlo run: the first pass over a
    track and, with a settlement law, the settlement loop.

    Parameters are those of :func:`simulate` (without ``settlement``, ``traffic`` and ``days``
    only the pass is run). Every warning raised is kept in the result, in the order raised (the
    loop's from its History, so those of a run resumed from a checkpoint are complete).

    Returns
    -------
    SectionResult
        ``track``, ``first_pass`` and, for the loop, ``history`` and ``settlement_rate`` (mean
        settlement per pass over the first day [m]).

    References
    ----------
    .. [1] N. Kumar, C. Kossmann, S. Scheriau, K. Six, Proc IMechE Part F (2021),
       DOI 10.1177/09544097211024803, Figure 5; docs/theory.md, "Overview of the loop".
    """
    s = LoopSettings.of(settings, legacy, where="simulate_section", updates=updates)
    hist = rate = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if traffic is not None and not isinstance(traffic, Traffic):  # a TrafficMix: its first class
            classes = _traffic_classes(vehicle, speed, traffic)
            first = simulate_pass(track, classes[0][0], classes[0][1], s.dt, **s.options)
        else:
            first = simulate_pass(track, vehicle, speed, s.dt, **s.options)
        if settlement is not None:
            if traffic is None or days is None:
                raise ValueError("the loop needs settlement, traffic and days together")
            hist = simulate(track, vehicle, speed, settlement, traffic, days, settings=s, progress=progress,
                            checkpoint=checkpoint, maintenance=maintenance)
            if isinstance(traffic, Traffic) and len(first.axle_offsets) == 1:
                ppd = traffic.passes_per_day
                rate = settlement.settlement(first.peak_sleeper_force, 0.0, ppd) / ppd
            elif hist.sizes["day"] > 1:
                # several axles: the settlement per load cycle of the first output interval
                rate = hist.settlement.values[1] / float(hist.passes.values[1])
    loop = json.loads(hist.attrs.get("warnings", "[]")) if hist is not None else []
    others = [str(w.message) for w in caught if not issubclass(w.category, DeprecationWarning)
              and str(w.message) not in loop]
    return SectionResult(track=track, first_pass=first, history=hist, settlement_rate=rate,
                         warnings=tuple(dict.fromkeys(others + loop)))


def _check_days(days):
    d = np.atleast_1d(np.asarray(days, dtype=float))
    if d.ndim != 1 or d.size == 0:
        raise ValueError("days: expected a number (horizon) or a 1-D list of days")
    if not np.isfinite(d).all() or (d < 0).any():
        i = int(np.argmax(~np.isfinite(d) | (d < 0)))
        raise ValueError(f"days[{i}] = {d[i]!r}: days must be finite and >= 0")
    if d.size == 1:
        d = np.array([0.0, d[0]]) if d[0] > 0 else np.array([0.0])
    if (np.diff(d) <= 0).any():
        i = int(np.argmax(np.diff(d) <= 0)) + 1
        raise ValueError(f"days[{i}] = {d[i]!r}: days must be strictly increasing")
    if d[0] != 0.0:
        d = np.concatenate([[0.0], d])
    return d


def simulate(track: Track, vehicle, speed: float | None, settlement: SettlementLaw, traffic, days,
             updates=None, *, settings: LoopSettings | None = None, progress=None, checkpoint=None,
             maintenance=None, **legacy) -> xr.Dataset:
    """Evolve the track geometry over days of traffic (the loop of pass, peak sleeper forces,
    settlement ``dh = S(F, N, N + dN)`` of the law and next pass on the settled track).

    Parameters
    ----------
    track : Track
        Day-0 track (e.g. from :func:`railvti.initialise`).
    vehicle : Vehicle, Car or Train, or None
        The traffic's vehicle (None with a :class:`~railvti.TrafficMix`, whose classes name theirs).
    speed : float or None
        Vehicle speed [m/s] (None with a TrafficMix).
    settlement : SettlementLaw
        e.g. ``LinearHettler(s)``, the paper's law (eq. 20).
    traffic : Traffic or TrafficMix
        Days into passes of ``vehicle`` (one pass = one axle), or several classes, each with its
        vehicle, speed and trains per day: every update runs one pass per class, and each axle's
        forces settle the track by its share ``f_ca`` of the load cycles,
        ``dh = sum_{c, a} f_ca S(F_ca, N, N + dN)`` (docs/theory.md, "Traffic").
    days : float or array_like
        Output days [d]: a number is the horizon, a list the days of output; day 0 always.
    updates : "days", "auto" or float, optional
        The updates policy (:class:`~railvti.loop.LoopSettings`; default ``settings.updates``).
    settings : LoopSettings, optional
        Time step [s], updates, largest increment [m], measurement load [N], pass options,
        sub-section length [m], model range and ``stop_when_invalid`` (the History then ends at
        the last output day before the model's range is left).
    progress : callable, optional
        Called as ``progress(day, n_updates)`` after every update.
    checkpoint : path, optional
        File of the loop state (:meth:`~railvti.loop.LoopState.save`) after every update. If it
        belongs to the same inputs (a digest of every element of every input) the loop resumes
        from it with a result identical to an uninterrupted run; if to other inputs, a ValueError.
        It is left in place (the caller removes it once the result is stored).
    maintenance : Maintenance, optional
        Tamping (:class:`railvti.maintenance.Maintenance`) on planned days (each also an output
        day) and/or at the intervention limit, an event after the settlement of an update and
        before the next pass: the post-tamping geometry (:func:`railvti.maintenance.tamp`) and
        the law restarted under the worked sleepers (:class:`railvti.settlement.LawState`).
    **legacy
        The old keywords of the settings (``dt``, ``measurement_load``, ``max_increment``,
        ``subsection_length``, ``pass_options``, ``model_range``, ``stop_when_invalid``).

    Returns
    -------
    xarray.Dataset
        The History: ``height``, mean-free ``loaded_geometry``, ``settlement`` and
        ``peak_sleeper_force`` [m, N] over ``day`` x ``sleeper``; per day ``sigma``,
        ``peak_to_peak``, their sub-section ranges, ``passes``, ``updates`` and
        ``update_stability`` (largest ``lambda_max dN``, ``<= 1``); with ``maintenance`` also the
        D1 quality per sub-section and the tampings (:func:`_maintenance_variables`). Attributes
        ``model_valid``, ``valid_until_day``, ``invalid_from_day``, ``invalid_reason`` and
        ``warnings`` (JSON list, repeated ones collapsed, :func:`collapse_warnings`).

    Warns
    -----
    StabilityWarning
        An output interval was split into updates within the stability bound (module notes).
    ModelRangeWarning
        The loop left its model's range (once, on the first day).
    RuntimeWarning
        Sleepers lost compression after an update. All are issued when the run ends.

    References
    ----------
    .. [1] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE
       Part F (2021), DOI 10.1177/09544097211024803, Figure 5 and eq. (20).
    .. [2] docs/theory.md, "Overview of the loop" and "Settlement laws"; docs/levelling.md,
       section (c), for the stability bound of the explicit update.
    """
    s = LoopSettings.of(settings, legacy, where="simulate", updates=updates)
    if not isinstance(settlement, SettlementLaw):
        raise TypeError("settlement must be a railvti.settlement.SettlementLaw (e.g. LinearHettler(s=2e-9))")
    loop = _Loop(track, _traffic_classes(vehicle, speed, traffic), settlement, s, days, maintenance)
    fingerprint = digest("railvti.simulate", track, vehicle, None if speed is None else float(speed), settlement,
                         traffic, loop.days, s.updates, float(s.dt), float(s.measurement_load),
                         float(s.max_increment), s.options, *(() if maintenance is None else (maintenance,)),
                         *(() if s.model_range is None and not s.stop_when_invalid
                           else (loop.model_range, bool(s.stop_when_invalid))))
    state = LoopState.load(checkpoint, fingerprint)
    if state is None:
        state = loop.start()
        state.save(checkpoint, fingerprint)
    else:
        log.info("resuming from %s at day %g (%d updates)", checkpoint, state.day, state.updates)
    for target in loop.days[1:]:
        if loop.stopped(state):
            break
        if target > state.records[-1]["day"] + 1e-9:
            loop.interval(state, target, lambda: state.save(checkpoint, fingerprint), progress)
    hist = loop.history(state)
    for message in json.loads(hist.attrs["warnings"]):
        warnings.warn(message, _category(message), stacklevel=2)
    return hist


class _Loop:
    """One run of :func:`simulate`: its inputs, fixed for the run, and the steps that advance a
    :class:`~railvti.loop.LoopState`. What changes during the run is in the state, passed
    explicitly; here only caches of fixed answers are filled (the day-0 static state and counts)."""

    def __init__(self, track, classes, settlement, settings: LoopSettings, days, maintenance):
        s = settings
        check_positive("max_increment", s.max_increment, unit="m")
        out_days = _check_days(days)
        check_plausible("horizon", "days", float(out_days[-1]), what="last output day")
        if maintenance is not None:
            from .maintenance import Maintenance
            if not isinstance(maintenance, Maintenance):
                raise TypeError("maintenance must be a railvti.maintenance.Maintenance")
            maintenance.check_horizon(float(out_days[-1]))
            out_days = np.union1d(out_days, np.asarray(maintenance.tamping_days, float))
        self.max_days = np.inf if s.updates in ("days", "auto") else check_positive("updates", s.updates,
                                                                                     unit="days")
        self.track, self.classes, self.law, self.s, self.days = track, classes, settlement, s, out_days
        # the load cycles per day of all classes and each (class, axle)'s share of them
        self.ppd = sum(tr * ax for _, _, tr, ax, _ in classes) if len(classes) > 1 else classes[0][2] * classes[0][3]
        self.share = np.concatenate([np.full(ax, tr / self.ppd) for _, _, tr, ax, _ in classes])
        self.spans = _class_rows(classes)
        self.model_range = s.range
        # the day-0 track's static state: the settled tracks' share its matrices (StaticState)
        self.static0 = StaticState(track)
        self.care = None if maintenance is None else _Care(maintenance, self.static0, s.measurement_load)
        self.stability = UpdateStability(self.static0)
        self.h0 = track.height
        self.counts0 = None  # the day-0 support counts, from the first check on (module ModelRange)

    # F (state.force): the peak forces of every axle of every class, one row each; with one row
    # (the paper's single vehicle) the settlement and its gain are the law's own, unweighted
    def _settlement(self, state, f, step):
        if state.law is None:
            return self.law.settlement(f, state.passes, state.passes + self.ppd * step)
        return state.law.settlement(self.law, f, self.ppd * step)

    def increment(self, state, step):
        F = state.force
        if F.shape[0] == 1:
            return self._settlement(state, F[0], step)
        return sum(self.share[r] * self._settlement(state, F[r], step) for r in range(F.shape[0]))

    def _gain(self, state, f, step):
        if state.law is None:
            return settlement_gain(self.law, f, state.passes, state.passes + self.ppd * step)
        gain = np.zeros(self.track.n_sleepers)
        for n0, mask in state.law.groups():
            g = settlement_gain(self.law, f, n0, n0 + self.ppd * step)
            gain = g if mask is None else np.where(mask, g, gain)
        return gain

    def update_factor(self, state, step):
        F = state.force
        if F.shape[0] == 1 and state.law is None:
            return self.stability.update_factor(self.law, F[0], state.passes, state.passes + self.ppd * step)
        if F.shape[0] == 1:
            return self.stability.factor(self._gain(state, F[0], step))
        return self.stability.factor(sum(self.share[r] * self._gain(state, F[r], step) for r in range(F.shape[0])))

    def passes(self, current):
        """One pass of each class: the axles' peak forces (rows) and each class's contact force spread."""
        results = [simulate_pass(current, veh, v, self.s.dt, **self.s.options) for veh, v, _, _, _ in self.classes]
        rows = np.concatenate([r.axle_peak_sleeper_force for r in results], axis=0)
        return rows, [float(np.std(r.contact_force[r.section_steps()])) for r in results]

    def record(self, state, static, stds):
        """The state of an output day into ``state.records`` (``static``: the day's
        :class:`~railvti.track.StaticState`)."""
        z = static.loaded_geometry(self.s.measurement_load)
        F = state.force
        # each class's settlement over the next day at the day's forces (its share of the
        # settlement): only for mixes, where it is reported
        rate = [0.0] if len(self.classes) == 1 else [
            float(np.mean(sum(self.share[r] * self._settlement(state, F[r], 1.0) for r in range(a, b))))
            for a, b in self.spans]
        state.records.append(dict(day=state.day, height=np.array(state.height, float), geometry=z - z.mean(),
                                  force=F.max(axis=0), passes=state.passes, updates=state.updates,
                                  contact_std=state.contact_std, stability=state.interval_factor,
                                  class_force=np.stack([F[a:b].max(axis=0) for a, b in self.spans]),
                                  class_std=np.array(stds), class_rate=np.array(rate)))

    def warn(self, state, message):
        # the loop's warnings go into the History (attribute "warnings") and the checkpoint, and
        # are issued collapsed at the end, so that a resumed run reports those of its first part too
        if not any(m.split(": ", 1)[-1][:40] == message.split(": ", 1)[-1][:40] for m in state.warnings):
            log.info("%s", message)
        state.warnings.append(message)

    def start(self) -> LoopState:
        """The day-0 state: the first pass on the track, recorded."""
        F, stds = self.passes(self.track)
        state = LoopState(height=np.array(self.track.height, dtype=float), force=F, contact_std=stds[0])
        if self.care is not None:
            self.care.start(state)
        self.record(state, self.static0, stds)
        return state

    def stopped(self, state) -> bool:
        return self.s.stop_when_invalid and not state.valid

    def step_length(self, state, target):
        """The next update's length [d] and settlement [m]: the rest of the interval, at most
        ``max_days``, shortened for ``updates="auto"`` and split to stay within the stability bound."""
        step = min(target - state.day, self.max_days)
        dh = self.increment(state, step)
        if self.s.updates == "auto":
            # shorten the interval until no sleeper settles more than max_increment
            big, inc = float(np.max(dh)), self.s.max_increment
            while big > inc:
                step *= 0.5 * inc / big if big > 2 * inc else 0.5
                dh = self.increment(state, step)
                big = float(np.max(dh))
        # never past the stability bound of the explicit update (docs/levelling.md): split the
        # rest of the interval into equal updates that each stay within UPDATE_LIMIT
        factor = self.update_factor(state, step)
        while factor > UPDATE_LIMIT:
            step /= max(int(np.ceil(factor / UPDATE_LIMIT * (1.0 + 1e-9))), 2)
            dh = self.increment(state, step)
            factor = self.update_factor(state, step)
            state.subdivided = True
        state.interval_factor = max(state.interval_factor, factor)
        return step, dh

    def update(self, state, target):
        """One settlement update, the interventions at its end and the pass on the new track;
        returns the new track's :class:`~railvti.track.StaticState` and the classes' contact
        force spreads."""
        step, dh = self.step_length(state, target)
        state.height = state.height - dh
        state.passes += self.ppd * step
        state.day = state.day + step if target - (state.day + step) > 1e-9 else target
        state.updates += 1
        static = self.static0.with_height(state.height)
        if self.care is not None:
            # interventions are events at the update boundary: after the settlement, before
            # the pass on the new track
            state.law.advance(self.ppd * step)
            state.height = self.care.intervene(state, static, lambda m: self.warn(state, m))
            static = self.static0.with_height(state.height)
        F_prev, (state.force, stds) = state.force, self.passes(static.track)
        n_lift = int(np.sum(state.force.max(axis=0) <= 0.0))
        if n_lift > int(np.sum(F_prev.max(axis=0) <= 0.0)):
            # sleepers that hang on the rail: an interval too long for the explicit update
            # (docs/levelling.md), or heights that really leave sleepers unsupported
            self.warn(state, f"day {state.day:g}: {n_lift} sleeper(s) no longer in compression after the update "
                             f"(peak force <= 0); the update interval may be too long for the explicit settlement "
                             f"update; use updates='auto' or shorter intervals")
        state.contact_std = stds[0]
        if state.valid:
            self.check_range(state, static)
        return static, stds

    def check_range(self, state, static):
        """Mark the state invalid from the first update outside the model's range."""
        load = self.s.measurement_load
        if self.counts0 is None:
            self.counts0 = support_counts(self.track, self.static0.loaded_geometry(load),
                                          state.records[0]["force"])
        why = self.model_range.violation(static.track, self.h0, static.loaded_geometry(load),
                                         state.force.max(axis=0), self.counts0)
        if why:
            state.validity.update(day=state.day, reason=why)
            self.warn(state, f"day {state.day:g}: the forecast leaves the range of its model ({why}; "
                             f"docs/theory.md, \"The model's range\"); nothing after day "
                             f"{state.validity['last']:g} is a valid result"
                      + (" and the run stops" if self.s.stop_when_invalid else ""))
        else:
            state.validity["last"] = state.day

    def interval(self, state, target, save, progress):
        """Updates until the output day ``target``, each saved (``save()``) and reported."""
        start = state.records[-1]["day"]
        if state.valid:
            state.validity["last"] = state.day
        while state.day < target - 1e-9:
            static, stds = self.update(state, target)
            on_target = abs(state.day - target) < 1e-9
            if on_target and not self.stopped(state):
                self.record(state, static, stds)
                if state.subdivided:
                    self.warn(state, f"days {start:g}-{target:g}: an update over this interval would have exceeded "
                                     f"the stability bound of the explicit settlement update (lambda_max dN < "
                                     f"{STABILITY_BOUND:g}, docs/levelling.md); the interval was subdivided into "
                                     f"{state.records[-1]['updates'] - state.records[-2]['updates']} updates of "
                                     f"lambda_max dN <= {UPDATE_LIMIT:g} each")
            if on_target:
                state.interval_factor, state.subdivided = 0.0, False
            save()
            if progress is not None:
                progress(state.day, state.updates)
            if self.stopped(state):
                return
        log.info("day %.1f: %d updates, sigma %.3f mm", state.day, state.updates,
                 1e3 * standard_deviation(state.records[-1]["geometry"]))

    def history(self, state) -> xr.Dataset:
        """The History of the run (see :func:`simulate`)."""
        hist = _history(self.track, self.classes, self.law, state.records, self.s, self.share, self.ppd)
        if self.care is not None:
            hist = self.care.variables(hist, state)
        valid, rng = state.valid, self.model_range
        hist.attrs.update(model_valid=int(valid),
                          valid_until_day=float(hist.day.values[-1]) if valid else state.validity["last"],
                          invalid_from_day=state.validity["day"], invalid_reason=state.validity["reason"],
                          model_range=json.dumps(dict(sigma_max_m=rng.sigma_max, settlement_max_m=rng.settlement_max)),
                          warnings=json.dumps(collapse_warnings(state.warnings)))
        return hist


def _category(message: str):
    """The warning class of a (collapsed) message of the loop."""
    if "stability bound" in message:
        return StabilityWarning
    if "range of its model" in message:
        return ModelRangeWarning
    return RuntimeWarning


def _traffic_classes(vehicle, speed, traffic):
    """``[(vehicle, speed, trains per day, axles, name)]`` of the traffic (a Traffic of one
    vehicle, or a TrafficMix), checked."""
    from .traffic import TrafficMix
    if isinstance(traffic, TrafficMix):
        if vehicle is not None or speed is not None:
            raise ValueError("traffic is a TrafficMix: its classes give the vehicles and speeds; pass "
                             "vehicle=None and speed=None")
        return [(c.vehicle, c.speed, c.trains, c.axles, c.name) for c in traffic]
    if not isinstance(traffic, Traffic):
        raise TypeError("traffic must be a railvti.Traffic or railvti.TrafficMix")
    if vehicle is None:
        raise TypeError("vehicle: a railvti.Vehicle, Car or Train (or a TrafficMix as traffic)")
    check_positive("speed", speed, unit="m/s")
    axles = len(vehicle.axle_offsets)
    trains = traffic.passes_per_day if axles == 1 else traffic.passes_per_day / axles
    return [(vehicle, float(speed), trains, axles, str(getattr(vehicle, "name", "vehicle")))]


def _class_rows(classes):
    """Row ranges of each class's axles in the loop's force array."""
    out, a = [], 0
    for _, _, _, axles, _ in classes:
        out.append((a, a + axles))
        a += axles
    return out


class StabilityWarning(RuntimeWarning):
    """An update interval was subdivided to keep the explicit settlement update stable."""


class ModelRangeWarning(RuntimeWarning):
    """The loop left the range of its model (:class:`ModelRange`): later results are not valid."""

def _history(track, classes, settlement, records, settings: LoopSettings, share, cycles_per_day) -> xr.Dataset:
    subsection_length, measurement_load = settings.subsection_length, settings.measurement_load
    day = np.array([r["day"] for r in records])
    geom = np.array([r["geometry"] for r in records])
    height = np.array([r["height"] for r in records])
    force = np.array([r["force"] for r in records])
    q = quality_indices(geom, track.spacing, subsection_length)
    sub = q.subsections
    ds = xr.Dataset(
        coords=dict(day=("day", day, {"units": "d", "long_name": "days of traffic"}),
                    sleeper=("sleeper", np.arange(track.n_sleepers), {"long_name": "sleeper index"}),
                    position=("sleeper", track.positions, {"units": "m", "long_name": "sleeper position"})))
    def var(name, dims, data, units, long):
        ds[name] = (dims, data, {"units": units, "long_name": long})

    var("height", ("day", "sleeper"), height, "m", "support height h, positive up")
    var("settlement", ("day", "sleeper"), height[0] - height, "m", "settlement since day 0, positive down")
    var("loaded_geometry", ("day", "sleeper"), geom, "m",
        "mean-free loaded vertical geometry under the measurement load, positive up")
    var("peak_sleeper_force", ("day", "sleeper"), force, "N", "peak sleeper force of the pass on that day")
    var("stiffness", ("sleeper",), track.stiffness, "N/m", "support stiffness")
    var("sigma", ("day",), q.sigma, "m", "standard deviation of the loaded geometry")
    var("peak_to_peak", ("day",), q.peak_to_peak, "m", "peak-to-peak of the loaded geometry")
    if sub is not None:
        var("sigma_sub_min", ("day",), sub.sigma_min, "m", f"min of sigma over {subsection_length:g} m sub-sections")
        var("sigma_sub_max", ("day",), sub.sigma_max, "m", f"max of sigma over {subsection_length:g} m sub-sections")
        var("peak_to_peak_sub_min", ("day",), sub.peak_to_peak_min, "m",
            f"min of peak-to-peak over {subsection_length:g} m sub-sections")
        var("peak_to_peak_sub_max", ("day",), sub.peak_to_peak_max, "m",
            f"max of peak-to-peak over {subsection_length:g} m sub-sections")
    var("contact_force_std", ("day",), np.array([r["contact_std"] for r in records]), "N",
        "standard deviation of the contact force over the section")
    var("update_stability", ("day",), np.array([r["stability"] for r in records]), "1",
        f"largest lambda_max dN of the settlement updates of the interval ending that day (stable "
        f"below {STABILITY_BOUND:g})")
    var("passes", ("day",), np.array([r["passes"] for r in records]), "1",
        "cumulative load cycles (axle passes) since day 0")
    var("updates", ("day",), np.array([r["updates"] for r in records]), "1", "cumulative settlement updates")
    vehicle, speed = classes[0][0], classes[0][1]
    ds.attrs.update(dict(
        title="railvti history", rail=track.rail.name, vehicle=str(getattr(vehicle, "name", "vehicle")),
        speed_m_per_s=speed, settlement_law=repr(settlement), passes_per_day=cycles_per_day,
        measurement_load_N=measurement_load, sleeper_spacing_m=track.spacing,
        subsection_length_m=subsection_length, updates=str(settings.updates),
        max_increment_m=settings.max_increment))
    if len(classes) > 1:
        _class_variables(ds, classes, records, share)
    return ds


def _class_variables(ds, classes, records, share):
    """The traffic classes of a mix in the History: each class's peak sleeper force, contact force
    spread, and its share of the settlement rate (the law's settlement with its own axles'
    forces and shares, at the day's track, relative to all classes')."""
    names = [c[4] for c in classes]
    ds.coords["traffic_class"] = ("traffic_class", names, {"long_name": "traffic class"})
    ds["class_peak_sleeper_force"] = (("day", "traffic_class", "sleeper"),
                                      np.array([r["class_force"] for r in records]),
                                      {"units": "N", "long_name": "peak sleeper force of the class's pass"})
    ds["class_contact_force_std"] = (("day", "traffic_class"), np.array([r["class_std"] for r in records]),
                                     {"units": "N", "long_name": "standard deviation of the contact force of "
                                      "the class's leading axle over the section"})
    rate = np.array([r["class_rate"] for r in records])
    total = rate.sum(axis=1, keepdims=True)
    ds["class_settlement_share"] = (("day", "traffic_class"), np.divide(rate, total, out=np.zeros_like(rate),
                                                                       where=total > 0),
                                    {"units": "1", "long_name": "share of the settlement rate at the day's "
                                     "forces"})
    ds["class_trains_per_day"] = (("traffic_class",), np.array([c[2] for c in classes]),
                                  {"units": "1/d", "long_name": "trains per day"})
    ds["class_cycle_share"] = (("traffic_class",), np.array([c[2] * c[3] for c in classes]) /
                               sum(c[2] * c[3] for c in classes),
                               {"units": "1", "long_name": "share of the load cycles"})


class _Care:
    """Maintenance in the loop (:func:`simulate` with ``maintenance``): the plan and the track's
    sub-sections. What changes -- the settlement law's state per sleeper, the sub-sections that
    tamping could not bring below the intervention limit, the tamping events -- is in the
    :class:`~railvti.loop.LoopState` (and so in the checkpoint, arrays named ``care_*``)."""

    def __init__(self, plan, static, measurement_load):
        from .limits import subsection_quality
        self.plan, self.load, self.spacing = plan, float(measurement_load), static.track.spacing
        z = static.loaded_geometry(measurement_load)
        self.bounds = subsection_quality(z - z.mean(), self.spacing, plan.subsection_length).bounds

    def start(self, state):
        from .settlement import LawState
        state.law = LawState(state.height.size)
        state.blocked = np.zeros(self.bounds.shape[0], bool)
        state.events = []

    def intervene(self, state, static, warn):
        """Tamp what the plan asks for on the state's day (``static``: the settled track's
        :class:`~railvti.track.StaticState`); returns the (new) heights."""
        from .limits import quality_state, subsection_quality
        from .maintenance import tamp
        plan, day = self.plan, state.day
        if not (plan.automatic or plan.due(day)):
            return static.track.height
        z = static.loaded_geometry(self.load)
        q = subsection_quality(z - z.mean(), self.spacing, plan.subsection_length)
        tamped, trigger = plan.selection(day, q.sigma, q.peak, state.blocked)
        if not tamped.any():
            if plan.due(day):
                warn(f"day {day:g}: planned tamping: no sub-section is at or above the alert limit, none was "
                     "tamped")
            return static.track.height
        r = tamp(static, tamped, plan.post_tamping, self.load, plan.subsection_length)
        state.law.restart(r.worked)
        state.events.append(dict(day=float(day), trigger=trigger, tamped=r.tamped.astype(np.int8),
                                 sigma_before=r.sigma_before, sigma_after=r.sigma_after, peak_before=r.peak_before,
                                 peak_after=r.peak_after, target=r.target))
        miss = tamped & (np.abs(r.sigma_after - r.target) > 1e-6 * r.target)
        if miss.any():
            warn(f"day {day:g}: tamping could not reach the post-tamping level in sub-section(s) "
                 f"{', '.join(str(j) for j in np.flatnonzero(miss))} (the ramps at the ends of the stretch keep "
                 "some of the geometry)")
        if plan.automatic:
            still = (quality_state(r.sigma_after, r.peak_after, plan.limits) >= 2) & tamped & ~state.blocked
            if still.any():
                state.blocked |= still
                warn(f"day {day:g}: sub-section(s) {', '.join(str(j) for j in np.flatnonzero(still))} are still at "
                     "or above the intervention limit after tamping (the post-tamping model cannot bring them "
                     "below it); no more automatic tampings there")
        return r.height

    def variables(self, hist: xr.Dataset, state) -> xr.Dataset:
        """The History with the D1 quality per sub-section and the tamping events."""
        return _maintenance_variables(hist, self.bounds, self.spacing, self.plan, state.events)


_EVENT_KEYS = ("day", "trigger", "tamped", "sigma_before", "sigma_after", "peak_before", "peak_after", "target")


def _maintenance_variables(hist, bounds, spacing, plan, events) -> xr.Dataset:
    """``sigma_d1`` and ``peak_d1`` [m] over ``day`` x ``subsection`` (D1 standard deviation and
    largest isolated defect, :func:`railvti.limits.subsection_quality`), the sub-sections' extent,
    and the tampings over ``tamping``: day, trigger (planned / intervention), which sub-sections
    were tamped, the D1 indices before and after and the post-tamping target."""
    from .limits import subsection_quality
    q = subsection_quality(hist.loaded_geometry.values, spacing, plan.subsection_length)
    m = bounds.shape[0]
    ds = hist.assign_coords(subsection=("subsection", np.arange(m), {"long_name": "sub-section index"}),
                            tamping=("tamping", np.arange(len(events)), {"long_name": "tamping event"}))

    def var(name, dims, data, units, long):
        ds[name] = (dims, np.asarray(data), {"units": units, "long_name": long})

    var("subsection_start", ("subsection",), bounds[:, 0] * spacing, "m", "position of the first sleeper of the sub-section")
    var("subsection_end", ("subsection",), (bounds[:, 1] - 1) * spacing, "m", "position of the last sleeper of the sub-section")
    var("sigma_d1", ("day", "subsection"), q.sigma, "m", "standard deviation of the D1 loaded geometry per sub-section")
    var("peak_d1", ("day", "subsection"), q.peak, "m", "largest isolated defect (mean to peak) of the D1 loaded geometry")
    ev = {k: np.array([e[k] for e in events]) for k in _EVENT_KEYS}
    var("tamping_day", ("tamping",), ev["day"].astype(float).reshape(-1), "d", "day of the tamping")
    var("tamping_trigger", ("tamping",), np.array([str(x) for x in ev["trigger"]], dtype=object), "1",
        "why the tamping happened: planned (a given day) or intervention (the intervention limit was reached)")
    shape = (len(events), m)
    var("tamped", ("tamping", "subsection"), ev["tamped"].reshape(shape).astype(np.int8), "1",
        "1 where the sub-section was tamped")
    for k, long in (("sigma_before", "D1 standard deviation just before the tamping"),
                    ("sigma_after", "D1 standard deviation just after the tamping"),
                    ("peak_before", "largest D1 isolated defect just before the tamping"),
                    ("peak_after", "largest D1 isolated defect just after the tamping"),
                    ("target", "D1 standard deviation the post-tamping model asks for")):
        name = "sigma_d1_target" if k == "target" else f"{k.split('_')[0]}_d1_{k.split('_')[1]}_tamping"
        var(name, ("tamping", "subsection"), ev[k].reshape(shape).astype(float), "m", long)
    pt, lim = plan.post_tamping, plan.limits
    ds.attrs.update(maintenance_strategy=plan.strategy, maintenance_automatic=int(plan.automatic),
                    maintenance_tamping_days=json.dumps(list(plan.tamping_days)),
                    post_tamping_residual=pt.residual, post_tamping_offset_m=pt.offset, post_tamping_ramp_m=pt.ramp,
                    post_tamping_model="sigma_after = offset + residual * sigma_before (D1, per sub-section); "
                                       "Audley & Andrews 2013, doi:10.1177/0954409713480439",
                    subsection_length_d1_m=plan.subsection_length)
    if lim is not None:
        ds.attrs["quality_limits"] = json.dumps({f"{lv}_{ix}_m": lim.limit(lv, ix) for lv in
                                                 ("alert", "intervention", "immediate_action")
                                                 for ix in ("sigma", "peak")})
        ds.attrs["quality_limits_source"] = lim.source
    return ds
