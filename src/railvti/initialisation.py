"""Track initialisation from day-0 recording-car measurements (docs/theory.md "Initialisation
from measurements"; Kumar et al. 2021, section "Model initialization", eqs. 22-23).

Two measurements, one value per sleeper, both taken under the measurement wheel load ``F_m``:

* static deflection ``w_s`` (loaded minus unloaded rail level) -> support stiffness ``k``;
* loaded vertical geometry ``z`` (rail level under the load, positive up) -> support heights ``h``.

Without a deflection run (most recording cars measure only the geometry) the stiffness is an
assumption (:class:`AssumedStiffness`: a given stiffness, or a deflection under the measurement
load) and only the heights are solved; every output then says so.

The deflection does not depend on the heights (paper eq. 23 with h = 0), so ``k`` is fitted first:
``w_j(k) = F_m [K(k)^{-1}]_{jj}`` is matched to ``w_s`` by scipy's trust-region least squares in
``log k`` (positivity for free), started from the Winkler guess and given the exact sparse
Jacobian ``d[K^{-1}]_{jj}/dk_i = -([K^{-1}]_{ji})^2``. Its entries come from the selected inverse
of the banded ``K`` within a band wide enough that every dropped entry is below 1e-10 of the
diagonal (the influence decays like ``exp(-2 beta |x|)``). The geometry is then linear in ``h``;
the heights follow from one sparse linear solve.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.optimize import brentq, least_squares
from scipy.sparse.linalg import spsolve

from . import banded
from ._plausible import check as check_plausible
from ._plausible import PlausibilityWarning, largest, typical
from ._validate import check_array, check_integer, check_number, check_positive
from .sleeper import static_equivalent
from .supports import check_supports, local_sensitivities
from .track import (BANDWIDTH, STATIC_PADDING, Rail, Track, assemble, assemble_rail_band, element_stiffness,
                    loaded_geometry, static_measurements, unloaded_state,
                    padding_nodes, self_weight_load, static_deflection, winkler_parameters)


#: plausible support stiffness per sleeper (rail seat) [N/m]: 1-2000 kN/mm (ballasted track with or
#: without pads is 20-500 kN/mm); a value outside betrays a unit slip
ASSUMED_STIFFNESS_RANGE = (1e6, 2e9)
#: plausible track deflection under the measurement load [m] (as :func:`initialise` checks it)
ASSUMED_DEFLECTION_RANGE = (1e-5, 0.05)
#: largest coefficient of variation of an assumed stiffness [-]
ASSUMED_STIFFNESS_MAX_COV = 2.0


@dataclass(frozen=True)
class AssumedStiffness:
    """A support stiffness assumed for a section without a deflection run.

    Give exactly one of ``stiffness`` and ``deflection``; the track then has that stiffness under
    every sleeper (:meth:`support_stiffness`) and only the heights come from the measured loaded
    geometry.

    Parameters
    ----------
    stiffness : float, optional
        Support stiffness per sleeper (rail seat) [N/m], within :data:`ASSUMED_STIFFNESS_RANGE`.
    deflection : float, optional
        Static deflection of the track under the measurement load [m], positive down, within
        :data:`ASSUMED_DEFLECTION_RANGE` (e.g. from a survey of similar track).
    cov : float
        Coefficient of variation (std / mean) of the stiffness from sleeper to sleeper [-],
        ``0 <= cov <= 2``. It does not change the initialised track (the best estimate is the
        uniform one); the Monte Carlo forecast band (:func:`railvti.montecarlo.forecast_band`)
        draws log-normal stiffness fields with it and re-solves the heights from the measured
        geometry for each.
    correlation_length : float
        Correlation length of those fields [m] (exponential correlation; 0: independent from
        sleeper to sleeper).

    References
    ----------
    .. [1] docs/theory.md, "Initialisation from measurements" (a section without a deflection run).
    """

    stiffness: float | None = None
    deflection: float | None = None
    cov: float = 0.0
    correlation_length: float = 0.0

    def __post_init__(self):
        if (self.stiffness is None) == (self.deflection is None):
            raise ValueError("AssumedStiffness: give exactly one of stiffness [N/m] and deflection [m] "
                             f"(got stiffness = {self.stiffness!r}, deflection = {self.deflection!r})")
        if self.stiffness is not None:
            _check_range("stiffness", self.stiffness, ASSUMED_STIFFNESS_RANGE, "N/m",
                         "per sleeper (rail seat), 1-2000 kN/mm; the Python API takes N/m")
        else:
            _check_range("deflection", self.deflection, ASSUMED_DEFLECTION_RANGE, "m",
                         "under the measurement load, 0.01-50 mm; the Python API takes metres")
        _check_range("cov", self.cov, (0.0, ASSUMED_STIFFNESS_MAX_COV), "-", "std / mean of the stiffness")
        _check_range("correlation_length", self.correlation_length, (0.0, 1e4), "m", "of the stiffness field")

    def support_stiffness(self, spacing: float, rail: Rail, load: float) -> float:
        r"""The uniform support stiffness [N/m] of the assumption.

        For an assumed deflection :math:`w`, the ``k`` of a uniform track on discrete supports
        whose deflection under the measurement load ``load`` [N] is :math:`w`:
        :math:`F_m [\mathbf K(k)^{-1}]_{jj} = w` (paper eq. 23, the deflection the fit of
        :func:`initialise` matches), solved by Brent's method in :math:`\ln k` around the
        Winkler guess :math:`k = l (F_m / 2w)^{4/3} (4EI)^{-1/3}` (paper eq. 22). ``spacing``
        [m] and ``rail`` as for :func:`initialise`.
        """
        if self.stiffness is not None:
            return float(self.stiffness)
        w = float(self.deflection)
        k0 = float(winkler_stiffness(w, spacing, rail.EI, load))

        def misfit(logk):
            with warnings.catch_warnings():
                # the bracket probes stiffnesses e^4 times off the Winkler guess on purpose; the
                # stiffness found is judged where the track is built with it
                warnings.simplefilter("ignore", PlausibilityWarning)
                tr = Track(stiffness=np.full(5, np.exp(logk)), damping=0.0, height=np.zeros(5), spacing=spacing,
                           rail=rail)
            return float(static_deflection(tr, load)[2]) / w - 1.0

        return float(np.exp(brentq(misfit, np.log(k0) - 4.0, np.log(k0) + 4.0, xtol=1e-12)))

    def describe(self, spacing: float = 0.6, rail: Rail | None = None, load: float = 103e3) -> str:
        """The assumption in words (for reports and file attributes)."""
        rail = Rail.uic60() if rail is None else rail
        k = self.support_stiffness(spacing, rail, load)
        text = f"assumed uniform support stiffness {k / 1e6:.4g} kN/mm"
        if self.deflection is not None:
            text += f" (from an assumed deflection of {self.deflection * 1e3:.4g} mm under {load / 1e3:.4g} kN)"
        text += f", coefficient of variation {self.cov:.3g}"
        if self.cov > 0:
            text += f" (correlation length {self.correlation_length:.3g} m)"
        return text + "; no deflection measured"

    def to_attrs(self, prefix: str = "assumed_") -> dict:
        """Plain attributes (NaN: not given) that :meth:`from_attrs` reads back."""
        nan = float("nan")
        return {f"{prefix}stiffness_N_per_m": nan if self.stiffness is None else float(self.stiffness),
                f"{prefix}deflection_m": nan if self.deflection is None else float(self.deflection),
                f"{prefix}stiffness_cov": float(self.cov),
                f"{prefix}stiffness_correlation_length_m": float(self.correlation_length)}

    @classmethod
    def from_attrs(cls, attrs: dict, prefix: str = "assumed_") -> "AssumedStiffness | None":
        k, w = (float(attrs.get(f"{prefix}{n}", float("nan"))) for n in ("stiffness_N_per_m", "deflection_m"))
        if not (np.isfinite(k) or np.isfinite(w)):
            return None
        return cls(stiffness=k if np.isfinite(k) else None, deflection=w if np.isfinite(w) else None,
                   cov=float(attrs.get(f"{prefix}stiffness_cov", 0.0)),
                   correlation_length=float(attrs.get(f"{prefix}stiffness_correlation_length_m", 0.0)))


def _check_range(name, value, bounds, unit, what):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"AssumedStiffness.{name} = {value!r}: must be a number [{unit}]") from None
    lo, hi = bounds
    if not (np.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"AssumedStiffness.{name} = {value!r} {unit}: allowed {lo:g} ... {hi:g} {unit} ({what})")


@dataclass
class InitialisationReport:
    """What :func:`initialise` did and how well the track reproduces the measurements.

    Attributes
    ----------
    iterations : int
        Jacobian evaluations of the stiffness fit.
    optimizer_status : str
        scipy's message.
    deflection_rmse, geometry_rmse : float
        RMSE of the back-calculated deflection and geometry against the measurements [m].
    datum : str
        ``"absolute"`` or ``"mean-free"``: how the geometry was read (see :func:`initialise`).
    winkler_stiffness : ndarray
        The first guess ``k_i = l (F / (2 w_i))^{4/3} (4EI)^{-1/3}`` [N/m] (paper eq. 22).
    back_deflection, back_geometry : ndarray
        The track's own deflection and geometry (geometry mean-free if the datum is).
    assumed_stiffness : AssumedStiffness or None
        The assumption the stiffness rests on when no deflection was measured (then
        ``deflection_rmse`` is NaN and ``winkler_stiffness`` is the Winkler stiffness of the
        track's own deflection); ``None``: fitted to a measured deflection.
    stiffness_source : str
        ``"measured deflection"`` or the assumption in words (:meth:`AssumedStiffness.describe`).
    """

    iterations: int
    optimizer_status: str
    deflection_rmse: float
    geometry_rmse: float
    datum: str
    winkler_stiffness: np.ndarray
    back_deflection: np.ndarray
    back_geometry: np.ndarray
    assumed_stiffness: AssumedStiffness | None = None
    stiffness_source: str = "measured deflection"

    @property
    def stiffness_assumed(self) -> bool:
        """True when the stiffness is an assumption, not fitted to a measured deflection."""
        return self.assumed_stiffness is not None


def winkler_stiffness(deflection, spacing: float, EI: float, load: float) -> np.ndarray:
    """First guess of the support stiffness from the Winkler beam, paper eq. (22).

    ``k_i = l (F / (2 w_i))^{4/3} (4 EI)^{-1/3}`` [N/m], from ``w0 = F beta / (2u)``, ``u = k/l``.
    """
    w = np.asarray(deflection, float)
    return spacing * (load / (2.0 * w)) ** (4.0 / 3.0) * (4.0 * EI) ** (-1.0 / 3.0)


def _check_measurements(deflection, geometry):
    w = check_array("deflection", deflection)
    z = _check_geometry(geometry, w.size)
    if (w <= 0).any():
        i = int(np.argmax(w <= 0))
        raise ValueError(f"deflection[{i}] = {w[i]!r} m: the static deflection under the load must be > 0 "
                         "(positive down)")
    check_plausible("deflection", "deflection", typical(w), what="median")
    return w, z


def _check_geometry(geometry, size=None):
    z = check_array("geometry", geometry, size=size)
    check_plausible("geometry", "geometry", largest(z - np.mean(z)), what="largest deviation from its mean")
    return z


_DATUMS = ("auto", "absolute", "mean-free")


@dataclass(frozen=True)
class InitialisationSettings:
    """How :func:`initialise` reads the measured geometry and fits the supports to it.

    The same fields can be given to :func:`initialise` as keywords (``smoothing=3.0``); a settings
    object is for code that passes one choice to several calls.

    Parameters
    ----------
    datum : {"auto", "absolute", "mean-free"}
        ``"absolute"``: the geometry is the rail level itself (e.g. computed by
        :func:`railvti.loaded_geometry`) and fixes every height. ``"mean-free"``: the geometry
        is known up to a constant, as recording cars deliver it; a uniform lift is then free and
        the heights get the mean ``height_mean`` (paper: "mean of h fixed"). ``"auto"`` takes
        mean-free when the geometry's mean is below 1e-3 of the mean deflection, else absolute.
    height_mean : float
        Mean support height for the mean-free datum [m].
    smoothing : float, optional
        For noisy geometry: wavelength [m] below which the height-dependent part of the measured
        geometry is treated as noise (zero-phase low-pass) before the heights are solved. Short
        waves in ``h`` barely show in the loaded geometry of a stiff rail, so the exact solve
        amplifies short-wave noise; ``None`` (default) is the exact solve.
    max_iterations : int
        Limit on Jacobian evaluations of the stiffness fit.
    tolerance : float
        Tensionless supports: largest misfit [m] of the back-calculated deflection and geometry
        at which the fit stops; the default, 0.1 um, is the resolution of the measurement files
        (mm with four decimals) and far below a recording car's noise.

    References
    ----------
    .. [1] docs/theory.md, "Initialisation from measurements"; Kumar et al. (2021),
       DOI 10.1177/09544097211024803, eqs. (22)-(23).
    """

    datum: str = "auto"
    height_mean: float = 0.0
    smoothing: float | None = None
    max_iterations: int = 50
    tolerance: float = 1e-7

    def __post_init__(self):
        # refused at construction, so a settings object shared by several calls is judged once,
        # with the unit-slip guards of the config (mm given as m, um as m)
        if self.datum not in _DATUMS:
            raise ValueError(f"datum = {self.datum!r}: allowed are 'auto', 'absolute', 'mean-free'")
        check_plausible("support_height", "height_mean", check_number("height_mean", self.height_mean, unit="m"))
        if self.smoothing is not None:
            check_plausible("wavelength", "smoothing", check_positive("smoothing", self.smoothing, unit="m"))
        check_integer("max_iterations", self.max_iterations, 1)
        check_plausible("fit_tolerance", "tolerance", check_positive("tolerance", self.tolerance, unit="m"))

    @classmethod
    def _of(cls, settings, keywords: dict):
        """The settings of one :func:`initialise` call: ``settings`` or the keywords."""
        names = tuple(cls.__dataclass_fields__)
        unknown = [k for k in keywords if k not in names]
        if unknown:
            raise TypeError(f"initialise() got an unexpected keyword argument {unknown[0]!r} (its options are "
                            f"{', '.join(names)}, and deflection, geometry, spacing, rail, measurement_load, "
                            "support_damping, supports, assumed_stiffness, two_layer, settings)")
        if settings is None:
            return cls(**keywords)
        if not isinstance(settings, cls):
            raise TypeError(f"settings = {settings!r}: must be a railvti.InitialisationSettings")
        if keywords:
            raise TypeError(f"settings and {', '.join(keywords)} both given: give the options either as a "
                            "railvti.InitialisationSettings or as keywords")
        return settings


def initialise(deflection, geometry, spacing: float = 0.6, rail: Rail | None = None,
               measurement_load: float = 103e3, support_damping=5e4, *, supports: str = "linear",
               assumed_stiffness: AssumedStiffness | None = None, two_layer=None,
               settings: InitialisationSettings | None = None, **keywords):
    """Build a track from measured static deflection and loaded geometry (paper eqs. 22-23).

    Parameters
    ----------
    deflection : array_like, shape (N,), or None
        Static deflection under ``load`` at each sleeper, relative to the unloaded track [m],
        positive down. ``None`` when no deflection was measured: then ``assumed_stiffness``
        must say what the stiffness is taken to be.
    geometry : array_like, shape (N,)
        Loaded vertical geometry at each sleeper [m], positive up.
    spacing : float
        Sleeper spacing [m].
    rail : Rail, optional
        Rail of the track (default UIC60).
    measurement_load : float
        Wheel load of the measurement [N].
    support_damping : float or array_like
        Support damping for the returned track [N s/m].
    supports : {"linear", "tensionless"}
        Support model of the returned track (:mod:`railvti.supports`); the measurements are
        matched with that model's static solutions.
    assumed_stiffness : AssumedStiffness, optional
        For a section without a deflection run (``deflection=None``): the support stiffness
        assumed under every sleeper (given, or from an assumed deflection,
        :meth:`AssumedStiffness.support_stiffness`). The heights are then solved from the
        geometry on that stiffness alone (:func:`solve_heights`); the report's
        ``assumed_stiffness`` and ``stiffness_source`` say what was assumed, and
        ``deflection_rmse`` is NaN. A wrong assumption still reproduces the measured geometry
        exactly (any stiffness does), so the geometry RMSE cannot reveal it: the heights and
        the forces follow the assumption. Linear supports only (without a deflection run a gap
        under a sleeper cannot be told from a soft support).
    two_layer : railvti.sleeper.TwoLayer, optional
        Rail pad and sleeper of two-layer supports: the returned track has them, and its
        stiffness, damping and heights are the layer below the sleeper's (:mod:`railvti.twolayer`;
        docs/theory.md "Two-layer supports", also for the assumption that makes the tensionless
        fit determinate).
    settings : InitialisationSettings, optional
        The geometry's datum, its smoothing and the limits of the fit (``datum``,
        ``height_mean``, ``smoothing``, ``max_iterations``, ``tolerance``; see
        :class:`InitialisationSettings` for each). Default: ``InitialisationSettings()``.
    **keywords
        The same fields as keywords, e.g. ``smoothing=3.0``: equivalent to
        ``settings=InitialisationSettings(smoothing=3.0)`` (not together with ``settings``).

    Returns
    -------
    track : Track
    report : InitialisationReport

    Notes
    -----
    Tensionless supports make both measurements nonlinear in ``k`` and ``h`` (a support carries
    only once its gap is closed). Starting from the linear solution (every support in contact),
    ``k`` and ``h`` are fitted together by least squares with the exact Jacobian of the contact
    states (:func:`_fit_tensionless`) until both back-calculated measurements agree with the
    measured ones to ``tolerance``; if the misfit stays above ``10 tolerance`` the data are not
    consistent with tensionless supports (they may, for instance, come from a track whose
    supports do pull, as the bundled synthetic sections do) and a ValueError says so.

    A single deflection measurement cannot tell a gap under a sleeper from a soft support: a
    sleeper hanging 0.2 mm above its ballast and a soft one deflect alike under one load. The
    fit keeps the support soft and in contact where the data allow it (it starts there);
    telling the two apart needs a second deflection measurement under another load (a gap is
    an offset of the load-deflection line, a soft support its slope), which railvti does not
    take yet.

    References
    ----------
    .. [1] N. Kumar, C. Kossmann, S. Scheriau, K. Six, "An efficient physical-based method for
       predicting the long-term evolution of vertical railway track geometries", Proc IMechE
       Part F (2021), DOI 10.1177/09544097211024803, eqs. (22)-(23).
    .. [2] docs/theory.md, "Initialisation from measurements".
    """
    opts = InitialisationSettings._of(settings, keywords)
    datum, height_mean, smoothing = opts.datum, opts.height_mean, opts.smoothing
    max_iterations, tolerance = opts.max_iterations, opts.tolerance
    rail = Rail.uic60() if rail is None else rail
    load = measurement_load
    check_positive("spacing", spacing, unit="m")
    check_positive("measurement_load", load, unit="N")
    if assumed_stiffness is not None or deflection is None:
        if two_layer is not None:
            raise ValueError("two_layer with an assumed stiffness (deflection = None): two-layer supports are "
                             "initialised from a measured deflection only, for now; initialise the single layer")
        return _initialise_assumed(assumed_stiffness, deflection, geometry, spacing, rail, load, support_damping,
                                   datum, height_mean, smoothing, supports)
    w_s, z = _check_measurements(deflection, geometry)
    check_plausible("measurement_load", "measurement_load", load)
    check_plausible("sleeper_spacing", "spacing", spacing)
    if datum == "auto":
        datum = "mean-free" if abs(z.mean()) < 1e-3 * w_s.mean() else "absolute"
    elif datum not in ("absolute", "mean-free"):
        raise ValueError(f"datum = {datum!r}: allowed are 'auto', 'absolute', 'mean-free'")

    check_supports(supports)
    check_positive("tolerance", tolerance, unit="m")
    k0 = winkler_stiffness(w_s, spacing, rail.EI, load)
    k, nit, status = _fit_stiffness(w_s, k0, spacing, rail, load, max_iterations)
    make = _track_maker(w_s.size, support_damping, spacing, rail, supports, two_layer)
    h = solve_heights(z, k, spacing, rail, load, datum, height_mean, smoothing, node_load=make.weight)
    track = make(k, h)
    back_w, back_z = static_measurements(track, load)
    if supports == "tensionless":
        # fit to the geometry the linear solution keeps (with smoothing: the measured one without
        # its short-wave noise)
        target = z if smoothing is None else loaded_geometry(replace(track, supports="linear"), load)
        track, more, message = _fit_tensionless(track, w_s, target, datum, height_mean, load,
                                                max(max_iterations, 30), tolerance, make, k, h)
        nit += more
        status = f"{status}; {message}"
        back_w, back_z = static_measurements(track, load)
    if datum == "mean-free":
        back_z = back_z - back_z.mean()
        zc = z - z.mean()
    else:
        zc = z
    report = InitialisationReport(
        iterations=nit, optimizer_status=status,
        deflection_rmse=float(np.sqrt(np.mean((back_w - w_s) ** 2))),
        geometry_rmse=float(np.sqrt(np.mean((back_z - zc) ** 2))),
        datum=datum, winkler_stiffness=k0, back_deflection=back_w, back_geometry=back_z)
    return track, report


def _initialise_assumed(assumed, deflection, geometry, spacing, rail, load, damping, datum, height_mean, smoothing,
                        supports):
    """:func:`initialise` without a deflection run: the heights on the assumed stiffness."""
    if assumed is None:
        raise ValueError("deflection = None: no deflection was measured, so the support stiffness is unknown; give "
                         "assumed_stiffness=railvti.AssumedStiffness(stiffness=... [N/m]) or "
                         "AssumedStiffness(deflection=... [m] under the measurement load)")
    if deflection is not None:
        raise ValueError("deflection and assumed_stiffness both given: the stiffness is fitted to a measured "
                         "deflection or assumed, not both; pass deflection=None to assume it")
    if not isinstance(assumed, AssumedStiffness):
        raise TypeError(f"assumed_stiffness = {assumed!r}: must be a railvti.AssumedStiffness")
    if supports != "linear":
        check_supports(supports)
        raise ValueError(f"supports = {supports!r} with an assumed stiffness: without a deflection run a gap under a "
                         "sleeper cannot be told from a soft support; initialise with supports='linear'")
    z = _check_geometry(geometry)
    k = np.full(z.size, assumed.support_stiffness(spacing, rail, load))
    w_mean = float(static_deflection(Track(stiffness=k[:5], damping=0.0, height=np.zeros(5), spacing=spacing,
                                           rail=rail), load)[2])
    if datum == "auto":
        datum = "mean-free" if abs(z.mean()) < 1e-3 * w_mean else "absolute"
    elif datum not in ("absolute", "mean-free"):
        raise ValueError(f"datum = {datum!r}: allowed are 'auto', 'absolute', 'mean-free'")
    h = solve_heights(z, k, spacing, rail, load, datum, height_mean, smoothing)
    track = Track(stiffness=k, damping=damping, height=h, spacing=spacing, rail=rail)
    back_w, back_z = static_measurements(track, load)
    zc = z
    if datum == "mean-free":
        back_z, zc = back_z - back_z.mean(), z - z.mean()
    text = assumed.describe(spacing, rail, load)
    report = InitialisationReport(
        iterations=0, optimizer_status=f"stiffness not fitted: {text}", deflection_rmse=float("nan"),
        geometry_rmse=float(np.sqrt(np.mean((back_z - zc) ** 2))), datum=datum,
        winkler_stiffness=winkler_stiffness(back_w, spacing, rail.EI, load), back_deflection=back_w,
        back_geometry=back_z, assumed_stiffness=assumed, stiffness_source=text)
    return track, report


#: weight of the open gaps (relative to the misfit of the measurements) in the two-layer
#: tensionless fit: one deflection run cannot tell a gap from a soft support, and of the tracks
#: that match the data the fit takes the one with the smallest gaps (docs/theory.md)
GAP_WEIGHT = 0.1


class _track_maker:
    """The track of the fitted support parameters ``(k, h)``: for the single layer the support
    itself; for two layers ``(k, h)`` are the static equivalent (series stiffness and raised
    height, :func:`railvti.sleeper.static_equivalent`), from which the ballast's follow."""

    def __init__(self, n, damping, spacing, rail, supports, two_layer):
        self.two_layer, self.args = two_layer, dict(damping=damping, spacing=spacing, rail=rail,
                                                     supports=supports, two_layer=two_layer)
        self.weight = self.kp = None
        if two_layer is not None:
            self.kp, _, ms = two_layer.arrays(n)
            self.weight = ms * 9.81

    def __call__(self, k, h):
        if self.two_layer is None:
            return Track(stiffness=k, height=h, **self.args)
        if np.any(k >= self.kp):
            i = int(np.argmax(k >= self.kp))
            raise ValueError(f"two_layer: at sleeper {i} the measured deflection needs a support of "
                             f"{k[i]:.4g} N/m, stiffer than its rail pad alone ({self.kp[i]:.4g} N/m)")
        return Track(stiffness=self.kp * k / (self.kp - k), height=h - self.weight / self.kp, **self.args)


def _fit_tensionless(track, w_s, z, datum, height_mean, load, max_iterations, tolerance, make, k_init, h_init):
    """Stiffness and heights whose tensionless static solutions reproduce both measurements.

    Least squares over ``(log k, h)`` (scipy's trust-region reflective method with ``lsmr``) on
    the residuals of the deflection and the loaded geometry (mean-free for the mean-free datum,
    with ``mean(h) = height_mean`` as a further equation), with the exact sparse Jacobian of the
    contact states at the current iterate: within a fixed contact set the statics are linear,
    so with ``g`` the loaded state's column of the inverse stiffness matrix (the rail's response
    to a unit load at the measured sleeper, :func:`railvti.supports.local_sensitivities`) and
    ``delta`` the compressions, ``dz_j/dh_i = k_i g_i`` and ``dz_j/dk_i = g_i delta_i`` over the
    supports in contact, and the deflection also subtracts the unloaded state's part (from the
    selected inverse of its banded matrix). Started from the linear solution. Returns ``(track,
    jacobian_evaluations, message)``.
    """
    n = track.n_sleepers
    spacing, rail = track.spacing, track.rail
    npad = padding_nodes(STATIC_PADDING, spacing)
    nt = n + 2 * npad
    owner = np.clip(np.arange(nt) - npad, 0, n - 1)
    Ke = element_stiffness(rail.EI, spacing)
    kg = np.array([Ke[0, 0] + Ke[2, 2], Ke[0, 1] + Ke[2, 3], Ke[1, 1] + Ke[3, 3]])
    Bk = Ke[0:2, 2:4].copy()
    _, beta = winkler_parameters(float(np.min(track.stiffness)) / 4.0, spacing, rail.EI)
    half = min(int(np.ceil(25.0 / (beta * spacing))), nt - 1)
    free = datum == "mean-free"
    sw = float(np.mean(w_s))
    # mean-free datum: the measured geometry is known up to a level c, a further unknown, and
    # the heights' mean is fixed by one more equation

    def split(theta):
        return np.exp(theta[:n]), theta[n:2 * n]

    def model(theta):
        return make(*split(theta))

    cache = {}

    def evaluate(theta):
        key = theta[:2 * n].tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = static_measurements(model(theta), load)
        return cache[key]

    def gaps(theta):
        # the open gaps under the unloaded rail [m] (two layers: the smallest-gap term)
        k, h = split(theta)
        a0 = unloaded_state(k[owner], h[owner], rail, spacing, supports="tensionless", node_load=make.weight[owner])
        return np.maximum(-(a0[0::2][npad:npad + n] + h), 0.0)

    def residual(theta):
        w, zz = evaluate(theta)
        r = [(w - w_s) / sw, (zz - z - (theta[2 * n] if free else 0.0)) / sw]
        if free:
            r.append(np.array([(theta[n:2 * n].mean() - height_mean) / sw]))
        if make.kp is not None:
            r.append(GAP_WEIGHT * gaps(theta) / sw)
        return np.concatenate(r)

    def jacobian(theta):
        k, h = split(theta)
        kp, hp = k[owner], h[owner]
        a0 = unloaded_state(kp, hp, rail, spacing, supports="tensionless",
                            node_load=None if make.weight is None else make.weight[owner])
        d = a0[0::2] + hp
        s = kp * np.maximum(d, 0.0)
        G = np.empty((n, 2 * half + 1))
        D = np.empty((n, 2 * half + 1))
        local_sensitivities(kg, Bk, kp, d, s, npad + np.arange(n), float(load), half, G, D)
        # the unloaded state: its banded matrix with the supports in contact, selected inverse
        touch0 = d > 0.0
        K0 = assemble_rail_band(Ke, nt)
        K0[0, 0::2] += np.where(touch0, kp, 0.0)
        L, Dg = banded.ldl_factor(K0)
        Z0 = banded.selected_inverse(L, Dg, 2 * half)
        j = np.repeat(np.arange(n), 2 * half + 1)
        off = np.tile(np.arange(-half, half + 1), n)
        node = j + npad + off
        ok = (node >= 0) & (node < nt)
        j, off, node = j[ok], off[ok], node[ok]
        g = G[j, off + half]
        dl = D[j, off + half]
        z0 = Z0[2 * np.abs(off), 2 * np.minimum(node, j + npad)] * touch0[node]
        k_n, d0 = kp[node], d[node]
        # theta = (log k, h): the chain rule gives k d/dk for the first block
        dz_dh, dz_dlk = k_n * g, k_n * g * dl
        dw_dh, dw_dlk = -dz_dh + k_n * z0, -dz_dlk + k_n * z0 * d0
        col_k, col_h = owner[node], n + owner[node]
        rows = [j, j, n + j, n + j]
        cols = [col_k, col_h, col_k, col_h]
        vals = [dw_dlk, dw_dh, dz_dlk, dz_dh]
        shape = (2 * n, 2 * n)
        if free:
            rows += [n + np.arange(n), np.full(n, 2 * n)]
            cols += [np.full(n, 2 * n), n + np.arange(n)]
            vals += [-np.ones(n), np.full(n, 1.0 / n)]
            shape = (2 * n + 1, 2 * n + 1)
        if make.kp is not None:
            # d gap_j / d h_j = -1 where the gap is open (the unloaded rail's own response to h
            # is left out: the term only decides along the directions the data leave free)
            open_ = np.flatnonzero(gaps(theta) > 0.0)
            rows += [shape[0] + open_]
            cols += [n + open_]
            vals += [np.full(open_.size, -GAP_WEIGHT)]
            shape = (shape[0] + n, shape[1])
        return sp.coo_matrix((np.concatenate(vals) / sw, (np.concatenate(rows), np.concatenate(cols))),
                             shape=shape).tocsr()  # duplicates (padding owned by the end sleepers) summed

    w0, z0_ = static_measurements(replace(track, supports="linear"), load)
    theta0 = np.concatenate([np.log(k_init), h_init] + ([[float(np.mean(z0_ - z))]] if free else []))
    upper = np.full(theta0.size, np.inf)
    if make.kp is not None:  # the equivalent support stays softer than the pad alone
        upper[:n] = np.log(make.kp) - 1e-9
    sol = least_squares(residual, theta0, jac=jacobian, method="trf", tr_solver="lsmr", x_scale="jac",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=max_iterations,
                        bounds=(-np.inf, upper))
    fitted = model(sol.x)
    w, zz = evaluate(sol.x)
    zc = z - z.mean() if free else z
    misfit = max(np.max(np.abs(w - w_s)), np.max(np.abs(((zz - zz.mean()) if free else zz) - zc)))
    if make.kp is not None:
        if misfit > 10 * tolerance:
            warnings.warn(f"two-layer tensionless supports: the measurements are matched to {misfit * 1e3:.3g} mm "
                          f"(largest misfit of deflection and geometry; rmse in the report), not to the "
                          f"tolerance {tolerance * 1e3:.3g} mm: where the data need the ballast to pull, the "
                          f"fit rests the sleeper on it with no force (docs/theory.md, 'Two-layer supports')",
                          RuntimeWarning, stacklevel=3)
        return fitted, int(sol.njev), (f"two-layer tensionless supports fitted by least squares, smallest "
                                       f"gaps; largest misfit {misfit * 1e6:.3g} um")
    if misfit > 10 * tolerance:
        raise ValueError(
            f"supports = 'tensionless': the measurements could not be matched with tensionless supports "
            f"(misfit {misfit * 1e3:.3g} mm after {sol.njev} Jacobian evaluations): the data imply gaps "
            f"under the sleepers that a single deflection run cannot resolve (docs/theory.md, 'Supports'); "
            f"initialise with supports='linear'")
    return fitted, int(sol.njev), f"tensionless supports matched by least squares to {misfit * 1e6:.2g} um"


def initialize(deflection, geometry, spacing: float = 0.6, rail: Rail | None = None, load: float = 103e3,
               damping=5e4, **options):
    """Deprecated spelling of :func:`initialise` (``load`` is its ``measurement_load`` and
    ``damping`` its ``support_damping``); kept so that existing code runs unchanged.

    References
    ----------
    .. [1] docs/nomenclature.md (one word for each quantity); docs/theory.md "Initialisation from
       measurements"; Kumar et al. (2021), DOI 10.1177/09544097211024803, eqs. (22)-(23).
    """
    warnings.warn("railvti.initialize is deprecated: use railvti.initialise (measurement_load=, "
                  "support_damping=)", DeprecationWarning, stacklevel=2)
    return initialise(deflection, geometry, spacing, rail, load, damping, **options)


# --------------------------------------------------------------------------- stiffness
def _band_sleepers(k, spacing, EI):
    """Sleepers either side whose Jacobian entries exceed 1e-10 of the diagonal one."""
    _, beta = winkler_parameters(float(np.min(k)), spacing, EI)
    return int(np.ceil(np.log(1e10) / (2.0 * beta * spacing))) + 1


def _fit_stiffness(w_s, k0, spacing, rail, load, max_iterations):
    n = w_s.size
    npad = padding_nodes(STATIC_PADDING, spacing)
    nt = n + 2 * npad
    scale = float(w_s.mean())
    S = min(_band_sleepers(k0 / 4.0, spacing, rail.EI), nt - 1)
    # owner[m]: section sleeper whose stiffness padded node m carries (edge repetition)
    owner = np.clip(np.arange(nt) - npad, 0, n - 1)
    rows, cols = [], []
    for d in range(-S, S + 1):
        j = np.arange(n)
        m = j + npad + d
        rows.append(j)
        cols.append(m)
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    cache = {}

    def factor(theta):
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            kp = np.exp(theta)[owner]
            K, _, _ = assemble(kp, np.zeros(nt), rail, spacing)
            L, D = banded.ldl_factor(K)
            cache[key] = (kp, L, D)
        return cache[key]

    def residual(theta):
        kp, L, D = factor(theta)
        Z = banded.selected_inverse(L, D, BANDWIDTH)
        return (load * Z[0, 0::2][npad:npad + n] - w_s) / scale

    def jacobian(theta):
        kp, L, D = factor(theta)
        Z = banded.selected_inverse(L, D, 2 * S)
        # Z between the w DOFs of section sleeper j and padded node m, |d| = |m - (j + npad)|
        a = np.minimum(rows + npad, cols)
        dist = np.abs(cols - (rows + npad))
        z = Z[2 * dist, 2 * a]
        vals = -load * z * z * kp[cols] / scale  # chain rule for theta = log k
        J = sp.coo_matrix((vals, (rows, owner[cols])), shape=(n, n))
        return J.tocsr()  # duplicates (padding owned by the end sleepers) are summed

    sol = least_squares(residual, np.log(k0), jac=jacobian, method="trf", tr_solver="lsmr",
                        x_scale=1.0, xtol=1e-14, ftol=1e-14, gtol=1e-14,
                        max_nfev=max_iterations)
    return np.exp(sol.x), int(sol.njev), str(sol.message)


# --------------------------------------------------------------------------- heights
def solve_heights(z, k, spacing, rail, load, datum="mean-free", height_mean=0.0, smoothing=None,
                  node_load=None):
    """Support heights [m] that give the loaded geometry ``z`` [m] on supports ``k`` [N/m].

    The height part of :func:`initialise` (paper eq. 23), for callers that already know the
    stiffness; ``datum``, ``height_mean`` and ``smoothing`` as there, ``load`` [N] the
    measurement load. The solve is one sparse linear system:

    Unknowns: all rail DOFs ``a`` of the padded track, the section heights ``h`` (the padding
    repeats the end heights) and, for the mean-free datum, the unknown level ``c``. Equations:
    static equilibrium ``K a + k h = F_sw`` on every DOF, and the measured unloaded rail level
    ``a_w,j = -z_j - F [K^{-1}]_{jj} + c`` at every section sleeper (the loaded level minus the
    load's own deflection), plus ``mean(h) = height_mean`` for the mean-free datum.
    ``node_load`` [N] per sleeper, optional: a further constant load on the rail at each sleeper
    (the sleepers' weight of two-layer supports, whose static equivalent ``k`` and ``h`` then are).
    """
    n = z.size
    npad = padding_nodes(STATIC_PADDING, spacing)
    nt = n + 2 * npad
    owner = np.clip(np.arange(nt) - npad, 0, n - 1)
    kp = k[owner]
    K, _, _ = assemble(kp, np.zeros(nt), rail, spacing)
    L, D = banded.ldl_factor(K)
    zdiag = banded.selected_inverse(L, D, BANDWIDTH)[0, 0::2][npad:npad + n]
    target = -z - load * zdiag  # unloaded rail deflection a_w (positive down) up to a level c
    if smoothing is not None:
        target = _lowpass(target, spacing, check_positive("smoothing", smoothing, unit="m"))

    ndof = 2 * nt
    free = datum == "mean-free"
    Kfull = _band_to_sparse(K)
    # k h on the w rows of every padded node
    Hk = sp.coo_matrix((kp, (2 * np.arange(nt), owner)), shape=(ndof, n))
    # measured level rows: a_w,j - c = target_j
    Sel = sp.coo_matrix((np.ones(n), (np.arange(n), 2 * (np.arange(n) + npad))), shape=(n, ndof))
    blocks = [[Kfull, Hk], [Sel, None]]
    fw = self_weight_load(nt, rail, spacing)
    if node_load is not None:
        fw[0::2] += np.asarray(node_load, float)[owner]
    rhs = [fw, target]
    if free:
        blocks[0].append(None)
        blocks[1].append(sp.coo_matrix(-np.ones((n, 1))))
        blocks.append([None, sp.coo_matrix(np.ones((1, n)) / n), None])
        rhs.append([height_mean])
    A = sp.bmat(blocks, format="csc")
    x = spsolve(A, np.concatenate([np.ravel(r) for r in rhs]))
    return x[ndof:ndof + n]


def track_heights(track, z, load, datum="mean-free", height_mean=0.0, smoothing=None):
    """The heights [m] of ``track``'s supports that give it the loaded geometry ``z`` [m]
    (:func:`solve_heights` with the track's stiffness; for two-layer supports the heights of the
    layer below the sleeper, through the static equivalent, :func:`railvti.sleeper.static_equivalent`,
    its mean then ``height_mean`` minus the pads' mean compression under the sleepers' weight).

    References
    ----------
    .. [1] docs/theory.md, "Initialisation from measurements" and "Two-layer supports".
    """
    if track.two_layer is None:
        return solve_heights(z, track.stiffness, track.spacing, track.rail, load, datum, height_mean, smoothing)
    ks, raise_, weight = static_equivalent(track.two_layer, track.stiffness, np.zeros(track.n_sleepers))
    return solve_heights(z, ks, track.spacing, track.rail, load, datum, height_mean, smoothing,
                         node_load=weight) - raise_


def _band_to_sparse(ab):
    n = ab.shape[1]
    diags, offs = [ab[0]], [0]
    for d in range(1, ab.shape[0]):
        diags += [ab[d, :n - d], ab[d, :n - d]]
        offs += [-d, d]
    return sp.diags(diags, offs, shape=(n, n), format="csc")


def _lowpass(x, spacing, wavelength):
    from scipy.signal import butter, sosfiltfilt
    fs = 1.0 / spacing
    fc = 1.0 / wavelength
    if fc >= 0.5 * fs:
        raise ValueError(f"smoothing = {wavelength} m: must be longer than twice the sleeper spacing "
                         f"({2 * spacing} m)")
    sos = butter(4, fc, btype="low", fs=fs, output="sos")
    return sosfiltfilt(sos, x)
