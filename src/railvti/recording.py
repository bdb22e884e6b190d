"""Recording-car exports: one run of a track recording car as positions and a vertical level.

A recording car delivers one file per run, sampled finer than the sleepers (typically 0.25 m),
with a chainage that may be in km and m and may run downwards (the car ran the other way), a level
per rail, and flag or event columns. :func:`read_recording` turns such a file into a
:class:`Recording`: ascending positions [m], level [m] (positive up, NaN where the car recorded
nothing), the run's day and its metadata. :func:`to_sleeper_grid` then brings a recording onto the
sleeper grid without aliasing (see ``docs/theory.md``, "Recording-car exports").
"""
from __future__ import annotations

import datetime as _dt
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._plausible import check as check_plausible, largest, typical
from ._validate import check_number
from .io import _FORMATS, _check_geometry, _column, _fail, _read_table, _require


@dataclass(frozen=True)
class Recording:
    """One recording-car run: the loaded vertical level along the track.

    Parameters
    ----------
    position : array_like of float, shape (n,)
        Position along the track [m], finite and strictly increasing.
    level : array_like of float, shape (n,)
        Loaded vertical level [m], positive up. NaN marks a gap (nothing recorded there).
    day : float or None
        Day of the run [d] relative to the study's day 0, or None if not known.
    name : str
        A label for the run (by default the file name).
    metadata : dict
        What the reading did: source file, columns used, whether the chainage was reversed, ...
    """

    position: np.ndarray
    level: np.ndarray
    day: float | None = None
    name: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        try:
            x = np.array(self.position, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Recording.position = {self.position!r}: must be an array of numbers [m]") from None
        try:
            z = np.array(self.level, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Recording.level = {self.level!r}: must be an array of numbers [m]") from None
        if x.ndim != 1 or x.size < 2:
            raise ValueError(f"Recording.position has shape {x.shape}: must be a 1-D array of at least 2 "
                             "positions [m]")
        if z.shape != x.shape:
            raise ValueError(f"Recording.level has shape {z.shape} but position has {x.shape}: one level per "
                             "position is required")
        bad = ~np.isfinite(x)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"Recording.position[{i}] = {float(x[i])!r}: positions must be finite [m]")
        step = np.diff(x)
        if (step <= 0).any():
            i = int(np.argmax(step <= 0))
            raise ValueError(f"Recording.position[{i + 1}] = {float(x[i + 1])!r} m follows {float(x[i])!r} m: positions must be "
                             "strictly increasing (reverse a descending chainage first)")
        if np.isinf(z).any():
            i = int(np.argmax(np.isinf(z)))
            raise ValueError(f"Recording.level[{i}] = {float(z[i])!r}: levels must be finite or NaN (a gap) [m]")
        if not np.isfinite(z).any():
            raise ValueError("Recording.level is NaN everywhere: a recording needs at least one measured level")
        check_plausible("sample_spacing", "Recording.position", typical(step), what="median step")
        check_plausible("geometry", "Recording.level", largest(z[np.isfinite(z)] - np.nanmean(z)),
                        what="largest deviation from its mean")
        day = self.day
        if day is not None:
            day = check_number("Recording.day", day, unit="days; or None")
        if not isinstance(self.name, str):
            raise ValueError(f"Recording.name = {self.name!r}: must be a str")
        if not isinstance(self.metadata, dict):
            raise ValueError(f"Recording.metadata = {self.metadata!r}: must be a dict")
        x.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, "position", x)
        object.__setattr__(self, "level", z)
        object.__setattr__(self, "day", day)

    @property
    def spacing(self) -> float:
        """Median sample spacing [m]."""
        return float(np.median(np.diff(self.position)))


# --------------------------------------------------------------------------- reading an export
#: the units a position or level column may name, by the end of its name -> factor to m
_POSITION_UNITS = {"km": 1e3, "m": 1.0}
_LEVEL_UNITS = {"mm": 1e-3, "m": 1.0}
#: the ISO 8601 calendar date, the one date format a recording's date is read in
_ISO_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}$")
_OTHER_DATE = re.compile(r"^(\d{1,4})[./-](\d{1,2})[./-](\d{1,4})$")


def _unit_of(label: str, units: dict, what: str, path, allowed: str):
    key = label.strip().lower()
    for unit in sorted(units, key=len, reverse=True):
        if key == unit or key.endswith("_" + unit):
            return unit
    _fail(path, f"column {label!r}: the {what} column must name its unit at the end of its name "
                f"({allowed})")


_SIDES = (("left", "right"), ("l", "r"))


def _rail_pair(table) -> tuple:
    """The one pair of columns whose names differ only by a ``left`` / ``right`` (or ``l`` / ``r``)
    word between underscores, e.g. ``left_mm`` and ``right_mm``, ``level_l_mm`` and ``level_r_mm``,
    for ``level="mean"`` without ``rails``."""
    pairs = []
    for key in table.keys:
        words = key.split("_")
        for left, right in _SIDES:
            for i, w in enumerate(words):
                other = "_".join(words[:i] + [right] + words[i + 1:])
                if w == left and other in table.keys:
                    pairs.append((table.label(key), table.label(other)))
    if len(pairs) != 1:
        found = "several pairs " + ", ".join(map(str, pairs)) if pairs else "no pair of 'left' / 'right' columns"
        _fail(table.path, f"level = 'mean': {found} among the columns {table.header[:12]}; name the rails' "
                          "columns, rails = (left column, right column), e.g. ('left_mm', 'right_mm')")
    return pairs[0]


def parse_date(value, what: str = "date") -> _dt.date:
    """A calendar date from ISO 8601 text ``"2017-01-10"``, a :class:`datetime.date` or a TOML date.

    Any other text is refused, naming ``what``: ``"10/01/2017"`` is ambiguous (10 January or
    1 October), so railvti reads dates only as year-month-day.
    """
    if isinstance(value, _dt.datetime):
        return value.date()
    if isinstance(value, _dt.date):
        return value
    text = str(value).strip() if isinstance(value, str) else None
    if text is not None and _ISO_DATE.match(text):
        try:
            return _dt.date.fromisoformat(text)
        except ValueError:
            raise ValueError(f"{what} = {value!r}: not a calendar date (year-month-day, e.g. "
                             "'2017-01-10')") from None
    m = _OTHER_DATE.match(text or "")
    if m:
        a, b, c = (int(g) for g in m.groups())
        if len(m.group(1)) != 4 and a <= 12 and b <= 12 and a != b:
            raise ValueError(f"{what} = {value!r} is ambiguous: {a}/{b} may be day/month or month/day; "
                             "give the date as year-month-day, e.g. "
                             f"'{c:04d}-{b:02d}-{a:02d}' or '{c:04d}-{a:02d}-{b:02d}'")
    raise ValueError(f"{what} = {value!r}: give the date as year-month-day text, e.g. '2017-01-10' "
                     "(ISO 8601), or a TOML date")


def read_recording(path, *, position="position_m", level="geometry_mm", rails=None, day=None, date=None,
                   reference_date=None, name: str | None = None) -> Recording:
    """Read one run of a track recording car from its export (CSV, Parquet or a spreadsheet).

    Parameters
    ----------
    path : str or Path
        The export: one row per sample (e.g. every 0.25 m), one column per signal. Columns other
        than those named below (flags, events, speed, ...) are ignored. Column names are matched
        without regard to case or surrounding blanks. File types as :func:`railvti.read_measurements`.
    position : str or (str, str)
        The chainage: one column whose name ends in its unit, ``"position_m"`` (or ``"m"``) or
        ``"chainage_km"`` (or ``"km"``); or a pair ``("km", "m")`` of a kilometre column and a
        metre-within-the-kilometre column, position = 1000 km + m. The chainage must be strictly
        monotone within the run, ascending or descending; a descending chainage (the car ran the
        other way) is reversed, and ``metadata["reversed"]`` says so.
    level : str
        The loaded vertical level, positive up: the name of one column (ending in ``_mm`` or
        ``_m``), or ``"mean"``: the mean of the two rails named by ``rails``.
    rails : (str, str), optional
        With ``level="mean"``: the left and the right rail's level columns, e.g.
        ``("left_mm", "right_mm")`` (default: the one pair of columns whose names differ only by
        a word ``left`` / ``right`` or ``l`` / ``r`` between underscores, as ``level_l_mm`` and
        ``level_r_mm``). Where either rail has no value the mean is a gap.
    day : float, optional
        Day of the run [d]. Give either ``day`` or ``date``.
    date : str or datetime.date, optional
        Date of the run, year-month-day (``"2017-01-10"``); an ambiguous ``"10/01/2017"`` is
        refused. The day is counted from ``reference_date`` (if given; else ``day`` is None and
        ``metadata["date"]`` holds the date for the caller to count from).
    reference_date : str or datetime.date, optional
        The date of day 0.
    name : str, optional
        Label of the run (default the file name).

    Returns
    -------
    Recording
        Ascending ``position`` [m], ``level`` [m] (NaN where a cell is empty or NaN: a gap),
        ``day`` [d], ``name`` and ``metadata`` (``source``, ``position_columns``,
        ``level_columns``, ``reversed``, ``samples``, ``spacing_m``, ``date``).

    Raises
    ------
    railvti.io.MeasurementFileError
        Naming the file, the column, the row and what is allowed: a missing column, a chainage
        that is not strictly monotone, a level that is not a plausible geometry in its unit
        (above 100 mm), a position or level cell that is text or inf.
    ValueError
        An ambiguous or malformed date, or both ``day`` and ``date``.

    References
    ----------
    .. [1] EN 13848-2:2020, Railway applications -- Track -- Track geometry quality -- Part 2:
       Measuring systems -- Track recording vehicles (the signals of an export: longitudinal
       level per rail, sampled at most every 0.25 m, with the chainage).
    .. [2] docs/user-guide.md "Recording-car exports", docs/theory.md "Recording-car exports".
    """
    path = Path(path)
    if day is not None and date is not None:
        raise ValueError(f"{path}: day = {day!r} and date = {date!r}: give one of them")
    table = _read_table(path)
    if isinstance(position, str):
        pos_cols = (position,)
    elif isinstance(position, (tuple, list)) and len(position) == 2 and all(isinstance(c, str) for c in position):
        pos_cols = tuple(position)
    else:
        raise ValueError(f"position = {position!r}: give one column name ('position_m', 'chainage_km') or a "
                         "pair of a kilometre and a metre column, ('km', 'm')")
    if level == "mean":
        if rails is None:
            rails = _rail_pair(table)
        if not (isinstance(rails, (tuple, list)) and len(rails) == 2 and all(isinstance(c, str) for c in rails)):
            raise ValueError(f"level = 'mean' needs rails = (left column, right column), e.g. "
                             f"('left_mm', 'right_mm'); got rails = {rails!r}")
        level_cols = tuple(rails)
    elif isinstance(level, str):
        if rails is not None:
            raise ValueError(f"rails = {rails!r} is used with level = 'mean' only; level = {level!r} names one "
                             "column")
        level_cols = (level,)
    else:
        raise ValueError(f"level = {level!r}: give a column name, e.g. 'geometry_mm', or 'mean' with rails")
    for col in pos_cols + level_cols:
        _require(table, col.strip().lower(), f" (position = {position!r}, level = {level!r}"
                 + (f", rails = {tuple(rails)!r})" if level == "mean" else ")"))
    if len(table.rows) < 2:
        _fail(path, f"{len(table.rows)} data row(s); a recording needs at least 2 samples")

    keys = [c.strip().lower() for c in pos_cols]
    if len(keys) == 1:
        unit = _unit_of(table.label(keys[0]), _POSITION_UNITS, "position", path,
                        "'position_m' or 'm' for metres, 'chainage_km' or 'km' for kilometres")
        x = _column(table, keys[0]) * _POSITION_UNITS[unit]
    else:
        x = _column(table, keys[0]) * 1e3 + _column(table, keys[1])
    label = " + ".join(repr(table.label(k)) for k in keys)
    step = np.diff(x)
    down = bool(np.sum(step < 0) > np.sum(step > 0))
    bad = (step >= 0) if down else (step <= 0)
    if bad.any():
        i = int(np.argmax(bad)) + 1
        way = "descending" if down else "ascending"
        what = "repeats" if step[i - 1] == 0 else "turns back from"
        _fail(path, f"column {label}, {table.where(i)}: chainage {x[i]:.6g} m {what} {x[i - 1]:.6g} m "
                    f"({table.where(i - 1)}); the chainage of a run must be strictly monotone (this run is "
                    f"{way}); split the export where the car changed direction or the chainage jumps"
                    + ("; a kilometre longer than 1000 m (an irregular km) makes km + m turn back: give a "
                       "continuous distance column instead (e.g. position_m)" if len(keys) == 2 else ""))

    zs = []
    for col in level_cols:
        key = col.strip().lower()
        unit = _unit_of(table.label(key), _LEVEL_UNITS, "level", path, "'_mm' for millimetres, '_m' for metres")
        z = _column(table, key, gaps=True)
        _check_geometry(table, key, np.nan_to_num(z) / _LEVEL_UNITS["mm"] * _LEVEL_UNITS[unit])
        zs.append(z * _LEVEL_UNITS[unit])
    z = zs[0] if len(zs) == 1 else 0.5 * (zs[0] + zs[1])
    if not np.isfinite(z).any():
        _fail(path, f"column(s) {', '.join(repr(table.label(c.strip().lower())) for c in level_cols)}: no value; "
                    "a recording needs at least one measured level")
    if down:
        x, z = x[::-1], z[::-1]

    when = None
    if date is not None:
        when = parse_date(date, f"{path}: date")
        if reference_date is not None:
            ref = parse_date(reference_date, "reference_date")
            day = float((when - ref).days)
    meta = {"source": str(path), "format": _FORMATS[path.suffix.lower()],
            "position_columns": [table.label(k) for k in keys],
            "level_columns": [table.label(c.strip().lower()) for c in level_cols],
            "level": "mean of the rails" if level == "mean" else "one column",
            "reversed": down, "samples": int(x.size), "spacing_m": float(np.median(np.diff(x))),
            "date": when.isoformat() if when is not None else None,
            "gap_samples": int(np.sum(~np.isfinite(z)))}
    return Recording(position=x, level=z, day=day, name=name or path.name, metadata=meta)


# --------------------------------------------------------------------------- onto the sleeper grid
#: the anti-alias low-pass: Butterworth order, applied forward and backward (zero phase, the
#: amplitude response squared), with its -6 dB point at this fraction of the grid's Nyquist
#: wavenumber 1 / (2 spacing)
ANTI_ALIAS_ORDER = 8
ANTI_ALIAS_CUTOFF = 0.8


def _stretches(finite: np.ndarray) -> list:
    """``(start, stop)`` index ranges of the runs of True in ``finite``."""
    edges = np.flatnonzero(np.diff(np.r_[0, finite.astype(np.int8), 0]))
    return list(zip(edges[::2], edges[1::2]))


def anti_alias(position, level, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Low-pass a recording below the Nyquist wavenumber of a grid of step ``spacing``.

    The samples are first brought onto a uniform grid of their own median step ``dx`` (linear
    interpolation at the same or finer step: nothing aliases), then each stretch between gaps is
    filtered by a zero-phase Butterworth low-pass (:func:`scipy.signal.sosfiltfilt`) of order
    :data:`ANTI_ALIAS_ORDER` whose response is 1/2 at ``ANTI_ALIAS_CUTOFF / (2 spacing)`` [1/m].
    Waves shorter than two grid steps, which a grid of step ``spacing`` cannot represent and
    would fold onto long waves (aliasing), are removed; the filter's gain

    .. math:: |H(\\kappa)|^2 = \\frac{1}{1 + (\\tan(\\pi\\kappa\\,dx) / \\tan(\\pi\\kappa_c\\,dx))^{2N}}

    is 1/2 at 1.5 m, 0.01 at the Nyquist wavelength 1.2 m and below 2e-4 for waves of 1 m or
    shorter, for 0.25 m samples onto 0.6 m sleepers; waves of 2 m keep 99.5 %, of 3 m (the short
    end of the EN 13848 D1 band) 99.9995 %, of their amplitude squared.

    Parameters
    ----------
    position : ndarray
        Ascending sample positions [m].
    level : ndarray
        Level [m], NaN in gaps (each stretch between gaps is filtered on its own).
    spacing : float
        Step of the target grid [m]. Samples no finer than the grid hold nothing the grid cannot
        represent: they are returned unfiltered.

    Returns
    -------
    x, z : ndarray
        The uniform positions [m] and the filtered level [m] (NaN in the gaps).

    References
    ----------
    .. [1] A. V. Oppenheim, R. W. Schafer, Discrete-Time Signal Processing, 3rd ed., Pearson
       (2010), section 4.6 (downsampling needs a low-pass below the new Nyquist frequency first).
    .. [2] docs/theory.md "Recording-car exports".
    """
    from scipy.signal import butter, sosfiltfilt

    x = np.asarray(position, float)
    z = np.asarray(level, float)
    dx = float(np.median(np.diff(x)))
    n = int(np.floor((x[-1] - x[0]) / dx + 1e-9)) + 1
    xu = x[0] + dx * np.arange(n)
    finite = np.isfinite(z)
    # a uniform point is in a gap if it is a missing sample or lies next to one
    zu = np.interp(xu, x[finite], z[finite])
    j = np.clip(np.searchsorted(x, xu), 1, x.size - 1)
    on = np.abs(x[j] - xu) <= 1e-9 * dx
    zu[~np.where(on, finite[j], finite[j - 1] & finite[j])] = np.nan
    if dx >= spacing * (1 - 1e-3):  # no finer than the grid: nothing the grid cannot represent
        return xu, zu
    cutoff = ANTI_ALIAS_CUTOFF / (2.0 * spacing)
    nyquist = 0.5 / dx
    sos = butter(ANTI_ALIAS_ORDER, cutoff / nyquist, output="sos")
    out = np.full_like(zu, np.nan)
    for a, b in _stretches(np.isfinite(zu)):
        seg = zu[a:b]
        if seg.size < 2:
            out[a:b] = seg
            continue
        out[a:b] = sosfiltfilt(sos, seg, padlen=min(seg.size - 1, 3 * (2 * len(sos) + 1)))
    return xu, out


def to_sleeper_grid(recording: Recording, spacing: float, *, start: float | None = None,
                    stop: float | None = None, interpolate_gaps: bool = False) -> tuple[np.ndarray, np.ndarray, list]:
    """A recording's level on the sleeper grid ``start + i * spacing``, without aliasing.

    The level is low-passed below the grid's Nyquist wavenumber by :func:`anti_alias`, then
    interpolated to the sleeper positions by a cubic spline of each stretch between gaps
    (:class:`scipy.interpolate.CubicSpline`; the filtered signal is smooth on the sample scale,
    so the spline adds no error of the order of the level). Linear interpolation alone of 0.25 m
    samples onto 0.6 m sleepers would keep every wave shorter than 1.2 m and fold it onto a
    longer one.

    Gaps are treated as :func:`railvti.read_measurements` treats them: a sleeper without a
    recorded level within a gap longer than 1.5 spacings is an error, unless
    ``interpolate_gaps``, which bridges the gap linearly and lists it; shorter gaps are bridged.

    Parameters
    ----------
    recording : Recording
    spacing : float
        Sleeper spacing [m] (0.3 to 1.5 m).
    start, stop : float, optional
        First and last position of the grid [m] (default the recording's first and last
        recorded level); the grid ends at the last sleeper not beyond ``stop``.
    interpolate_gaps : bool

    Returns
    -------
    positions : ndarray
        Sleeper positions [m].
    level : ndarray
        Level at the sleepers [m].
    gaps : list of (float, float)
        The gaps bridged: (last position before, first position after) [m].

    Raises
    ------
    ValueError
        A spacing outside 0.3-1.5 m, a grid outside the recording, or a gap that is not allowed;
        the message names the recording.

    References
    ----------
    .. [1] docs/theory.md "Recording-car exports"; docs/user-guide.md "Recording-car exports".
    """
    from scipy.interpolate import CubicSpline

    from .io import GAP_FACTOR, SPACING_RANGE_M

    lo, hi = SPACING_RANGE_M
    if not (np.isfinite(spacing) and lo <= spacing <= hi):
        raise ValueError(f"spacing = {spacing!r} m: the sleeper spacing must be between {lo:g} and {hi:g} m")
    who = recording.metadata.get("source", recording.name)
    x, z = anti_alias(recording.position, recording.level, spacing)
    finite = np.isfinite(z)
    first, last = float(x[finite][0]), float(x[finite][-1])
    start = first if start is None else float(start)
    stop = last if stop is None else float(stop)
    tol = 1e-6 * spacing
    if start < first - tol or stop > last + tol or stop - start < spacing:
        raise ValueError(f"{who}: the sleeper grid {start:.6g} to {stop:.6g} m is not within the recorded "
                         f"levels ({first:.6g} to {last:.6g} m), or shorter than one spacing")
    grid = start + spacing * np.arange(int(np.floor((stop - start) / spacing + 1e-6)) + 1)
    out = np.full(grid.size, np.nan)
    for a, b in _stretches(finite):
        inside = (grid >= x[a] - tol) & (grid <= x[b - 1] + tol)
        if b - a >= 4:
            out[inside] = CubicSpline(x[a:b], z[a:b])(np.clip(grid[inside], x[a], x[b - 1]))
        elif inside.any():
            out[inside] = np.interp(grid[inside], x[a:b], z[a:b])
    missing = ~np.isfinite(out)
    gaps = []
    xf = x[finite]
    for a, b in _stretches(missing):
        before = float(xf[np.searchsorted(xf, grid[a]) - 1])
        after = float(xf[np.searchsorted(xf, grid[b - 1], side="right")])
        if after - before > GAP_FACTOR * spacing:
            if not interpolate_gaps:
                raise ValueError(f"{who}: no recorded level between {before:.6g} and {after:.6g} m, a gap of "
                                 f"{after - before:.4g} m, longer than {GAP_FACTOR:g} sleeper spacings "
                                 f"({GAP_FACTOR * spacing:.4g} m); allow linear interpolation across gaps "
                                 "(interpolate_gaps = true) or give a recording without the gap")
            gaps.append((before, after))
    out[missing] = np.interp(grid[missing], xf, z[finite])
    return grid, out, gaps


def read_recording_section(files, days, spacing: float, *, name: str, position="position_m", level="geometry_mm",
                           rails=None, synchronise: bool = True, interpolate_gaps: bool = False, dates=None):
    """A measured section from the exports of its recording-car runs, on the sleeper grid.

    Each export is read (:func:`read_recording`), the runs are aligned with the first
    (:func:`railvti.synchronise`, if ``synchronise`` and there are several) and each is brought
    onto the grid ``start + i * spacing`` without aliasing (:func:`to_sleeper_grid`), over the
    stretch that every run covers.

    Parameters
    ----------
    files : sequence of path
        One export per run.
    days : sequence of float
        Day of each run [d], day 0 the first.
    spacing : float
        Sleeper spacing [m].
    name : str
        Name of the section.
    position, level, rails
        The columns of the exports, as in :func:`read_recording`.
    synchronise, interpolate_gaps : bool
        Align the runs; bridge gaps longer than 1.5 spacings (:func:`to_sleeper_grid`).
    dates : sequence of str, optional
        The ISO date of each run, for the metadata.

    Returns
    -------
    railvti.io.MeasuredSection
        Without deflection (the track needs an assumed stiffness); ``metadata`` lists the
        sources, dates, gaps and the synchronisation report.

    Raises
    ------
    railvti.io.MeasurementFileError
        A bad export, runs that do not overlap or cannot be synchronised, or a gap not allowed,
        naming the files.

    References
    ----------
    .. [1] docs/theory.md "Recording-car exports"; docs/user-guide.md "Recording-car exports".
    """
    from .io import MeasuredSection, MeasurementFileError

    files = [Path(f) for f in files]
    recs = [read_recording(f, position=position, level=level, rails=rails, day=d, name=f.name)
            for d, f in zip(days, files)]
    report = None
    where = f"recordings of section {name!r} ({', '.join(str(f) for f in files)})"
    if synchronise and len(recs) > 1:
        from .synchronisation import synchronise as align

        try:
            recs, report = align(recs, reference=0)
        except ValueError as exc:
            raise MeasurementFileError(f"{where}: {exc}") from None
    ends = []
    for r in recs:
        x = r.position[np.isfinite(r.level)]
        ends.append((float(x[0]), float(x[-1])))
    start, stop = max(a for a, _ in ends), min(b for _, b in ends)
    if stop - start < spacing:
        raise MeasurementFileError(f"{where}: the runs do not overlap (they cover "
                                   + ", ".join(f"{a:.6g}-{b:.6g} m" for a, b in ends)
                                   + "); give runs of the same stretch of track")
    levels, gaps = [], []
    for r, f in zip(recs, files):
        try:
            grid, z, g = to_sleeper_grid(r, spacing, start=start, stop=stop, interpolate_gaps=interpolate_gaps)
        except ValueError as exc:
            raise MeasurementFileError(f"{f}: {exc}") from None
        levels.append(z)
        gaps += g
    meta = {"source": where, "format": "recordings", "spacing_m": float(spacing), "interpolated": True,
            "gaps": gaps, "rows": int(sum(r.position.size for r in recs)),
            "geometry_sources": [str(f) for f in files],
            "dates": list(dates) if dates is not None else [None] * len(files), "synchronised": report is not None,
            "recordings": [r.metadata for r in recs]}
    if report is not None:
        meta["synchronisation"] = report
    return MeasuredSection(name=name, positions=grid, deflection=None, days=np.array(days, float),
                           geometry=np.array(levels), metadata=meta)
