"""The paper's study on the bundled example data: Table 3 and 4 shifts and orderings."""
import numpy as np
import pytest

from railvti.studies import paper_study
from railvti.tables import variant_rows


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The paper's study on the bundled data with s given (4.2e-9, what the calibration finds on
    them) and a 30-day horizon: the tables compare first passes, which neither changes; the
    calibration and the whole horizon are the next fixture's and the CLI tests' business."""
    out = tmp_path_factory.mktemp("study")
    return paper_study(out, figures=True, s=4.2e-9, days=30.0), out


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """The calibrated study with the per-sleeper map of s, on the first 400 sleepers (240 m) of
    each bundled section over all its runs: the built-in study (the paper's, as paper_study runs
    it) with s calibrated, without the rail and vehicle variants, which the test does not look at
    (the study fixture's tables check them) and which were 4 of the 6 whole-horizon runs per
    section."""
    from railvti.config import builtin_config
    from railvti.io import MeasuredSection
    from railvti.runner import run_study
    from railvti.studies import load_sections
    n = 400
    secs = [MeasuredSection(s.name, s.positions[:n], s.deflection[:n], s.days, s.geometry[:, :n], s.metadata)
            for s in load_sections()]
    out = tmp_path_factory.mktemp("calibrated")
    changes = {"settlement": {"s": "calibrate"}, "variants": {"rails": [], "vehicles": []},
               "output": {"folder": str(out), "figures": False, "report": False}}
    return run_study(builtin_config(changes=changes, sections=secs)), out


def _rows(result, kind, section):
    return {r["variant"]: r for r in variant_rows(result, kind) if r["section"] == section}


@pytest.mark.slow
@pytest.mark.parametrize("section,b_shift", [("usp", -8.0), ("no_usp", -7.0)])
def test_table3_rail_shifts(study, section, b_shift):
    rows = _rows(study[0], "rail", section)
    assert rows["rail A"]["peak_force_change_percent"] == pytest.approx(11.0, abs=2.0)
    assert rows["rail B"]["peak_force_change_percent"] == pytest.approx(b_shift, abs=2.0)
    # first-pass settlement rate: softer rail, larger mean rate
    rates = [rows[v]["settlement_rate_mean_mm_per_Mpass"] for v in ("rail A", "UIC60", "rail B")]
    assert rates[0] > rates[1] > rates[2]


@pytest.mark.slow
@pytest.mark.parametrize("section", ["usp", "no_usp"])
def test_table4_vehicle_mean_force_unchanged(study, section):
    rows = _rows(study[0], "vehicle", section)
    for v in ("vehicle A", "vehicle B"):
        assert abs(rows[v]["peak_force_change_percent"]) < 1.5


@pytest.mark.slow
@pytest.mark.parametrize("section", ["usp", "no_usp"])
def test_table4_contact_force_grows_with_unsprung_mass(study, section):
    # with the rail irregularity of the example data the wheel-on-track resonance is excited, so
    # the wheel mass matters on both sections (the paper's Table 4)
    rows = _rows(study[0], "vehicle", section)
    s = [rows[v]["contact_force_std_kN"] for v in ("vehicle A", "locomotive", "vehicle B")]
    assert s[0] < s[1] < s[2]


@pytest.mark.slow
def test_paper_comparison_puts_the_papers_tables_next_to_the_studys(study):
    from railvti.tables import PAPER_TABLES, ordering_rows, paper_comparison_rows
    res, out = study
    rows = paper_comparison_rows(res)
    assert [(r["section"], r["case"]) for r in rows] == [
        (s, c) for s in ("usp", "no_usp") for c in ("rail A", "UIC60", "rail B", "vehicle A", "vehicle B")]
    for r in rows:
        kind = "rail" if r["case"].startswith("rail") or r["case"] == "UIC60" else "vehicle"
        mine = _rows(res, kind, r["section"])[r["case"]]
        assert r["contact_force_std_kN"] == mine["contact_force_std_kN"]
        assert r["peak_force_mean_kN"] == mine["peak_force_mean_kN"]
        assert r["peak_force_std_kN"] == mine["peak_force_std_kN"]
        assert r["settlement_rate_std_mm_per_Mpass"] == mine["settlement_rate_std_mm_per_Mpass"]
        assert r["peak_force_mean_change_percent"] == pytest.approx(mine["peak_force_change_percent"], rel=1e-12)
        paper = PAPER_TABLES[r["section"]]
        assert (r["paper_contact_force_std_kN"], r["paper_peak_force_mean_kN"], r["paper_peak_force_std_kN"]) == \
            paper[r["case"]]
        assert r["paper_contact_force_std_change_percent"] == pytest.approx(
            100 * (paper[r["case"]][0] / paper["UIC60"][0] - 1))
    orderings = {o["ordering"]: o for o in ordering_rows(res)}
    o = orderings["sigma of the contact force grows with the wheel (unsprung) mass"]
    assert o["paper"] == "yes" and o["holds_usp"] == o["holds_no_usp"] == "yes"
    assert orderings["mean peak sleeper force: with USP below without"]["holds_across_sections"] == "yes"
    names = {p.name for p in out.iterdir()}
    assert {"paper_comparison.csv", "paper_comparison.md", "orderings.csv", "rail_irregularity.csv",
            "rail_irregularity.png"} <= names


@pytest.mark.slow
def test_usp_lowers_forces_and_settlement_rates(study):
    usp = _rows(study[0], "rail", "usp")["UIC60"]
    no = _rows(study[0], "rail", "no_usp")["UIC60"]
    assert usp["peak_force_mean_kN"] < no["peak_force_mean_kN"]
    assert usp["settlement_rate_mean_mm_per_Mpass"] < no["settlement_rate_mean_mm_per_Mpass"]
    assert usp["settlement_rate_std_mm_per_Mpass"] < no["settlement_rate_std_mm_per_Mpass"]


@pytest.mark.slow
def test_every_table_and_figure_is_written(study):
    res, out = study
    names = {p.name for p in out.iterdir()}
    for stem in ("table3_rail", "table4_vehicle", "quality_evolution", "initialisation"):
        assert {stem + ".csv", stem + ".md"} <= names
    for fig in ("fig01_06_initialisation", "fig02_quality", "fig07_forces", "fig08_geometry",
                "fig09_rail_forces", "fig10_top_rails", "fig10_bottom_vehicles", "fig11_vehicle_forces"):
        assert fig + ".png" in names
        assert (out / f"{fig}.png").stat().st_size > 10_000
    assert not any(n.endswith(".part") or ".part." in n for n in names)
    assert np.isfinite(res.predictions["usp"].sigma).all()
    assert {"quality_evolution.md", "report.html", "summary.json"} <= names


@pytest.mark.slow
def test_calibrated_study_finds_the_generators_s_and_predicts_with_its_map(calibrated):
    res, out = calibrated
    cal = res.calibration
    # the generator's mean settlement parameter is 4e-9 (its per-sleeper values scatter about
    # it): the estimate must hold it within three of its own (jackknife) standard deviations
    assert not cal["ill_posed"]
    assert abs(res.s - 4e-9) < 3 * cal["s_std"] and cal["s_std"] < 0.25 * res.s
    # the prediction with the calibrated per-sleeper map of s is a variant like the others
    names = {p.name for p in out.iterdir()}
    assert ("usp", "s_map") in res.results and "history_usp__s_map.nc" in names
    assert np.isfinite(res.results[("no_usp", "s_map")].history.sigma).all()
