"""The rail irregularity: the vertical profile of the rail surface, a property of the track.

:class:`RailIrregularity` holds the short-wave profile of the rail surface (0.1-3 m waves, welds)
that excites the wheel on every pass: its generators (:meth:`RailIrregularity.from_spectrum`, from
the spectra of :mod:`railvti.irregularity`; :meth:`RailIrregularity.welds`), its file reader
(:meth:`RailIrregularity.from_file`, through :func:`railvti.io.read_rail_irregularity`) and its
statistics. Its figure is :func:`railvti.plotting.plot_rail_irregularity`. The model:
docs/theory.md, "Rail irregularity".

References
----------
.. [Claus] H. Claus, W. Schiehlen, "Modeling and simulation of railway bogie structural
   vibrations", Vehicle System Dynamics 29 (suppl.), 1998, 538-552 (the German spectrum, used
   here extrapolated below 3 m, see :func:`railvti.irregularity.german_psd`).
.. [Sato] Y. Sato, "Study on high-frequency vibrations in track operated with high-speed trains",
   Quarterly Report of RTRI 18(3), 1977 (the A/Omega^3 short-wave spectrum,
   :func:`railvti.irregularity.sato_psd`).
.. [Zhai] W. Zhai, *Vehicle-Track Coupled Dynamics: Theory and Applications*, Springer, 2020,
   ch. 3, DOI 10.1007/978-981-32-9283-3 (both spectra).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ._plausible import PlausibilityWarning, judge, largest
from ._plausible import check as check_plausible
from ._validate import check_array, check_band, check_number, check_positive
from .io import read_rail_irregularity, write_rail_irregularity
from .irregularity import GERMAN_PARAMETERS, german_psd, profile_from_psd, sato_psd
from .quality import d1_bandpass

__all__ = ["RailIrregularity", "SHORT_WAVE_BAND", "RMS_BANDS", "PLAUSIBLE_RMS_MAX", "DEFAULT_SAMPLE_SPACING",
           "COVERAGE_TOLERANCE", "section_rail_irregularity"]

#: Wavelength band of the short-wave rail irregularity [m] (wheel-on-track resonance at 0.5-1 m).
SHORT_WAVE_BAND = (0.1, 3.0)
#: Default wavelength bands [m] of :meth:`RailIrregularity.band_rms`.
RMS_BANDS = ((0.1, 0.3), (0.3, 1.0), (1.0, 3.0))
#: rms in :data:`SHORT_WAVE_BAND` above which a profile is implausible for a rail surface [m].
PLAUSIBLE_RMS_MAX = 1.0e-3
#: Default sample spacing of the generated profiles [m].
DEFAULT_SAMPLE_SPACING = 0.01
#: Positions this close [m] outside a profile's ends count as its ends: the floating-point
#: rounding of a wheel position computed as start + step * n, not an extrapolation.
COVERAGE_TOLERANCE = 1e-9

_BAND_FILTER_ORDER = 4
_TRANSIENT_WAVELENGTHS = 3.0  # left out at each end of a band-passed record, in long wavelengths


def _samples(name: str, value) -> np.ndarray:
    """A finite 1-D float array (a copy), the first bad value named."""
    try:
        shape = np.shape(value)
    except ValueError:  # ragged nested sequences
        shape = None
    if shape is None or len(shape) != 1:
        got = "a ragged sequence" if shape is None else f"shape {shape}"
        raise ValueError(f"{name}: expected a 1-D array of samples, got {got}")
    return check_array(name, value).copy()


def _range(start, end) -> tuple[float, float]:
    start, end = check_number("start", start, unit="m"), check_number("end", end, unit="m")
    if not end > start:
        raise ValueError(f"start = {start!r} m, end = {end!r} m: end must be greater than start")
    return start, end


def _grid(start: float, end: float, spacing: float) -> np.ndarray:
    """Equidistant samples from start to end (both included), step <= spacing."""
    n = int(np.ceil((end - start) / spacing * (1.0 - 1e-12))) + 1
    x = start + (end - start) * np.arange(n) / (n - 1)
    x[-1] = end
    return x


def _label(band) -> str:
    return f"{band[0]:g}-{band[1]:g} m"


class RailIrregularity:
    r"""Vertical irregularity of the rail surface, a property of the track.

    The profile :math:`\eta(x)` is the vertical position of the rail surface at
    position x [m], positive **up** (a dip is negative), in metres. It belongs to
    the rail: it does not settle, and every pass sees the same profile. In the
    wheel-rail approach :math:`\delta = z_w - w_r(x_w) + \eta(x_w)` (displacements
    positive down) a dip opens the contact, as ``roughness=`` of
    :func:`railvti.simulate_pass` does (docs/theory.md, "Wheel-rail contact" and
    "Rail irregularity").

    The profile **is** the piecewise-linear interpolant of its samples
    (:func:`numpy.interp`); it is defined from ``position[0]`` to
    ``position[-1]`` and nowhere else. Sample it finer than the shortest wave of
    interest (0.01 m, the default of the generators, puts 10 samples on a 0.1 m
    wave) and let it cover the whole wheel range of a pass: lead-in, section and
    lead-out (:meth:`check_covers`).

    ``irr(x)`` evaluates the profile at positions x (any shape); ``irr1 + irr2``
    is the sum of two profiles on their common coverage, exact on the union of
    their sample grids. Use it as the ``roughness`` of a pass
    (:func:`railvti.simulate_pass`) or as the rail irregularity of a track.

    Parameters
    ----------
    position : array_like, shape (n,)
        Sample positions x [m], finite and strictly increasing, n >= 2.
    elevation : array_like, shape (n,)
        Rail-surface elevation eta [m] at the samples, finite, positive up.
    name : str, optional
        Short label (reports, plots, NetCDF attributes).
    source : str, optional
        Where the profile comes from (generator and its parameters, file);
        set by the generators and the reader.

    Raises
    ------
    ValueError
        Naming the field, the first bad index and its value: NaN or inf, a
        position not greater than the previous one, unequal lengths, fewer
        than 2 samples.

    Warns
    -----
    RuntimeWarning
        If the rms in the 0.1-3 m band exceeds :data:`PLAUSIBLE_RMS_MAX` (1 mm).
        Plausible rail-surface values are 0 to about 0.5 mm: the German
        low/high-disturbance spectrum extrapolated below 3 m gives 0.095 /
        0.156 mm (:func:`german_psd`), the Sato spectrum 0.07-0.24 mm with its
        quoted (unverified) coefficients (:func:`sato_psd`), and the
        conventional acceptance tolerance of a finished weld is a crown of 0 to
        0.3 mm (:meth:`welds`). Several millimetres point to a unit slip
        (millimetres given where metres are expected) or to track geometry
        (D1, 3-25 m, about 1 mm) given as rail irregularity.

    Examples
    --------
    >>> import railvti as rv
    >>> irr = (rv.RailIrregularity.from_spectrum(-30.0, 606.0, seed=1)
    ...        + rv.RailIrregularity.welds(-30.0, 606.0, spacing=120.0, depth=0.2e-3,
    ...                                    length=1.0, kind="peak"))
    >>> irr.check_covers(-30.0, 606.0)
    """

    def __init__(self, position, elevation, *, name: str = "", source: str = ""):
        x = _samples("position", position)
        eta = _samples("elevation", elevation)
        if x.size != eta.size:
            raise ValueError(f"position has {x.size} samples but elevation has {eta.size}: "
                             "give one elevation per position")
        if x.size < 2:
            raise ValueError(f"position has {x.size} sample(s): a rail irregularity needs at least 2")
        step = np.diff(x)
        if (step <= 0).any():
            i = int(np.argmax(step <= 0)) + 1
            raise ValueError(f"position[{i}] = {float(x[i])!r} m is not greater than position[{i - 1}] = "
                             f"{float(x[i - 1])!r} m: positions must be strictly increasing "
                             "(sort the samples and remove duplicates)")
        if not isinstance(name, str) or not isinstance(source, str):
            raise ValueError(f"name = {name!r}, source = {source!r}: must be strings")
        x.flags.writeable = False
        eta.flags.writeable = False
        self._x, self._eta = x, eta
        self.name, self.source = name, source
        self._check_plausible()

    # ------------------------------------------------------------------ basics
    @property
    def position(self) -> np.ndarray:
        """Sample positions [m] (read-only)."""
        return self._x

    @property
    def elevation(self) -> np.ndarray:
        """Rail-surface elevation at the samples [m], positive up (read-only)."""
        return self._eta

    @property
    def start(self) -> float:
        """First covered position [m]."""
        return float(self._x[0])

    @property
    def end(self) -> float:
        """Last covered position [m]."""
        return float(self._x[-1])

    @property
    def sample_spacing(self) -> float:
        """Median distance between samples [m]."""
        return float(np.median(np.diff(self._x)))

    def __len__(self) -> int:
        return int(self._x.size)

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return (f"<RailIrregularity{label}: {self.start:g} to {self.end:g} m, {len(self)} samples, "
                f"rms {self.rms * 1e3:.3g} mm>")

    def __call__(self, x):
        """Elevation eta(x) [m] by linear interpolation between the samples.

        Parameters
        ----------
        x : float or array_like
            Positions [m], finite, inside [start, end].

        Returns
        -------
        float or ndarray
            eta at x [m], same shape as ``x``.

        Raises
        ------
        ValueError
            For a non-finite position, or a position outside the covered range
            (the profile is never extrapolated; positions within
            :data:`COVERAGE_TOLERANCE`, 1e-9 m, of an end are rounding and take
            the end's value).
        """
        xa = np.asarray(x, dtype=float)
        flat = xa.ravel()
        if flat.size == 0:
            return np.zeros(xa.shape)
        bad = ~np.isfinite(flat)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"x[{i}] = {float(flat[i])!r}: positions must be finite")
        lo, hi = float(flat.min()), float(flat.max())
        if lo < self._x[0] - COVERAGE_TOLERANCE or hi > self._x[-1] + COVERAGE_TOLERANCE:
            raise ValueError(f"rail irregularity{self._quoted()} covers {self.start:g} to {self.end:g} m, "
                             f"but positions {lo:g} to {hi:g} m were asked for; it is never extrapolated: "
                             "extend the profile")
        out = np.interp(flat, self._x, self._eta)
        return float(out[0]) if xa.ndim == 0 else out.reshape(xa.shape)

    def _quoted(self) -> str:
        return f" {self.name!r}" if self.name else ""

    def covers(self, start, end) -> bool:
        """True if the profile is defined everywhere from ``start`` to ``end`` (m)."""
        start, end = check_number("start", start, unit="m"), check_number("end", end, unit="m")
        return bool(self._x[0] - COVERAGE_TOLERANCE <= start and end <= self._x[-1] + COVERAGE_TOLERANCE
                    and start <= end)

    def check_covers(self, start, end, what: str = "the pass") -> None:
        """Raise a ValueError unless the profile covers ``start`` to ``end`` (m).

        Parameters
        ----------
        start, end : float
            Range that must be covered [m], e.g. the wheel range of a pass
            (by default from -30 m, the lead-in, to the section's end + 6 m).
        what : str
            What needs the range, for the message.

        Raises
        ------
        ValueError
            Saying which range is covered, which is needed, by how much each end
            falls short, and to extend the profile.
        """
        start, end = check_number("start", start, unit="m"), check_number("end", end, unit="m")
        if end < start:
            raise ValueError(f"start = {start!r} m, end = {end!r} m: end must not be less than start")
        if self.covers(start, end):
            return
        short = []
        if start < self._x[0]:
            short.append(f"{self._x[0] - start:g} m at the start")
        if end > self._x[-1]:
            short.append(f"{end - self._x[-1]:g} m at the end")
        raise ValueError(f"rail irregularity{self._quoted()} covers {self.start:g} to {self.end:g} m, but "
                         f"{what} needs {start:g} to {end:g} m (short by {' and '.join(short)}); extend "
                         f"the profile to cover {start:g} to {end:g} m (generate it over that range, or "
                         "give a longer file)")

    def __add__(self, other):
        """Sum of two profiles on their common coverage.

        The sum of two piecewise-linear functions is piecewise linear with
        breakpoints at the union of both sample grids, so sampling the sum on
        that union (inside the common coverage) is exact.

        Raises
        ------
        ValueError
            If the two profiles do not overlap.
        """
        if not isinstance(other, RailIrregularity):
            return NotImplemented
        lo, hi = max(self.start, other.start), min(self.end, other.end)
        if not lo < hi:
            raise ValueError(f"rail irregularities{self._quoted()} ({self.start:g} to {self.end:g} m) and"
                             f"{other._quoted()} ({other.start:g} to {other.end:g} m) do not overlap: "
                             "their sum is defined nowhere")
        a = self._x[(self._x >= lo) & (self._x <= hi)]
        b = other._x[(other._x >= lo) & (other._x <= hi)]
        x = np.union1d(a, b)
        name = " + ".join(n for n in (self.name, other.name) if n)
        source = " + ".join(f"({s})" for s in (self.source, other.source) if s)
        return RailIrregularity(x, self(x) + other(x), name=name, source=source)

    # ------------------------------------------------------------------ statistics
    @property
    def rms(self) -> float:
        r"""Root mean square of eta over the covered range [m] (mean not removed).

        Exact for the piecewise-linear profile: each segment of length h between
        samples a and b contributes :math:`h (a^2 + ab + b^2) / 3` to
        :math:`\int \eta^2 dx`.
        """
        a, b, h = self._eta[:-1], self._eta[1:], np.diff(self._x)
        return float(np.sqrt(np.sum(h * (a * a + a * b + b * b)) / (3.0 * (self.end - self.start))))

    def band_rms(self, bands=RMS_BANDS) -> dict:
        """rms per wavelength band [m].

        The profile is sampled on an equidistant grid (step: the median sample
        spacing, at most a tenth of the shortest band edge), band-passed by the
        zero-phase Butterworth filter of :func:`railvti.quality.d1_bandpass`
        (order 4, scipy ``butter`` + ``sosfiltfilt``, edges at -6 dB) with the
        band's edges, and the rms is taken with the filter transients left out:
        three long band edges at each end.

        Parameters
        ----------
        bands : sequence of (float, float)
            Wavelength bands (short, long) [m]; default 0.1-0.3, 0.3-1 and
            1-3 m.

        Returns
        -------
        dict
            ``{(short, long): rms [m]}``, in the order given.

        Raises
        ------
        ValueError
            For an invalid band, or a profile shorter than 8 long band edges
            (3 at each end are transients, 2 are left to average over).

        Notes
        -----
        A band-pass of finite order lets some variance of neighbouring
        wavelengths through and takes some from inside the band. For the
        German spectrum generated in exactly 0.1-3 m the expected band rms is
        7-9 % below the square root of the spectrum's band integral (the
        integral of S |H|^4 over the generated band, H the filter's frequency
        response); the sum of the band variances is not the variance of the
        union.
        """
        parsed = []
        for band in bands:
            check_band("band", band)
            parsed.append((float(band[0]), float(band[1])))
        if not parsed:
            return {}
        step = min(self.sample_spacing, min(lo for lo, _ in parsed) / 10.0)
        x = _grid(self.start, self.end, step)
        step = float(x[1] - x[0])
        eta = np.interp(x, self._x, self._eta)
        out = {}
        for lo, hi in parsed:
            trim = _TRANSIENT_WAVELENGTHS * hi
            if self.end - self.start < (2.0 * _TRANSIENT_WAVELENGTHS + 2.0) * hi:
                raise ValueError(f"band {_label((lo, hi))}: rail irregularity{self._quoted()} covers "
                                 f"{self.end - self.start:g} m; the band rms needs at least "
                                 f"{(2.0 * _TRANSIENT_WAVELENGTHS + 2.0) * hi:g} m ({_TRANSIENT_WAVELENGTHS:g} "
                                 f"x {hi:g} m at each end are filter transients)")
            f = d1_bandpass(eta, step, short_wavelength=lo, long_wavelength=hi, order=_BAND_FILTER_ORDER)
            keep = (x >= self.start + trim) & (x <= self.end - trim)
            out[(lo, hi)] = float(np.sqrt(np.mean(f[keep] ** 2)))
        return out

    def _check_plausible(self):
        low = judge("rail_irregularity", largest(self._eta))
        if low is not None and largest(self._eta) < PLAUSIBLE_RMS_MAX:
            warnings.warn(f"rail irregularity{self._quoted()}: the largest elevation is {largest(self._eta):.3g} m, "
                          f"{low[1]}", PlausibilityWarning, stacklevel=3)
        if float(np.max(np.abs(self._eta))) <= PLAUSIBLE_RMS_MAX:
            return  # a band rms cannot reach the limit (cheap common case)
        try:
            value = self.band_rms((SHORT_WAVE_BAND,))[SHORT_WAVE_BAND]
            what = f"in the {_label(SHORT_WAVE_BAND)} wavelength band"
        except ValueError:  # too short to band-pass: judge the whole profile
            value = self.rms
            what = "over the whole profile (too short to band-pass)"
        if value > PLAUSIBLE_RMS_MAX:
            where = f" ({self.source})" if self.source else ""
            warnings.warn(
                f"rail irregularity{self._quoted()}{where}: rms {value * 1e3:.3g} mm {what}; plausible "
                "rail-surface values are 0 to about 0.5 mm (published short-wave spectra give 0.07-0.24 mm, "
                "weld acceptance tolerances 0.3 mm). Several mm look like a unit slip (millimetres given "
                "where metres are expected: the API takes metres, files take rail_irregularity_mm) or like "
                "track geometry (D1, 3-25 m) given as rail irregularity", RuntimeWarning, stacklevel=3)

    def to_attrs(self, prefix: str = "rail_irregularity_") -> dict:
        """Flat dict of JSON- and NetCDF-able metadata.

        Keys (after ``prefix``): ``name``, ``source``, ``start_m``, ``end_m``,
        ``n_samples``, ``sample_spacing_m`` (median), ``rms_mm`` and
        ``rms_<short>-<long>m_mm`` for the bands of :data:`RMS_BANDS` that the
        profile is long enough for (:meth:`band_rms`).

        Parameters
        ----------
        prefix : str
            Put in front of every key.

        Returns
        -------
        dict
            str -> str, int or float.
        """
        attrs = dict(name=self.name, source=self.source, start_m=self.start, end_m=self.end,
                     n_samples=len(self), sample_spacing_m=self.sample_spacing, rms_mm=self.rms * 1e3)
        for band in RMS_BANDS:
            try:
                value = self.band_rms((band,))[band]
            except ValueError:
                continue
            attrs[f"rms_{band[0]:g}-{band[1]:g}m_mm"] = value * 1e3
        return {prefix + k: v for k, v in attrs.items()}

    # ------------------------------------------------------------------ generators
    @classmethod
    def from_spectrum(cls, start, end, *, spectrum="german", level=None, band=SHORT_WAVE_BAND,
                      spacing: float = DEFAULT_SAMPLE_SPACING, rms: float | None = None, seed=None,
                      name: str = ""):
        r"""Stationary Gaussian realisation of a short-wave spectrum.

        The samples come from :func:`profile_from_psd`: every grid frequency of
        the record with band[0] < lambda <= band[1] gets independent Gaussian
        cosine and sine amplitudes whose variance is the integral of S over its
        cell, so the ensemble variance of the samples is the band integral
        :math:`\int_{2\pi/\lambda_2}^{2\pi/\lambda_1} S(\Omega)\,d\Omega`
        (:func:`psd_band_variance`) and the realisation is mean-free.

        Parameters
        ----------
        start, end : float
            Covered range [m]; cover the whole wheel range of a pass (lead-in
            from -30 m to the section's end + 6 m by default). At least band[1]
            long.
        spectrum : {"german", "sato"} or callable
            ``"german"``: :func:`german_psd` ([Claus]_), **extrapolated** below
            its track-geometry wavelengths (see there); ``"sato"``:
            :func:`sato_psd` ([Sato]_, [Zhai]_); or any one-sided S(Omega)
            [m^2/(rad/m)] accepting an array of Omega [rad/m].
        level : str or float, optional
            ``"german"``: ``"low"`` (default) or ``"high"`` disturbance;
            ``"sato"``: the coefficient A (required, no default, see
            :func:`sato_psd`); a callable takes no level.
        band : (float, float)
            Wavelengths (short, long) [m], default 0.1-3 m; short >= 2 spacing.
        spacing : float
            Sample spacing [m], default 0.01 m: 10 samples on the shortest
            (0.1 m) wave, where the linear interpolant keeps (2 + cos 36°)/3 =
            94 % of a sine's variance (the band rms, dominated by the long
            waves, loses far less), and about the distance a wheel moves in one
            time step (1.1 cm at 100 km/h and 4e-4 s). The step used is
            (end - start) / ceil((end - start) / spacing) <= spacing.
        rms : float, optional
            If given, the samples are rescaled to exactly this rms [m] (the
            spectrum then sets only the shape).
        seed : int, numpy.random.Generator or None
            Random seed; an int gives the same profile on every machine.
        name : str, optional
            Label; default the spectrum and level.

        Returns
        -------
        RailIrregularity
            The realisation, sampled from ``start`` to ``end`` (both included).

        Raises
        ------
        ValueError
            For an unknown spectrum or level, an invalid band, spacing, rms or
            seed, or a range shorter than band[1].

        References
        ----------
        See the module references [Claus]_, [Zhai]_, [Sato]_ and docs/theory.md,
        "Rail irregularity".
        """
        start, end = _range(start, end)
        spacing = check_positive("spacing", spacing, unit="m")
        if isinstance(rms, (int, float, np.floating)) and rms > 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PlausibilityWarning)  # the profile's own rms check warns
                check_plausible("rail_irregularity", "rms", rms)
        psd, label, cite = _short_wave_spectrum(spectrum, level)
        check_band("band", band)
        lam_lo, lam_hi = float(band[0]), float(band[1])
        if end - start < lam_hi:
            raise ValueError(f"start = {start!r} m, end = {end!r} m: the range ({end - start:g} m) must be "
                             f"at least the longest wavelength of the band, band[1] = {lam_hi:g} m")
        x = _grid(start, end, spacing)
        step = (end - start) / (x.size - 1)
        eta = profile_from_psd(x.size, step, psd, rng=seed, band=(lam_lo, lam_hi), target_std=rms)
        seed_text = f"seed {seed}" if seed is None or isinstance(seed, (int, np.integer)) else "seed from a Generator"
        scale = "" if rms is None else f", rescaled to rms {rms * 1e3:g} mm"
        source = (f"{label} spectrum{cite}, band {lam_lo:g}-{lam_hi:g} m, spacing {step:.4g} m, "
                  f"{seed_text}{scale}")
        return cls(x, eta, name=name or label, source=source)

    @classmethod
    def welds(cls, start, end, *, spacing: float, depth: float, length: float, kind: str = "dip",
              first: float | None = None, sample_spacing: float = DEFAULT_SAMPLE_SPACING, name: str = ""):
        r"""Cosine dips (or crowns) at regularly spaced rail welds.

        Around each weld centre :math:`x_w = \text{first} + j\,\text{spacing}`:

        .. math::

            \eta(x) = \mp \frac{d}{2}\left(1 + \cos\frac{2\pi (x - x_w)}{L}\right)
            \quad \text{for } |x - x_w| \le L/2, \qquad \eta = 0 \text{ elsewhere},

        minus for ``kind="dip"``, plus for ``kind="peak"``: a full cosine of
        depth d and length L, zero with zero slope at its ends, centred on the
        weld. Each bump is sampled on its own grid of an even number (>= 8) of
        steps <= ``sample_spacing`` that contains its centre and both ends, so
        the piecewise-linear profile has exactly depth d at x_w, exactly zero
        outside the bump and the weld positions exactly; between samples it
        departs from the cosine by at most :math:`h^2 \pi^2 d / (4 L^2)` (h the
        step; 0.025 % of d for h = 0.01 m, L = 1 m). Its steepest gradient is
        :math:`\pi d / L`.

        Parameters
        ----------
        start, end : float
            Covered range [m].
        spacing : float
            Distance between welds [m], >= length.
        depth : float
            d > 0 [m]: depth of a dip or height of a crown.
        length : float
            L > 0 [m]: length of the bump.
        kind : {"dip", "peak"}
            Weld below (dip) or above (crown, "peak") the rail.
        first : float, optional
            Position of one weld [m]; default start + spacing / 2. Welds are
            placed every ``spacing`` from it in both directions, wherever their
            bump reaches into [start, end].
        sample_spacing : float
            Largest sample step [m], default 0.01 m.
        name : str, optional
            Label; default e.g. "welds (dip 0.2 mm x 1 m, every 120 m)".

        Returns
        -------
        RailIrregularity
            Zero between the welds, covering ``start`` to ``end`` exactly.

        Raises
        ------
        ValueError
            For non-positive or non-finite spacing, depth, length or
            sample_spacing, length > spacing (neighbouring bumps would
            overlap), an unknown kind, or no weld reaching into [start, end].

        Notes
        -----
        Values with sources (checked for railvti where the source was at hand):

        * **Acceptance tolerance**: conventional weld standards accept a
          finished weld with a crown (versine over a straightedge) of 0 to
          +0.3 mm and no dip, i.e. ``kind="peak"``, ``depth <= 0.3e-3``
          (Esveld, "Force-based assessment of weld geometry", TU Delft /
          Esveld Consulting Services, restating the existing standards). A
          commercial rail straightness gauge measures welds over 1.2 m, with,
          in its example, an allowed deviation of 0.2 mm and an emergency value
          of 0.4 mm (GRAW RSG documentation). The formal tables are in EN
          14587-1/-2 (flash-butt) and EN 14730-2 (aluminothermic); their values
          could not be read for railvti.
        * **Gradient**: ProRail (Netherlands) limits the gradient of the weld
          geometry to 3.2 mrad at 40 km/h and 1.0 mrad at 300 km/h, as a proxy
          of the dynamic wheel-rail force (Steenbergen & Esveld 2006,
          doi:10.1243/09544097JRRT38; limits as given on esveld.com). For the
          cosine, pi d / L: d = 0.3 mm over L = 1 m gives 0.94 mrad.
        * **Shape**: Steenbergen & Esveld (2006, doi:10.1243/0954409JRRT87)
          simulate measured welds and find the maximum contact force correlates
          with the weld's gradient, poorly with its peak deviation; the
          cosine is a simplified shape, not a measured one.
        * **Spacing**: DB guideline Ril 820.2120 asks for rails longer than
          100 m on lines above 230 km/h, with plant (flash-butt) welded 60 m
          rails admitted there and 30 m rails up to 200 km/h (thyssenkrupp GfT
          track manual, "Rail lengths"); rolling mills deliver rails of
          100-150 m (Railway Journal, "Nippon Steel produces 150m long rails").
          Welds therefore come every 30-120 m: flash-butt welds inside the
          long rails, aluminothermic (thermite) or mobile flash-butt welds
          between them on site.

        A weld length could not be taken from a source: the tolerance is
        checked within a straightedge of about 1 m (1.2 m for the RSG gauge),
        so L <= 1 m is a consistent choice. Further reading: M. Steenbergen,
        "Quantification of dynamic wheel-rail contact forces at short rail
        irregularities and application to measured rail welds", J Sound Vib
        312 (2008) 606-629; M. Steenbergen, *Wheel-rail interaction at
        short-wave irregularities*, PhD thesis, TU Delft 2008, ISBN
        978-90-8570-302-0.
        """
        start, end = _range(start, end)
        spacing = check_positive("spacing", spacing, unit="m")
        depth = check_positive("depth", depth, unit="m")
        length = check_positive("length", length, unit="m")
        check_plausible("weld_depth", "depth", depth)
        check_plausible("weld_length", "length", length)
        sample_spacing = check_positive("sample_spacing", sample_spacing, unit="m")
        if kind not in ("dip", "peak"):
            raise ValueError(f"kind = {kind!r}: must be 'dip' or 'peak'")
        if length > spacing:
            raise ValueError(f"length = {length!r} m is longer than spacing = {spacing!r} m: the bumps of "
                             "neighbouring welds would overlap")
        first = start + 0.5 * spacing if first is None else check_number("first", first, unit="m")
        j = np.arange(np.ceil((start - 0.5 * length - first) / spacing),
                      np.floor((end + 0.5 * length - first) / spacing) + 1)
        centres = first + spacing * j
        centres = centres[(centres + 0.5 * length > start) & (centres - 0.5 * length < end)]
        if centres.size == 0:
            raise ValueError(f"no weld reaches into {start:g} to {end:g} m (welds every {spacing:g} m from "
                             f"{first:g} m, {length:g} m long); give another first= or a longer range")
        m = max(8, 2 * int(np.ceil(0.5 * length / sample_spacing * (1.0 - 1e-12))))
        u = np.arange(m + 1) / m - 0.5  # exactly 0 at the centre, -0.5 and 0.5 at the ends
        bumps = (centres[:, None] + length * u[None, :]).ravel()
        base = _grid(start, end, sample_spacing)
        tol = 1e-9 * sample_spacing  # closer samples are one (rounding of the positions)
        base = base[np.abs(_offset_to_nearest(base, centres)) > 0.5 * length + tol]
        x = np.unique(np.concatenate((base, bumps[(bumps > start + tol) & (bumps < end - tol)], [start, end])))
        eta = _weld_elevation(x, centres, depth, length, -1.0 if kind == "dip" else 1.0)
        label = (f"welds ({kind} {depth * 1e3:g} mm x {length:g} m, every {spacing:g} m)")
        source = f"{label}, first weld at {first:g} m, cosine shape, sample spacing <= {sample_spacing:g} m"
        return cls(x, eta, name=name or label, source=source)

    # ------------------------------------------------------------------ files
    @classmethod
    def from_file(cls, path, *, name: str | None = None):
        """Read a profile from a table with columns ``position_m``, ``rail_irregularity_mm``.

        Any file type :func:`railvti.read_measurements` reads (CSV in UTF-8,
        Parquet, Excel, ODS; the same table reader), with the same rules: column
        names without regard to case or surrounding blanks, other columns
        ignored, rows counted as in a spreadsheet (the header is row 1).
        ``rail_irregularity_mm`` is the rail-surface elevation in millimetres,
        positive up; it is converted to metres.

        Parameters
        ----------
        path : str or path-like
            The file.
        name : str, optional
            Label; default the file name without its extension.

        Returns
        -------
        RailIrregularity

        Raises
        ------
        railvti.io.MeasurementFileError
            (a ValueError) naming the file, column, row and value: a missing
            file or column (with a hint for a column in another unit such as
            ``rail_irregularity_m``), a missing or non-finite value, a position
            not greater than the previous one, fewer than 2 rows.
        """
        x, eta = read_rail_irregularity(path)
        return cls(x, eta, name=Path(path).stem if name is None else name, source=f"file {path}")

    def to_csv(self, path) -> None:
        """Write ``position_m, rail_irregularity_mm`` as CSV, read back by :meth:`from_file`
        (:func:`railvti.io.write_rail_irregularity`: 17 significant digits, written atomically)."""
        write_rail_irregularity(path, self._x, self._eta)


def _offset_to_nearest(x, centres):
    """Signed distance x - c of every x to its nearest centre c (centres sorted)."""
    if centres.size == 1:
        return x - centres[0]
    i = np.clip(np.searchsorted(centres, x), 1, centres.size - 1)
    left, right = x - centres[i - 1], x - centres[i]
    return np.where(np.abs(left) <= np.abs(right), left, right)


def _weld_elevation(x, centres, depth, length, sign):
    d = _offset_to_nearest(x, centres)
    inside = np.abs(d) <= 0.5 * length
    return np.where(inside, sign * 0.5 * depth * (1.0 + np.cos(2.0 * np.pi * d / length)), 0.0)


def _short_wave_spectrum(spectrum, level):
    """(psd, label, citation) of a from_spectrum choice."""
    if callable(spectrum):
        if level is not None:
            raise ValueError(f"level = {level!r}: a callable spectrum takes no level (scale it yourself)")
        return spectrum, getattr(spectrum, "__name__", "user"), ""
    if spectrum == "german":
        level = "low" if level is None else level
        if level not in GERMAN_PARAMETERS:
            raise ValueError(f"level = {level!r}: the German spectrum has levels 'low' and 'high'")
        return (lambda w: german_psd(w, level)), f"german-{level}", \
            " (Claus & Schiehlen 1998, extrapolated below its track-geometry wavelengths)"
    if spectrum == "sato":
        if level is None or isinstance(level, str):
            raise ValueError(f"level = {level!r}: the Sato spectrum needs its coefficient A as level "
                             "[m^2 (rad/m)^2]; railvti has no default (see sato_psd)")
        a = check_positive("level", level, unit="m^2 (rad/m)^2")
        return (lambda w: sato_psd(w, a)), f"sato-A{a:g}", " (Sato 1977, coefficient given by the user)"
    raise ValueError(f"spectrum = {spectrum!r}: must be 'german', 'sato' or a callable S(omega)")


def section_rail_irregularity(measured, span: float = 0.0, *, file=None, spectrum: dict | None = None, welds=(),
                              sample_spacing: float = DEFAULT_SAMPLE_SPACING, vehicle: str | None = None):
    """The rail irregularity of a measured section, in its track's coordinates (0 = first sleeper).

    The sum of a measured profile (``file``) or a spectrum realisation (``spectrum``) and weld
    families (``welds``), covering the wheel range of a pass of vehicles up to ``span`` from
    their first to their last axle (:func:`railvti.integrator.wheel_range`: 30 m + span before
    the first sleeper to 6 m + span after the last).

    Parameters
    ----------
    measured : railvti.io.MeasuredSection
        The section; a file's positions are in the chainage of its measurement file.
    span : float
        Longest first-to-last axle distance of the vehicles [m].
    file : path, optional
        A measured profile (:meth:`RailIrregularity.from_file`), which must cover the range.
    spectrum : dict, optional
        The keywords of :meth:`RailIrregularity.from_spectrum` but the range and ``spacing``.
    welds : sequence of dict
        The keywords of :meth:`RailIrregularity.welds` but the range and ``sample_spacing``;
        ``first`` in the chainage of the measurement file.
    sample_spacing : float
        Sample spacing of the generated parts [m].
    vehicle : str, optional
        The name of the vehicle of ``span``, for messages.

    Returns
    -------
    RailIrregularity
        Judged once for plausibility (a RuntimeWarning), as a whole.

    Raises
    ------
    ValueError
        A file that does not cover the range (naming the range it needs);
        :class:`railvti.io.MeasurementFileError` for a bad file.

    References
    ----------
    .. [1] docs/theory.md "Rail irregularity".
    """
    import functools
    import operator

    from .integrator import LEAD_IN_CLEAR, wheel_range

    x0 = float(measured.positions[0])
    last = x0 + (measured.n_sleepers - 1) * measured.spacing
    before, after = wheel_range(0.0, span)  # relative to the first and the last sleeper
    start, end = x0 + before, last + after
    parts = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # judged once, on the sum below
        if file is not None:
            irr = RailIrregularity.from_file(file)
            if span:
                runs = (f"{vehicle or 'the longest vehicle'} is {span:g} m long from its first to its last axle; "
                        f"its pass runs from {x0 - start:g} m before the first sleeper (the lead-in of "
                        f"{LEAD_IN_CLEAR:g} m plus its length) to {end - last:g} m after the last")
            else:
                runs = f"a pass runs from {x0 - start:g} m before its first sleeper to {end - last:g} m after its last"
            irr.check_covers(start, end, what=f"section {measured.name!r} (position_m {x0:g} to {last:g} m; {runs})")
            parts.append(irr)
        elif spectrum is not None:
            parts.append(RailIrregularity.from_spectrum(start, end, spacing=sample_spacing, **spectrum))
        for w in welds:
            parts.append(RailIrregularity.welds(start, end, sample_spacing=sample_spacing, **w))
        total = functools.reduce(operator.add, parts)
    shift = f", shifted by {-x0:g} m to the first sleeper" if x0 else ""
    return RailIrregularity(total.position - x0 if x0 else total.position, total.elevation,
                            name=f"{measured.name}: rail irregularity", source=total.source + shift)
