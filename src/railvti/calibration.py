"""Calibration of the settlement parameter ``s`` of the linearised Hettler law (paper eq. 20)
against measured geometry runs, one ``s`` shared by several sections as in the paper.

Two ways (docs/theory.md, "Calibration of the settlement parameter"):

``"sigma"`` (the paper's)
    Minimise the misfit of sigma (optionally also of peak-to-peak) of the loaded geometry over
    the measurement days. Cheap in data but often ill-posed: sigma of the loaded geometry can
    change very little over a year while the geometry itself changes a lot (levelling and
    roughening cancel), so very different ``s`` fit about equally well.
``"synchronised"``
    Sleeper by sleeper: the measured change of the loaded geometry between synchronised runs
    against the model's predicted change, which is nearly proportional to ``s``; ``s`` is an
    instrumental-variable regression (see :func:`calibrate_settlement`), refined by a fixed-point
    iteration on the force feedback. Uses all the information of synchronised runs and also gives
    a per-sleeper ``s_i`` map.

Uncertainty, both ways: a delete-one-block jackknife over sub-sections of every section. The
geometry runs of one section are strongly correlated over the days (the same track, a year
apart), so neither the days nor the sleepers are independent residuals; sub-sections a few
correlation lengths long are nearly independent, and leaving each out in turn measures how far
the answer depends on the part of the track it came from.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar

from ._plausible import check as check_plausible
from ._validate import check_positive
from .loop import LoopSettings, refuse, settings_of, take
from .initialisation import initialise, track_heights
from .io import MeasuredSection
from .quality import d1_bandpass
from .settlement import LinearHettler
from .simulation import simulate
from .track import Rail
from .traffic import Traffic, TrafficMix
from .vehicle import Vehicle

#: Fewest sub-sections (over all sections) the jackknife needs: with m blocks its variance has
#: about m - 1 degrees of freedom, and below 8 a 2-standard-deviation interval covers far less
#: than the nominal 95 % (Student t with 7 degrees of freedom: 91 %, with 4: 88 %).
MIN_SUBSECTIONS = 8
#: Relative standard uncertainty above which the data are said not to determine ``s``.
ILL_POSED_RELATIVE_STD = 0.5
#: "sigma": a section whose day-averaged residual exceeds this many of its own jackknife standard
#: deviations is not reproduced by the model at any shared s (about a 2 % false alarm for a
#: correct model with 8 or more sub-sections per section, Student t with 7 degrees of freedom).
LACK_OF_FIT = 3.0
#: Quality of a calibration (docs/theory.md, "How much a calibration explains"): it is ill-posed
#: when the model explains less than this share of the measured change ...
MIN_EXPLAINED_SHARE = 0.05
#: ... or rests on fewer runs than this in every section (the synchronised instrument needs run 0,
#: run 1 and run 2 and at least one later run; with fewer the plain regression is biased by the
#: measurement noise of the first runs) ...
MIN_RUNS = 4
#: ... or on a shorter time span than this in every section [d]
MIN_SPAN_DAYS = 90.0

@dataclass
class CalibrationResult:
    """Outcome of :func:`calibrate_settlement`.

    Attributes
    ----------
    s : float
        Settlement parameter [mm per pass per kN^alpha].
    s_std : float
        Standard uncertainty of ``s``: delete-one-block jackknife over the sub-sections [same
        unit]. ``inf`` for a "sigma" fit that the data do not bound (at the edge of the search,
        or a left-out sub-section moving it by more than a factor e) or that does not describe
        the data (no single ``s`` reproduces a section's sigma, or the model loop overshoots).
    method : str
    alpha : float
    misfit : float
        RMS residual [m] (geometry change for "synchronised", sigma / peak-to-peak for "sigma").
    iterations : int
    ill_posed : bool
        True when the data do not determine ``s``: fewer than :data:`MIN_SUBSECTIONS`
        sub-sections, ``s_std`` above half of ``s``, or the model loop overshooting at the
        fitted ``s``; for "sigma" also the fit at the edge of the searched range, a left-out
        sub-section moving ``s`` by more than a factor e, or a section whose sigma no single
        ``s`` reproduces (see :data:`LACK_OF_FIT`). ``message`` says which.
    message : str
    s_map : dict
        Per section: per-sleeper ``s_i`` (synchronised only), a moving average over
        ``map_smoothing`` metres, same unit as ``s``. Its mean over the section is the fitted
        ``s`` by construction (mean-free runs carry no information on the mean settlement).
    subsections : int
        Number of sub-sections (over all sections) the jackknife left out in turn.
    subsection_length : float
        Mean length of those sub-sections [m], averaged over the sections.
    s_jackknife : ndarray
        The estimate with each sub-section left out, section by section in track order [same
        unit as ``s``]; NaN where a "sigma" fit left the grid around the fit.
    details : dict
    explained_share : float
        Share of the measured change that the model explains [-], over all sections
        (:func:`explained_share`): 1 for a model that predicts every measured change, 0 for one
        that does no better than predicting no change, negative for one that does worse.
    explained_share_per_section : dict
        The same per section name.
    runs : int
        Geometry runs of the section with the most runs.
    span_days : float
        Longest time span from the first to the last run of a section [d].
    reasons : list of str
        Why the calibration is ill-posed (empty when it is not): the checks above and the
        quality checks :data:`MIN_EXPLAINED_SHARE`, :data:`MIN_RUNS`, :data:`MIN_SPAN_DAYS`.
    """

    s: float
    s_std: float
    method: str
    alpha: float
    misfit: float
    iterations: int
    ill_posed: bool
    message: str
    s_map: dict = field(default_factory=dict)
    subsections: int = 0
    subsection_length: float = float("nan")
    s_jackknife: np.ndarray = field(default_factory=lambda: np.zeros(0))
    details: dict = field(default_factory=dict)
    explained_share: float = float("nan")
    explained_share_per_section: dict = field(default_factory=dict)
    runs: int = 0
    span_days: float = float("nan")
    reasons: list = field(default_factory=list)

    def quality(self) -> dict:
        """The quality every forecast made with this calibration carries (plain values):
        ``ill_posed``, ``reasons``, ``explained_share``, ``explained_share_per_section``,
        ``runs``, ``span_days``, ``method``, ``s``, ``s_std``."""
        return dict(method=self.method, s=float(self.s), s_std=float(self.s_std), ill_posed=bool(self.ill_posed),
                    reasons=list(self.reasons), explained_share=float(self.explained_share),
                    explained_share_per_section={k: float(v) for k, v in self.explained_share_per_section.items()},
                    runs=int(self.runs), span_days=float(self.span_days))


def _prepare(sections, rail, load, damping, smoothing, tracks=None, assumed_stiffness=None):
    if tracks is not None and len(tracks) != len(sections):
        raise ValueError(f"tracks: {len(tracks)} track(s) for {len(sections)} section(s); give one per section")
    out = []
    for i, sec in enumerate(sections):
        if not isinstance(sec, MeasuredSection):
            raise TypeError("sections must be railvti.io.MeasuredSection objects (see railvti.io.read_measurements)")
        if sec.geometry.shape[0] < 2:
            raise ValueError(f"section {sec.name!r}: calibration needs at least 2 geometry runs, got "
                             f"{sec.geometry.shape[0]}")
        if tracks is None:
            if sec.deflection is None and assumed_stiffness is None:
                raise ValueError(f"section {sec.name!r} has no deflection run: give assumed_stiffness="
                                 "railvti.AssumedStiffness(...) (or tracks)")
            track, _ = initialise(sec.deflection, sec.geometry[0], sec.spacing, rail, load, damping,
                                  datum="mean-free", smoothing=smoothing,
                                  assumed_stiffness=assumed_stiffness if sec.deflection is None else None)
        else:
            track = tracks[i]
            if track.n_sleepers != sec.n_sleepers:
                raise ValueError(f"tracks[{i}] has {track.n_sleepers} sleepers, section {sec.name!r} "
                                 f"{sec.n_sleepers}")
        out.append((sec, track))
    return out


def _model_geometry(track, days, s, alpha, vehicle, speed, traffic, settings, band=None):
    """The model's loaded geometry on ``days`` (days x sleepers), seen as the measurements are:
    band-passed to ``band`` (short, long) [m] if the recordings are (e.g. D1-filtered), and its
    History."""
    hist = simulate(track, vehicle, speed, LinearHettler(s, alpha), traffic, days - days[0], settings=settings)
    z = hist.loaded_geometry.values
    if band is not None:
        z = d1_bandpass(z - z.mean(axis=1, keepdims=True), track.spacing, band[0], band[1])
    return z, hist


def _overshoots(hist):
    """True if more sleepers are out of compression after an update than on day 0: the symptom of
    an explicit settlement update past its stability bound (docs/levelling.md), where the
    sleeper-to-sleeper pattern overshoots and the model's geometry no longer means anything."""
    lifted = np.sum(hist.peak_sleeper_force.values <= 0.0, axis=1)
    return bool(np.any(lifted[1:] > lifted[0]))


def _block_edges(n, spacing, block_length):
    """Sleeper indices bounding the sub-sections: as many as fit with at least ``block_length``."""
    nb = max(1, int(n * spacing // block_length))
    return np.linspace(0, n, nb + 1).round().astype(int)


def _jackknife_std(values):
    """Jackknife standard error of m delete-one values (Efron & Tibshirani 1993, ch. 11)."""
    m = values.size
    return float(np.sqrt((m - 1) / m * np.sum((values - values.mean()) ** 2)))


@dataclass(frozen=True)
class CalibrationSettings:
    """How :func:`calibrate_settlement` fits ``s`` and builds the day-0 tracks it fits on.

    Parameters
    ----------
    s0 : float
        Starting value [mm per pass per kN^alpha]; "sigma" searches ``s0 / 100 ... 100 s0``.
    tol : float
        Relative convergence tolerance on ``s``.
    peak_to_peak : bool
        "sigma" method: include the peak-to-peak misfit (each index scaled by its day-0 value).
        Peak-to-peak is an extreme value, not a smooth statistic, so its jackknife is rougher;
        the check that one ``s`` reproduces each section uses sigma only.
    map_smoothing : float
        Length of the moving average of the per-sleeper map [m].
    subsection_length : float
        Shortest sub-section of the jackknife [m]; a section of length L gives
        ``floor(L / subsection_length)`` sub-sections. The default, 25 m, is the longest D1
        wavelength and several times the correlation length of the support conditions; shorter
        sub-sections are no longer nearly independent and the jackknife then underestimates.
    geometry_band : (float, float), optional
        Wavelength band (short, long) [m] of the measured geometry, e.g. ``(3.0, 25.0)`` for
        recordings filtered to the EN 13848 D1 band: the model's loaded geometry is filtered
        the same way (:func:`railvti.quality.d1_bandpass` with these edges) before it is compared
        with the runs. Without it a model geometry change outside the band (which the recordings
        do not show) dilutes the synchronised regression and biases ``s`` low. ``None``: the
        recordings are the loaded geometry itself.
    assumed_stiffness : AssumedStiffness, optional
        The stiffness of the sections without a deflection run (``deflection`` None), as for
        :func:`railvti.initialise`; sections with a measured deflection are fitted to it. The
        fitted ``s`` then rests on that assumption too: a softer track deflects more, carries
        the load over more sleepers and sees lower peak forces.

    rail, damping
        As for :func:`railvti.initialise` (``support_damping`` [N s/m]).
    smoothing : float or None
        Wavelength [m] below which measured geometry is treated as noise when initialising the
        heights (recording-car geometry is a D1 signal, 3-25 m); ``None`` for exact data.

    References
    ----------
    .. [1] docs/theory.md, "Calibration of the settlement parameter".
    """

    s0: float = 3e-9
    tol: float = 1e-3
    peak_to_peak: bool = False
    map_smoothing: float = 12.0
    subsection_length: float = 25.0
    geometry_band: tuple | None = None
    assumed_stiffness: object = None
    rail: Rail | None = None
    damping: object = 5e4
    smoothing: float | None = 3.0

    def __post_init__(self):
        check_plausible("settlement_s", "s0", check_positive("s0", self.s0, unit="mm per pass per kN^alpha"))
        if not 0.0 < check_positive("tol", self.tol) < 1.0:
            raise ValueError(f"tol = {self.tol!r}: must be a relative tolerance, 0 < tol < 1")
        if check_positive("map_smoothing", self.map_smoothing, unit="m", allow_zero=True) > 0:
            check_plausible("wavelength", "map_smoothing", float(self.map_smoothing))
        check_plausible("subsection_length", "subsection_length",
                        check_positive("subsection_length", self.subsection_length, unit="m"))
        if self.smoothing is not None:
            check_plausible("wavelength", "smoothing", check_positive("smoothing", self.smoothing, unit="m"))


def calibrate_settlement(sections, vehicle: Vehicle | None = None, speed: float = 100 / 3.6,
                         traffic: Traffic | None = None, method: str = "synchronised", *,
                         alpha: float = 1.6, tracks=None, fit: CalibrationSettings | None = None,
                         settings: LoopSettings | None = None, **legacy) -> CalibrationResult:
    r"""Fit the settlement parameter ``s`` (paper eq. 20), shared by all ``sections``, with an
    honest uncertainty.

    ``"synchronised"``: with :math:`d_{ki}` the measured change of the loaded geometry at sleeper
    :math:`i` from run :math:`r` to run :math:`k > r`, :math:`u_{ki}` the change the model
    predicts per unit ``s`` (model started on run 0) and :math:`v_{ki}` the same prediction from
    a model started on run 1,

    .. math::

        s = \frac{\sum_{k,i} v_{ki}\, d_{ki}}{\sum_{k,i} v_{ki}\, u_{ki}}, \qquad r = 2.

    A plain regression of :math:`d` on :math:`u` is biased low: :math:`u` carries the noise of
    run 0 (the model levels it out), which dilutes the slope by
    :math:`\sum u_\mathrm{true}^2 / \sum u^2` (errors in variables, Fuller 1987, ch. 1). The
    prediction :math:`v` from run 1 is an instrument: it follows the same true geometry but its
    noise is independent of run 0's and, with the changes taken from run 2, of the measured
    changes. Sections with only 2 or 3 runs fall back to the plain regression (changes from run 1,
    or from run 0 with two runs), and the message says so. The predictions are nearly
    proportional to ``s``; a fixed-point iteration on ``s`` takes up the force feedback.

    ``"sigma"``: minimise over :math:`\ln s` the misfit
    :math:`\sum_{\mathrm{sections}} \sum_{k \ge 1} ((\sigma_k^\mathrm{model}(s) - \sigma_k) / \sigma_0)^2`
    (plus the same in peak-to-peak if ``peak_to_peak``).

    Uncertainty, both methods: the sleepers of every section are cut into sub-sections of at
    least ``subsection_length`` and each is left out in turn (delete-a-group jackknife; Künsch
    1989 for dependent data). The estimate :math:`\hat s_{(j)}` without sub-section :math:`j`
    re-uses the model runs of the full fit, which depend on the track, not on which sleepers are
    scored: for "synchronised" the sums above without the block (the model's unit changes are
    held at the fitted ``s``), for "sigma" the misfit with the block's sleepers removed from
    every sigma, minimised on a spline through model runs on a grid :math:`\ln\hat s \pm 1`.
    With :math:`m` sub-sections,

    .. math::

        s_\mathrm{std} = \sqrt{\frac{m-1}{m} \sum_j \bigl(\hat s_{(j)} - \bar s_{(\cdot)}\bigr)^2}

    (for "sigma" on :math:`\ln s`, times :math:`\hat s`). The days of one section are not
    independent (the same track seen again), nor are neighbouring sleepers (the rail spreads each
    load over several sleepers, ballast properties vary over metres); sub-sections a few
    correlation lengths long are. A curvature (Gauss-Newton) error that counts every day or
    sleeper as an independent residual is therefore far too small. The jackknife sees the
    variability of the track and of the noise, not a systematic model error (wrong vehicle,
    speed or traffic); its variance is conservative on average (Efron & Stein 1981).

    The result says ``ill_posed`` (see :class:`CalibrationResult`) rather than give a number
    the data do not support. Two checks go beyond the size of ``s_std``. If more sleepers lose
    compression after an update than on day 0, the explicit loop is past its stability bound
    (docs/levelling.md), and the model's sigma then grows for numerical reasons that a sigma fit
    happily uses. For "sigma", a section whose day-averaged residual exceeds
    :data:`LACK_OF_FIT` of its own jackknife standard deviations is not reproduced by any shared
    ``s``: with one ``s`` for every sleeper the model levels the geometry, and cannot follow
    sigma growing where the ballast varies from sleeper to sleeper.

    Parameters
    ----------
    sections : list of MeasuredSection
        Day-0 deflection and geometry initialise each track; later runs are the targets.
    vehicle, speed, traffic
        Model vehicle (default locomotive), speed [m/s], traffic (default 0.07 MGT/day, 21 t).
        A :class:`~railvti.TrafficMix` as ``traffic`` gives the vehicles and speeds itself
        (``vehicle`` None, ``speed`` not used): ``s`` is then the settlement per load cycle of
        every axle of every class, as :func:`railvti.simulate` counts them.
    method : {"synchronised", "sigma"}
        See above.
    alpha : float
        Force exponent of the law (1.6).
    tracks : list of Track, optional
        The day-0 track of each section, initialised from its run 0, instead of the tracks
        :func:`railvti.initialise` builds here from ``rail``, ``load``, ``damping`` and
        ``smoothing``: a study passes its own tracks (their support model, their rail
        irregularity). The second start on run 1 of "synchronised" keeps each track and solves
        only its heights, with the linear height solve.
    fit : CalibrationSettings, optional
        Start, tolerance, jackknife sub-sections, the measured geometry's band and how the tracks
        are built from run 0 (``s0``, ``tol``, ``peak_to_peak``, ``map_smoothing``,
        ``subsection_length``, ``geometry_band``, ``rail``, ``damping``, ``smoothing``,
        ``assumed_stiffness``; see :class:`CalibrationSettings`).
    settings : LoopSettings, optional
        The loop's settings (``updates``, ``dt`` [s], ``max_increment`` [m], ``pass_options``,
        ``measurement_load`` [N], also the load of the initialisation).
    **legacy
        The old keywords, mapped onto ``fit`` (its fields) and ``settings`` (its fields, and
        ``load`` for ``measurement_load``).

    Returns
    -------
    CalibrationResult
        ``ill_posed`` is true, and ``message`` says why, when the data do not determine ``s``.

    References
    ----------
    .. [1] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE
       Part F (2021), DOI 10.1177/09544097211024803 (eq. 20, the sigma calibration).
    .. [2] B. Efron, R. J. Tibshirani, An Introduction to the Bootstrap, Chapman & Hall (1993),
       ch. 11, DOI 10.1007/978-1-4899-4541-9 (the jackknife estimate of standard error).
    .. [3] H. R. Künsch, "The jackknife and the bootstrap for general stationary observations",
       Ann. Statist. 17 (1989) 1217-1241, DOI 10.1214/aos/1176347265 (leaving out blocks of
       consecutive, dependent observations).
    .. [4] B. Efron, C. Stein, "The jackknife estimate of variance", Ann. Statist. 9 (1981)
       586-596, DOI 10.1214/aos/1176345462 (the jackknife variance is biased upwards).
    .. [5] W. A. Fuller, Measurement Error Models, Wiley (1987), DOI 10.1002/9780470316665
       (attenuation by errors in the regressor; instrumental variables).
    .. [6] docs/theory.md, "Calibration of the settlement parameter".
    """
    if isinstance(traffic, TrafficMix):
        if vehicle is not None:
            raise ValueError("traffic is a TrafficMix: its classes give the vehicles and speeds; pass vehicle=None")
        speed = None
    else:
        vehicle = Vehicle.locomotive() if vehicle is None else vehicle
        traffic = Traffic.from_mgt(0.07, 21.0) if traffic is None else traffic
    legacy = dict(legacy)
    f = settings_of(CalibrationSettings, fit, take(legacy, CalibrationSettings), "calibrate_settlement")
    loop = LoopSettings.of(settings, take(legacy, LoopSettings, aliases={"load": "measurement_load"}),
                           where="calibrate_settlement")
    refuse(legacy, "calibrate_settlement")
    s0, tol, map_smoothing, subsection_length = f.s0, f.tol, f.map_smoothing, f.subsection_length
    rail, load, damping, smoothing = f.rail, loop.measurement_load, f.damping, f.smoothing
    geometry_band = f.geometry_band
    check_positive("s0", s0)
    check_positive("alpha", alpha)
    check_positive("subsection_length", subsection_length, unit="m")
    if method not in ("synchronised", "sigma"):
        raise ValueError(f"method = {method!r}: allowed are 'synchronised' and 'sigma'")
    prepared = _prepare(list(sections), rail, load, damping, smoothing, tracks, f.assumed_stiffness)
    if geometry_band is not None:
        short, long = (check_positive(f"geometry_band[{i}]", b, unit="m") for i, b in enumerate(geometry_band))
        if not short < long:
            raise ValueError(f"geometry_band = {tuple(geometry_band)!r}: must be (short, long) wavelengths [m] "
                             "with short < long")
        geometry_band = (short, long)
    args = (alpha, vehicle, speed, traffic, loop, geometry_band)
    edges = [_block_edges(sec.geometry.shape[1], sec.spacing, subsection_length) for sec, _ in prepared]
    if method == "synchronised":
        heights = dict(rail=rail or Rail.uic60(), load=load, smoothing=smoothing)
        return _judged(_synchronised(prepared, s0, args, map_smoothing, edges, tol, heights), prepared)
    return _judged(_sigma(prepared, s0, args, f.peak_to_peak, edges), prepared)


def explained_share(measured, predicted) -> float:
    r"""Share of the measured change that the model explains [-].

    .. math::

        E = 1 - \frac{\sum_{k,i} (d_{ki} - p_{ki})^2}{\sum_{k,i} d_{ki}^2}
          = 1 - \frac{\mathrm{rms}(d - p)^2}{\mathrm{rms}(d)^2}

    with :math:`d` the measured and :math:`p` the predicted change (any matching shapes, or
    lists of arrays of matching shapes, summed over all). 1: every measured change predicted;
    0: no better than predicting no change; negative: worse. Measurement noise in :math:`d`
    bounds it below 1 even for a perfect model: with noise of standard deviation
    :math:`\sigma_n` on every run, :math:`E \le c^2 / (c^2 + 2\sigma_n^2)` for a change of rms
    :math:`c`.

    References
    ----------
    .. [1] docs/theory.md, "Calibration of the settlement parameter" (how much a calibration
       explains).
    """
    if isinstance(measured, (list, tuple)):
        measured = np.concatenate([np.ravel(m) for m in measured])
        predicted = np.concatenate([np.ravel(q) for q in predicted])
    d, p = np.ravel(np.asarray(measured, float)), np.ravel(np.asarray(predicted, float))
    den = float(np.sum(d * d))
    return 1.0 - float(np.sum((d - p) ** 2)) / den if den > 0 else float("nan")


def _judged(res: CalibrationResult, prepared) -> CalibrationResult:
    """The quality checks of every calibration: explained share, runs and time span."""
    runs = max(sec.days.size for sec, _ in prepared)
    span = max(float(sec.days[-1] - sec.days[0]) for sec, _ in prepared)
    share = res.explained_share
    new = []
    if np.isnan(share):
        new.append("the share of the measured change the model explains could not be computed (no fit, or no "
                   "measured change)")
    elif share < MIN_EXPLAINED_SHARE:
        new.append(f"the model explains {share:.1%} of the measured change, less than {MIN_EXPLAINED_SHARE:.0%}: "
                   "the measured change is mostly something else (noise, misalignment of the runs, tamping, a "
                   "wrong vehicle or traffic), so s fits that")
    if runs < MIN_RUNS:
        new.append(f"{runs} geometry run(s) per section at most, fewer than {MIN_RUNS}: too few to tell the "
                   "settlement from the measurement noise of the first runs")
    if not span >= MIN_SPAN_DAYS:
        new.append(f"the runs span {span:g} days at most, less than {MIN_SPAN_DAYS:g}: the settlement over so short a "
                   "time is small against the measurement noise")
    res.message += (f"; the model explains {share:.1%} of the measured change ({runs} runs over {span:g} days)")
    if new:
        res.message += ("; " if res.ill_posed else "; ILL-POSED: ") + "; ".join(new)
    res.reasons = list(res.reasons) + new
    res.ill_posed = bool(res.ill_posed or new)
    res.runs, res.span_days = int(runs), span
    return res


def _blocks_summary(prepared, edges):
    m = sum(e.size - 1 for e in edges)
    length = float(np.mean([np.diff(e).mean() * sec.spacing for (sec, _), e in zip(prepared, edges)]))
    return m, length


def _too_few(m, length):
    return (f"only {m} sub-section(s) of about {length:.0f} m: the jackknife needs at least "
            f"{MIN_SUBSECTIONS} nearly independent sub-sections for an uncertainty (give longer or "
            f"more sections, or a shorter subsection_length if the track allows)")


def _overshoot_reason(names):
    return (f"at this s the model loop overshoots in section(s) {', '.join(map(repr, names))} (sleepers lose "
            "compression after updates: the update interval is past the stability bound of "
            "docs/levelling.md), so the model's geometry is a numerical artefact; use updates='auto' or "
            "shorter intervals")


def _synchronised(prepared, s0, args, map_smoothing, edges, tol, heights):
    alpha = args[0]
    # a second start on run 1 (same stiffness, heights from run 1) gives the instrument
    starts = []
    for sec, track in prepared:
        if sec.geometry.shape[0] >= 4:
            h1 = track_heights(track, sec.geometry[1] - sec.geometry[1].mean(), heights["load"], "mean-free",
                               0.0, heights["smoothing"])
            starts.append(track.with_height(h1))
        else:
            starts.append(None)
    s = s0
    it = 0
    for it in range(1, 21):
        units, instruments, meas, settle, over = [], [], [], [], []
        for (sec, track), start1 in zip(prepared, starts):
            zm, hist = _model_geometry(track, sec.days, s, *args)
            zmeas = sec.geometry - sec.geometry.mean(axis=1, keepdims=True)
            if _overshoots(hist):
                over.append(sec.name)
            if start1 is not None:
                z1, _ = _model_geometry(start1, sec.days[1:], s, *args)  # z1[j] is run j + 1
                r = 2
                v = (z1[r:] - z1[r - 1]) / s
            else:
                # Without the instrument the changes are taken from run 1, not run 0: the model
                # starts from run 0, so its predicted change levels out run 0's noise exactly
                # where the measured change from run 0 removes it, which would bias s up.
                r = 1 if zm.shape[0] >= 3 else 0
                v = None
            u = (zm[r + 1:] - zm[r]) / s  # predicted change per unit s
            units.append(u)
            instruments.append(u if v is None else v)
            meas.append(zmeas[r + 1:] - zmeas[r])
            sv = hist.settlement.values
            settle.append((sv[r + 1:] - sv[r]) / s)  # model settlement per unit s since run r
        num = sum(float(np.sum(v * d)) for v, d in zip(instruments, meas))
        den = sum(float(np.sum(v * u)) for v, u in zip(instruments, units))
        s_new = num / den if den > 0 else float("nan")
        if not np.isfinite(s_new) or s_new <= 0:
            why = ("the measured geometry changes are not explained by the model's "
                   f"predicted changes (regression gives s = {s_new:.3g})")
            return CalibrationResult(s=float("nan"), s_std=float("nan"), method="synchronised",
                                     alpha=alpha, misfit=float("nan"), iterations=it, ill_posed=True,
                                     message=why, reasons=[why])
        done = abs(s_new / s - 1.0) < tol
        s = s_new
        if done:
            break

    # delete-one-block jackknife: the ratio without each sub-section's sums
    parts = []
    for v, u, d, e in zip(instruments, units, meas, edges):
        for a, b in zip(e[:-1], e[1:]):
            parts.append((float(np.sum(v[:, a:b] * d[:, a:b])), float(np.sum(v[:, a:b] * u[:, a:b]))))
    parts = np.array(parts)
    tot = parts.sum(axis=0)
    loo = (tot[0] - parts[:, 0]) / (tot[1] - parts[:, 1])
    m, length = _blocks_summary(prepared, edges)
    s_std = _jackknife_std(loo) if m >= 2 else float("nan")
    resid = np.concatenate([(d - s * u).ravel() for u, d in zip(units, meas)])
    misfit = float(np.sqrt(np.mean(resid ** 2)))
    signal = float(np.sqrt(np.mean(np.concatenate([(s * u).ravel() for u in units]) ** 2)))

    s_map = {}
    for (sec, track), q, d in zip(prepared, settle, meas):
        # Per sleeper: the loaded geometry follows the settlement of the sleeper and its
        # neighbours, so the measured settlement is about minus the change of the geometry. Its
        # mean is lost in mean-free data; it is restored from the fitted s (the model's mean
        # settlement), then s_i follows by regression over the runs, smoothed along the track.
        meas_settle = -d + s * q.mean(axis=1, keepdims=True)
        w = max(1, int(round(map_smoothing / sec.spacing)))
        kern = np.ones(w) / w
        num = np.convolve(np.sum(meas_settle * q, axis=0), kern, mode="same")
        den = np.convolve(np.sum(q * q, axis=0), kern, mode="same")
        s_map[sec.name] = num / den

    plain = [sec.name for (sec, _), st in zip(prepared, starts) if st is None]
    msg = (f"s = {s:.3g} +- {s_std:.2g} mm/kN^{alpha:g} per pass (jackknife over {m} sub-sections of "
           f"about {length:.0f} m) from {sum(u.size for u in units)} sleeper-run changes; predicted-change "
           f"RMS {signal * 1e3:.3f} mm, residual RMS {misfit * 1e3:.3f} mm")
    if plain:
        msg += (f"; section(s) {', '.join(map(repr, plain))} have fewer than 4 runs: plain regression "
                "without the run-1 instrument, biased by the measurement noise of the first runs")
    reasons = []
    if m < MIN_SUBSECTIONS:
        reasons.append(_too_few(m, length))
    if over:
        reasons.append(_overshoot_reason(over))
    if not s_std <= ILL_POSED_RELATIVE_STD * s:
        reasons.append(f"the uncertainty exceeds {ILL_POSED_RELATIVE_STD:g} of the value: the estimate "
                       "changes too much from sub-section to sub-section")
    if reasons:
        msg += "; ILL-POSED: " + "; ".join(reasons)
    return CalibrationResult(s=s, s_std=s_std, method="synchronised", alpha=alpha, misfit=misfit,
                             iterations=it, ill_posed=bool(reasons), message=msg, s_map=s_map,
                             subsections=m, subsection_length=length, s_jackknife=loo,
                             details=dict(signal_rms=signal, instrument=not plain,
                                          plain_regression_sections=plain),
                             reasons=reasons, explained_share=explained_share(meas, [s * u for u in units]),
                             explained_share_per_section={sec.name: explained_share(d, s * u) for (sec, _), u, d
                                                          in zip(prepared, units, meas)})


def _sigma_explained(prepared, mod, meas) -> dict:
    """"sigma": the share of the measured change of sigma since day 0 that the model's change of
    sigma since day 0 explains (:func:`explained_share` on the sigma series), overall and per
    section; NaN where the model loop failed."""
    if mod is None:
        return dict(explained_share=float("nan"))
    d = [sig_m[0, 1:] - sig_m[0, 0] for sig_m, _ in meas]
    p = [sig[0, 1:] - sig[0, 0] for sig, _ in mod]
    return dict(explained_share=explained_share(d, p),
                explained_share_per_section={sec.name: explained_share(a, b) for (sec, _), a, b in zip(prepared, d, p)})


def _indices(z):
    zc = z - z.mean(axis=-1, keepdims=True)
    return zc.std(axis=-1), zc.max(axis=-1) - zc.min(axis=-1)


def _loo_indices(z, edges):
    """sigma and peak-to-peak per day (days x sleepers ``z``) of the whole section (row 0) and
    without each sub-section (rows 1...), from block sums: shape (1 + blocks, days) each."""
    sig_all, p2p_all = _indices(z)
    lo = edges[:-1]
    if lo.size == 1:  # one block: nothing to leave out
        return sig_all[None], p2p_all[None]
    s1 = np.add.reduceat(z, lo, axis=1)
    s2 = np.add.reduceat(z * z, lo, axis=1)
    nc = (z.shape[1] - np.diff(edges))[:, None]
    mean = (s1.sum(axis=1, keepdims=True) - s1).T / nc
    var = (s2.sum(axis=1, keepdims=True) - s2).T / nc - mean ** 2
    hi_b = np.maximum.reduceat(z, lo, axis=1).T
    lo_b = np.minimum.reduceat(z, lo, axis=1).T
    p2p = np.array([np.delete(hi_b, j, axis=0).max(axis=0) - np.delete(lo_b, j, axis=0).min(axis=0)
                    for j in range(lo.size)])
    return np.vstack([sig_all, np.sqrt(np.maximum(var, 0.0))]), np.vstack([p2p_all, p2p])


def _sigma(prepared, s0, args, use_p2p, edges):
    alpha = args[0]
    meas = [_loo_indices(sec.geometry, e) for (sec, _), e in zip(prepared, edges)]
    nblocks = [e.size - 1 if e.size > 2 else 0 for e in edges]
    # keep-set 0 is all data; keep-set j >= 1 leaves out one sub-section (section q, block b)
    keep = [(None, None)] + [(q, b) for q, nb in enumerate(nblocks) for b in range(nb)]
    cache, overshoot = {}, {}
    failures = []

    def model(x):
        """Model indices per section at ln s = x, or None where the model loop fails there."""
        if x not in cache:
            try:
                with warnings.catch_warnings():
                    # the search visits s far from the answer on purpose; what the loop warns
                    # about at the chosen s is in the message (overshoot)
                    warnings.simplefilter("ignore", RuntimeWarning)
                    runs = [_model_geometry(track, sec.days, float(np.exp(x)), *args) for sec, track in prepared]
                cache[x] = [_loo_indices(z, e) for (z, _), e in zip(runs, edges)]
                overshoot[x] = [sec.name for (sec, _), (_, hist) in zip(prepared, runs) if _overshoots(hist)]
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                if not cache:  # at the start value: a genuine input problem, not a wild s
                    raise
                failures.append((float(np.exp(x)), str(exc)))
                cache[x] = None
        return cache[x]

    def residuals(x, j=0):
        mod = model(x)
        if mod is None:
            return None
        q_out, b_out = keep[j]
        r = []
        for q, ((sig, p2p), (sig_m, p2p_m)) in enumerate(zip(mod, meas)):
            row = b_out + 1 if q == q_out else 0
            r.append((sig[row, 1:] - sig_m[row, 1:]) / sig_m[row, 0])
            if use_p2p:
                r.append((p2p[row, 1:] - p2p_m[row, 1:]) / p2p_m[row, 0])
        return np.concatenate(r)

    def cost(x):
        r = residuals(x)
        return 1e30 if r is None else float(np.sum(r ** 2))

    x0 = float(np.log(s0))
    model(x0)
    lo, hi = x0 - np.log(100.0), x0 + np.log(100.0)
    # 1 % in s is far inside any uncertainty the jackknife finds
    opt = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options=dict(xatol=1e-2))
    x = float(opt.x)
    if model(x) is None:  # every value the search tried made the loop fail: keep the start
        x = x0
    s = float(np.exp(x))
    r0 = residuals(x)
    at_bound = min(x - lo, hi - x) < 0.05

    # jackknife: each leave-one-out misfit minimised on a spline through a grid of model runs
    half, step = 1.0, 0.25
    grid = x + step * np.arange(-round(half / step), round(half / step) + 1)
    grid = grid[(grid >= lo) & (grid <= hi)]
    ok = np.array([model(g) is not None for g in grid])
    centre = int(np.argmin(np.abs(grid - x)))
    a = centre
    while a > 0 and ok[a - 1]:
        a -= 1
    b = centre
    while b < grid.size - 1 and ok[b + 1]:
        b += 1
    grid = grid[a:b + 1]
    m, length = _blocks_summary(prepared, edges)
    x_loo = np.full(len(keep) - 1, np.nan)
    beyond = np.zeros(len(keep) - 1, dtype=bool)  # this fit left the grid (clipped to its edge)
    if grid.size >= 4:
        fine = np.linspace(grid[0], grid[-1], 40 * (grid.size - 1) + 1)
        for j in range(1, len(keep)):
            spline = CubicSpline(grid, np.array([residuals(g, j) for g in grid]), axis=0)
            k = int(np.argmin(np.sum(spline(fine) ** 2, axis=1)))
            if 0 < k < fine.size - 1:
                res = minimize_scalar(lambda t: float(np.sum(spline(t) ** 2)), bounds=(fine[k - 1], fine[k + 1]),
                                      method="bounded", options=dict(xatol=1e-4))
                x_loo[j - 1] = float(res.x)
            else:
                x_loo[j - 1] = fine[k]
                beyond[j - 1] = True
    else:
        beyond[:] = True
        x_loo[:] = x
    lost = int(np.sum(beyond))
    rel = _jackknife_std(x_loo) if x_loo.size >= 2 else float("nan")
    s_jack = np.where(beyond, np.nan, np.exp(x_loo))

    # Does one s reproduce each section's sigma at all? The day-averaged residual of a section
    # against its own jackknife spread: a model that cannot follow the measured evolution (e.g.
    # sigma grows while the model levels) leaves a residual far outside what the variability of
    # the track explains, and the s that minimises the misfit then means nothing.
    lack = []
    for q, ((sig, _), (sig_m, _)) in enumerate(zip(model(x), meas)):
        if sig.shape[0] < 3:  # fewer than 2 sub-sections in this section: no spread to compare with
            continue
        res_q = np.mean((sig[:, 1:] - sig_m[:, 1:]) / sig_m[:, :1], axis=1)  # whole, then each left out
        spread = _jackknife_std(res_q[1:])
        if abs(res_q[0]) > LACK_OF_FIT * spread:
            name = prepared[q][0].name
            lack.append(f"section {name!r}: measured sigma {sig_m[0, 0] * 1e3:.3f} -> {sig_m[0, -1] * 1e3:.3f} mm, "
                        f"model {sig[0, 0] * 1e3:.3f} -> {sig[0, -1] * 1e3:.3f} mm (mean residual "
                        f"{abs(res_q[0]) / spread:.1f} of its jackknife standard deviations)")

    # no finite uncertainty where the misfit does not bound s, or where the fit describes nothing
    unbounded = bool(at_bound or lost or lack or overshoot.get(x))
    s_std = float("inf") if unbounded else float(s * rel)
    msg = (f"s = {s:.3g} mm/kN^{alpha:g} per pass by sigma{' and peak-to-peak' if use_p2p else ''} misfit; "
           + (f"no finite relative uncertainty (jackknife spread {rel:.2f}, see below)" if unbounded else
              f"relative uncertainty {rel:.2f}")
           + f" (jackknife over {m} sub-sections of about {length:.0f} m)")
    reasons = []
    if lack:
        reasons.append("no single s reproduces the measured sigma: " + "; ".join(lack))
    if overshoot.get(x):
        reasons.append(_overshoot_reason(overshoot[x]))
    if m < MIN_SUBSECTIONS:
        reasons.append(_too_few(m, length))
    if at_bound:
        reasons.append(f"the best fit is at the edge of the searched range {np.exp(lo):.2g} ... {np.exp(hi):.2g}")
    if lost:
        reasons.append(f"leaving out one sub-section moves s by more than a factor {np.exp(half):.1f} "
                       f"({lost} of {x_loo.size} sub-sections)")
    if not rel <= ILL_POSED_RELATIVE_STD:
        reasons.append(f"the uncertainty exceeds {ILL_POSED_RELATIVE_STD:g} of the value")
    if reasons:
        msg += ("; ILL-POSED: " + "; ".join(reasons) + ". sigma of the loaded geometry can stay nearly "
                "constant while the geometry changes a lot, so it rarely determines s; use synchronised runs")
    if failures:
        msg += (f"; the model loop failed at s = {', '.join(f'{f[0]:.2g}' for f in failures)} "
                f"({failures[0][1]}); the search kept away from those values")
    sig_scale = float(np.mean([mm[0][0, 0] for mm in meas]))
    return CalibrationResult(s=s, s_std=s_std, method="sigma", alpha=alpha,
                             misfit=float(np.sqrt(np.mean(r0 ** 2)) * sig_scale), iterations=int(opt.nfev),
                             ill_posed=bool(reasons), message=msg, subsections=m, subsection_length=length,
                             s_jackknife=s_jack, reasons=reasons, **_sigma_explained(prepared, model(x), meas),
                             details=dict(relative_uncertainty=float(rel), evaluations=len(cache),
                                          model_failures=failures, overshoot=overshoot.get(x, []),
                                          lack_of_fit=lack))
