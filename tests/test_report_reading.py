"""The report as a track engineer reads it (issue 24), rendered in headless Chromium at 1000 px
and 1400 px on three studies -- the built-in study (the bundled sections, shortened), a traffic
mix and a maintenance forecast -- plus a synthetic study whose measured runs are the model's own
prediction (the trends agree):

* no table is wider than the page (nor the page wider than the window);
* every figure is loaded;
* no optimiser or library message is in the page;
* no axis of any figure uses offset notation (checked on the matplotlib Axes: the formatters and
  the drawn offset text), and a nearly constant field is not drawn in offset notation;
* Figure 2's commentary is there where the model's trend differs from the measured one (the
  built-in study) and not where they agree, in the report and in ``summary.json``;
* the config of ``railvti init-config`` runs a forecast and its report shows it.

Each study is computed once per module and kept small (150-300 sleepers, short day spans). The page
checked is the report the study writes, and the figures it draws are kept for the Axes checks
(``write_report`` on a result without PNG files draws the same set, ``available_figures``: a second
report written that way is the same page, and rendering both cost twice the Chromium and matplotlib
time).
"""
from __future__ import annotations

import dataclasses
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest

import railvti as rv
from railvti import plotting
from railvti.config import builtin_config, write_example
from railvti.io import MeasuredSection, write_measurements
from railvti.irregularity import german_psd, profile_from_psd
from railvti.report import REPORT_NAME, fit_words
from railvti.runner import run_study
from railvti.studies import load_sections
from railvti.trends import quality_trends

from test_report import _run_chromium, needs_chromium

#: the optimiser and library messages that must never reach the report (scipy.optimize's
#: least_squares, minimize/L-BFGS-B, curve_fit and friends)
OPTIMISER_MESSAGES = ("gtol", "xtol", "ftol", "termination condition", "CONVERGENCE:", "ABNORMAL_TERMINATION",
                      "Optimization terminated", "Desired error not necessarily achieved", "NORM_OF_PROJECTED",
                      "REL_REDUCTION_OF_F", "function evaluations is exceeded", "TOTAL NO. of")

S = 4.156e-9  # the built-in study's calibrated s [mm per pass per kN^1.6] (railvti run)


def _cut(sec, n, runs=None):
    """The first ``n`` sleepers (and the runs ``runs``) of a bundled section."""
    runs = slice(None) if runs is None else list(runs)
    return MeasuredSection(sec.name, sec.positions[:n], sec.deflection[:n], np.asarray(sec.days)[runs],
                           sec.geometry[runs, :n], dict(sec.metadata))


class _Figures:
    """Every matplotlib figure that railvti.plotting saves while a report is written."""

    def __init__(self):
        self.figs = []
        self._save = plotting._save

    def __call__(self, fig, path):
        self.figs.append(fig)
        return self._save(fig, path)


def _study(folder, cfg):
    """Run a study, keeping every figure it draws (the report's figures: write_report draws the
    same ``available_figures`` when a result has no PNG files)."""
    grab = _Figures()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plotting, "_save", grab)
        res = run_study(cfg, output=folder)
    assert res.errors == []
    return dict(result=res, folder=folder, report=folder / REPORT_NAME, figs=grab.figs,
                summary=json.loads((folder / "summary.json").read_text()))


@pytest.fixture(scope="module")
def builtin(tmp_path_factory):
    # the built-in study (its config, variants and bundled data) on the first 300 sleepers, with
    # s = the calibrated value of the full study (300 sleepers are too few sub-sections to
    # calibrate on)
    sections = [_cut(s, 300) for s in load_sections()]
    cfg = builtin_config(sections=sections, changes={"settlement": {"s": S}})
    return _study(tmp_path_factory.mktemp("builtin"), cfg)


@pytest.fixture(scope="module")
def traffic(tmp_path_factory):
    sections = [_cut(s, 150, runs=(0, 2, 4)) for s in load_sections()]
    mix = [{"name": "passenger", "vehicle": "vehicle_a", "speed_kmh": 120.0, "trains_per_day": 800.0},
           {"name": "freight", "vehicle": "vehicle_b", "speed_kmh": 80.0, "trains_per_day": 400.0}]
    cfg = builtin_config(sections=sections, changes={"settlement": {"s": S}, "traffic": mix,
                                                     "variants": {"rails": []}})
    return _study(tmp_path_factory.mktemp("traffic"), cfg)


@pytest.fixture(scope="module")
def forecast(tmp_path_factory):
    # the built-in study's forecast (railvti run --forecast-years), over 2 years
    sections = [_cut(s, 150, runs=(0, 2, 4)) for s in load_sections()]
    # (sub-sections of 30 m: a forecast judges sub-sections, and these sections are 90 m long)
    cfg = builtin_config(sections=sections, changes={"settlement": {"s": S}, "forecast": {"years": 2.0},
                                                     "run": {"subsection_length_m": 30.0},
                                                     "variants": {"rails": [], "vehicles": []}})
    assert cfg.forecast is not None and cfg.maintenance is not None
    return _study(tmp_path_factory.mktemp("forecast"), cfg)


N_AGREE, DAYS_AGREE = 150, (0.0, 30.0, 60.0, 90.0)


@pytest.fixture(scope="module")
def agree(tmp_path_factory):
    """A synthetic study whose measured runs are the model's own prediction: the track of a first
    run (uniform support stiffness: a constant field) gives the "measurements" of the second."""
    rng = np.random.default_rng(3)
    h = profile_from_psd(N_AGREE, 0.6, lambda o: german_psd(o, "high"), rng, target_std=0.8e-3)
    truth = rv.Track(stiffness=np.full(N_AGREE, 60e6), height=h)
    z0 = rv.loaded_geometry(truth)
    first = MeasuredSection("agree", np.arange(N_AGREE) * 0.6, rv.static_deflection(truth), np.array(DAYS_AGREE),
                            np.tile(z0 - z0.mean(), (len(DAYS_AGREE), 1)))
    changes = {"settlement": {"s": 4e-8}, "variants": {"rails": [], "vehicles": []},
               "measurement": {"smoothing_m": False}}
    base = tmp_path_factory.mktemp("agree")
    # the first run only makes the "measurements": no figures, no report
    r1 = run_study(builtin_config(sections=[first], changes={**changes, "output": {"figures": False, "report": False}}),
                   output=base / "model")
    z = r1["agree"].history.loaded_geometry.sel(day=list(DAYS_AGREE)).values
    measured = dataclasses.replace(first, geometry=z)
    return _study(base / "study", builtin_config(sections=[measured], changes=changes))


STUDIES = ("builtin", "traffic", "forecast")


class _Text(HTMLParser):
    """The visible text of a page (no attribute values, no style sheet)."""

    def __init__(self):
        super().__init__()
        self.parts, self._skip = [], 0

    def handle_starttag(self, tag, attrs):
        self._skip += tag in ("style", "script")

    def handle_endtag(self, tag):
        self._skip -= tag in ("style", "script")

    def handle_data(self, data):
        if not self._skip:
            self.parts.append(data)


def _visible_text(html):
    p = _Text()
    p.feed(html)
    return " ".join(p.parts)


_PROBE = """<script>
window.addEventListener("load", function () {
  var im = document.images, ok = 0, wide = [];
  for (var i = 0; i < im.length; i++) { if (im[i].complete && im[i].naturalWidth > 0) ok++; }
  var W = document.documentElement.clientWidth, t = document.querySelectorAll("table");
  for (var j = 0; j < t.length; j++) {
    var r = t[j].getBoundingClientRect();
    if (r.right > W + 0.5 || t[j].scrollWidth > t[j].parentElement.clientWidth + 0.5)
      wide.push((t[j].closest("section") || {}).id + ": " + Math.round(r.width) + " px");
  }
  var pre = document.createElement("pre"); pre.id = "railvti-probe";
  pre.textContent = JSON.stringify({ok: ok, images: im.length, tables: t.length, wide: wide,
                                    page: document.documentElement.scrollWidth, window: W});
  document.body.appendChild(pre);
});
</script>"""


def _render(tmp_path, report, width):
    probe = tmp_path / f"probe{width}.html"
    probe.write_text(report.read_text(encoding="utf-8").replace("</body>", _PROBE + "</body>"), encoding="utf-8")
    out = _run_chromium(tmp_path, f"--window-size={width},900", "--virtual-time-budget=10000", "--dump-dom",
                        probe.as_uri())
    m = re.search(r'<pre id="railvti-probe">(.*?)</pre>', out.stdout, re.S)
    assert m, f"probe did not run (exit {out.returncode}); stderr tail:\n{out.stderr[-2000:]}"
    return json.loads(m.group(1).replace("&quot;", '"'))


# --------------------------------------------------------------------------- browser
@needs_chromium
@pytest.mark.parametrize("width", [1000, 1400])
@pytest.mark.parametrize("name", STUDIES)
def test_tables_fit_and_figures_load_in_chromium(request, name, width, tmp_path):
    study = request.getfixturevalue(name)
    got = _render(tmp_path, study["report"], width)
    assert got["tables"] > 5
    assert got["wide"] == [], f"{name} at {width} px: tables wider than the page: {got['wide']}"
    assert got["page"] <= got["window"], f"{name} at {width} px: the page scrolls sideways ({got})"
    assert got["images"] >= 4 and got["ok"] == got["images"], got


# --------------------------------------------------------------------------- words
@pytest.mark.parametrize("name", STUDIES)
def test_no_optimiser_messages_and_rmse_in_words(request, name):
    study = request.getfixturevalue(name)
    html = study["report"].read_text(encoding="utf-8")
    text = _visible_text(html)
    for msg in OPTIMISER_MESSAGES:
        assert msg.lower() not in text.lower(), msg
    assert "the fit converged" in text
    assert "Winkler" not in text and "mean-free" not in text
    # the back-check of the deflection is exact to rounding: no 2e-15 mm
    assert "exact (&lt; 0.001 mm)" in html or "exact (< 0.001 mm)" in text
    assert not re.search(r"\d\.\d+e-1[3-9]", text)  # no rounding noise shown as a number


def test_scipy_messages_are_translated():
    from scipy.optimize._lsq.least_squares import TERMINATION_MESSAGES as LSQ
    for status, msg in LSQ.items():
        words = fit_words(msg, 7)
        if status == 0:  # max_nfev reached
            assert words == "the fit stopped after 7 steps without converging"
        elif status > 0:
            assert words == "the fit converged (7 steps)", msg
    assert fit_words("CONVERGENCE: REL_REDUCTION_OF_F_<=_FACTR*EPSMCH", 3) == "the fit converged (3 steps)"
    assert fit_words("tensionless supports matched by least squares to 0.3 um", 4) == "the fit converged (4 steps)"
    assert fit_words("`gtol` termination condition is satisfied.; heights did not converge", 9) == \
        "the fit stopped after 9 steps without converging"


# --------------------------------------------------------------------------- figures
@pytest.mark.parametrize("name", (*STUDIES, "agree"))
def test_no_axis_in_offset_notation(request, name):
    from matplotlib.ticker import ScalarFormatter
    study = request.getfixturevalue(name)
    assert len(study["figs"]) >= 4
    for fig in study["figs"]:
        fig.canvas.draw()
        for ax in fig.axes:
            for axis in (ax.xaxis, ax.yaxis):
                fmt = axis.get_major_formatter()
                if isinstance(fmt, ScalarFormatter):
                    assert not fmt.get_useOffset(), (fig.axes[0].get_title(), ax.get_ylabel())
                assert axis.get_offset_text().get_text() == "", (ax.get_title(), ax.get_ylabel(),
                                                                axis.get_offset_text().get_text())


def test_a_nearly_constant_field_is_drawn_without_offset():
    # the check above can fail: matplotlib alone writes such a field in offset notation
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    y = 25.46819724 + 1e-12 * np.arange(10)
    fig, ax = plt.subplots()
    ax.plot(y)
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() != ""
    plotting._plain_axes(ax)
    fig.canvas.draw()
    assert ax.yaxis.get_offset_text().get_text() == ""
    lo, hi = ax.get_ylim()
    assert lo < 25.46819724 < hi and hi - lo == pytest.approx(0.1 * 25.46819724)
    plt.close(fig)


def test_long_traces_are_an_envelope_and_a_zoom(builtin):
    fig = next(f for f in builtin["figs"] if "contact force along the section" in f.axes[0].get_title())
    full = fig.axes[0]
    zoom = next(a for a in fig.axes if a.get_title().startswith("zoom:"))
    assert np.ptp(full.get_xlim()) > 150
    assert np.ptp(zoom.get_xlim()) == pytest.approx(plotting.ZOOM_LENGTH)
    assert len(full.collections) >= 1  # the min-max band
    # the variants: statistics per variant (one box and one bar each), no overlaid traces
    rails = next(f for f in builtin["figs"] if "rails: peak sleeper forces" in f.axes[0].get_title())
    assert [t.get_text() for t in rails.axes[0].get_xticklabels()] == ["rail A", "UIC60", "rail B"]
    bars = [a for a in rails.axes if "standard deviation of the contact force" in a.get_title()]
    assert len(bars) == 2 and all(len(a.patches) == 3 for a in bars)


# --------------------------------------------------------------------------- figure 2 in words
def test_figure_2_commentary_where_the_trends_differ(builtin):
    html = builtin["report"].read_text(encoding="utf-8")
    assert 'id="trend-note"' in html and "docs/levelling.md" in html
    note = _visible_text(html[html.index('id="trend-note"'):html.index("</div>", html.index('id="trend-note"'))])
    assert "Measured σ rises" in note and "levels the track out" in note
    trends = builtin["summary"]["quality_trends"]
    sigma = [t for t in trends if t["index"] == "sigma"]
    assert {t["section"] for t in sigma} == {"usp", "no_usp"}
    assert any(t["differs"] for t in sigma)
    for t in trends:
        assert (t["text"] != "") == t["differs"]
        if t["differs"]:
            # an independent check of the claim: the measured and the model line over the same days
            r = builtin["result"][t["section"]]
            from railvti.tables import measured_quality
            meas = measured_quality(r.measured, builtin["result"].config.run.subsection_length)
            d = np.array(list(meas))
            mv = np.array([m[t["index"]] for m in meas.values()])
            pv = np.interp(d, r.history.day.values, r.history[t["index"]].values)
            bm, bp = np.polyfit(d, mv, 1)[0], np.polyfit(d, pv, 1)[0]
            assert t["measured_change_mm"] == pytest.approx(bm * np.ptp(d) * 1e3, rel=1e-9)
            assert t["model_change_mm"] == pytest.approx(bp * np.ptp(d) * 1e3, rel=1e-9, abs=1e-12)
            assert abs(bm - bp) * np.ptp(d) * 1e3 > t["allowed_mm"] or np.sign(bm) != np.sign(bp)


def test_no_figure_2_commentary_where_the_trends_agree(agree):
    trends = agree["summary"]["quality_trends"]
    assert [t["index"] for t in trends] == ["sigma", "peak_to_peak"]
    # the model does change the track over the 90 days, so agreeing is not trivially "both flat"
    assert abs(trends[0]["model_change_mm"]) > 1e-3
    for t in trends:
        assert not t["differs"] and t["text"] == ""
        assert t["measured_change_mm"] == pytest.approx(t["model_change_mm"], abs=1e-3)
    html = agree["report"].read_text(encoding="utf-8")
    assert 'id="trend-note"' not in html
    assert not any(t["differs"] for t in quality_trends(agree["result"]))


# --------------------------------------------------------------------------- the planning feature
def test_forecast_section_in_the_report(forecast):
    html = forecast["report"].read_text(encoding="utf-8")
    assert '<section id="forecast"><h2>Maintenance forecast</h2>' in html and "Intervention plan" in html
    for alt in ("forecast: quality state along the line over the years",
                "forecast: D1 quality over the years with the limits and the tampings"):
        assert f'alt="{alt}"' in html


def test_a_study_without_forecast_says_how_to_get_one(builtin):
    html = builtin["report"].read_text(encoding="utf-8")
    assert "railvti run --forecast-years 10" in _visible_text(html)


def test_the_init_config_example_runs_a_forecast(tmp_path):
    from railvti.cli import main
    write_example(tmp_path / "study.toml")
    # the example, small: its own data on the first 150 sleepers and 3 runs, no variants, 1 year
    for sec in load_sections():
        write_measurements(_cut(sec, 150, runs=(0, 2, 4)), tmp_path / f"example_{sec.name}.csv")
    text = (tmp_path / "study.toml").read_text()
    for old, new in (("years = 10 ", "years = 1 "), ('rails = ["rail_a", "UIC60", "rail_b"]', "rails = []"),
                     ('vehicles = ["vehicle_a", "locomotive", "vehicle_b"]', "vehicles = []"),
                     ('s = "calibrate"', f"s = {S}"), ("subsection_length_m = 200.0", "subsection_length_m = 30.0")):
        assert old in text, old
        text = text.replace(old, new)
    (tmp_path / "study.toml").write_text(text)
    assert main(["run", str(tmp_path / "study.toml"), "-q", "-o", str(tmp_path / "out")]) == 0
    html = (tmp_path / "out" / REPORT_NAME).read_text(encoding="utf-8")
    assert '<section id="forecast"><h2>Maintenance forecast</h2>' in html and "Intervention plan" in html
    assert (tmp_path / "out" / "intervention_plan.csv").is_file()
