"""[track] model = "two-layer" in a study config: parsing, defaults, errors, the TOML round trip,
and the study's track (railvti.runner.build_track) on a small two-layer section."""
from __future__ import annotations

import numpy as np
import pytest

import railvti as rv
from railvti.config import ConfigError, loads
from railvti.io import MeasuredSection, read_measurements
from railvti.runner import StudyError, build_track
from railvti.sleeper import TwoLayer

SECTION = """\
[traffic]
mgt_per_day = 0.07
[[section]]
name = "a"
file = "a.csv"
"""


def _cfg(track: str, tmp_path, measured=None):
    n = 60
    if measured is None:
        truth = rv.Track(stiffness=np.full(n, 90e6), height=0.2e-3 * np.sin(np.arange(n) / 7.0),
                         supports="tensionless", two_layer=TwoLayer.railfe_b70())
        w = rv.static_deflection(truth)
        z = rv.loaded_geometry(truth)
        measured = MeasuredSection(name="a", positions=np.arange(n) * 0.6, deflection=w,
                                   geometry=(z - z.mean())[None, :], days=np.array([0.0]))
    rv.write_measurements(measured, tmp_path / "a.csv")
    return loads(SECTION + "[track]\n" + track, base_dir=tmp_path)


def test_two_layer_block_parsed_with_units(tmp_path):
    cfg = _cfg('model = "two-layer"\nsupports = "tensionless"\npad_stiffness_MN_per_m = 65.0\n'
               'pad_damping_kNs_per_m = 75.0\nsleeper_mass_kg = 125.5\n'
               '[track.usp]\nbedding_modulus_N_per_mm3 = 0.1\nbearing_area_m2 = 0.285\n', tmp_path)
    tl = cfg.two_layer
    assert (tl.pad_stiffness, tl.pad_damping, tl.sleeper_mass) == (65e6, 75e3, 125.5)
    assert cfg.usp_stiffness == pytest.approx(28.5e6)
    assert cfg.values["track"]["model"] == "two-layer"
    again = loads(cfg.to_toml(), base_dir=tmp_path)  # every default written back reads the same
    assert again.two_layer == cfg.two_layer and again.usp_stiffness == cfg.usp_stiffness


def test_defaults_are_railfe_b70_and_single_layer_unchanged(tmp_path):
    cfg = _cfg('model = "two-layer"\n', tmp_path)
    assert cfg.two_layer == TwoLayer.railfe_b70() and cfg.usp_stiffness is None
    plain = _cfg('supports = "linear"\n', tmp_path)
    assert plain.two_layer is None and "model" not in plain.values["track"]


@pytest.mark.parametrize("track, field", [
    ('model = "two-layers"\n', "track.model"),
    ('pad_stiffness_MN_per_m = 200.0\n', "track.pad_stiffness_MN_per_m"),  # without the model
    ('model = "two-layer"\npad_stiffness_MN_per_m = 2e8\n', "track.pad_stiffness_MN_per_m"),  # N/m slip
    ('model = "two-layer"\nsleeper_mass_kg = -1\n', "track.sleeper_mass_kg"),
    ('model = "two-layer"\n[track.usp]\nbedding_modulus_N_per_mm3 = 100.0\nbearing_area_m2 = 0.3\n',
     "track.usp.bedding_modulus_N_per_mm3"),
    ('model = "two-layer"\n[track.usp]\nbedding_modulus_N_per_mm3 = 0.1\n', "track.usp.bearing_area_m2"),
])
def test_errors_name_the_field(track, field, tmp_path):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        _cfg(track, tmp_path)


def test_study_track_is_two_layer_and_usp_checked(tmp_path):
    cfg = _cfg('model = "two-layer"\nsupports = "tensionless"\n', tmp_path)
    measured = read_measurements(tmp_path / "a.csv", "a")
    variant = cfg.all_variants()[0]
    track, rep = build_track(cfg, measured, variant)
    assert track.two_layer == TwoLayer.railfe_b70() and track.tensionless
    assert rep.geometry_rmse < 1e-6
    stiff_usp = _cfg('model = "two-layer"\n[track.usp]\nbedding_modulus_N_per_mm3 = 0.1\nbearing_area_m2 = 0.5\n',
                     tmp_path)
    with pytest.raises(StudyError, match="track.usp"):  # 50 MN/m of USP under a 90 MN/m layer
        build_track(stiff_usp, measured, variant)


def test_small_study_runs_two_layer_and_reads_it_back(tmp_path):
    """A study with [track] model = "two-layer" runs, stores the pad and sleeper with its results,
    and a rerun reads the two-layer track back from the file (a resumed study keeps its model)."""
    from railvti.runner import run_study
    cfg = _cfg('model = "two-layer"\nsupports = "tensionless"\n[run]\ndt_s = 2e-4\ndays = 20\n'
               '[settlement]\ns = 4e-9\n[output]\nfolder = "out"\nfigures = true\nreport = true\n', tmp_path)
    res = run_study(cfg, resume=False)
    r = res["a"]
    assert r.track.two_layer == TwoLayer.railfe_b70() and r.first_pass.info["kernel"] == "two-layer"
    assert r.first_pass.peak_pad_force is not None
    # the report maps the gaps under the sleepers
    assert (tmp_path / "out" / "fig_hanging_sleepers.png").stat().st_size > 5_000
    assert "gaps under the sleepers" in (tmp_path / "out" / "report.html").read_text()
    again = run_study(cfg)
    assert again["a"].from_file and again["a"].track.two_layer == TwoLayer.railfe_b70()
