"""End to end: the demo chain on the bundled tiny sample, with assertions on each hand-off.

phantom segments → stitch → preprocess → centreline → track → migration → model → yarn tension
(restricted and free) → report. Runs in well under a minute.
"""

import json

import numpy as np
import pytest

from ct2fibre._cli import main
from ct2fibre._cli.demo import sample_dir


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert (sample_dir() / "fibres_true.csv").is_file(), "the bundled sample_data/ is missing"
    rc = main(["demo", "--out", str(out), "--quick"])
    assert rc == 0
    return out, json.loads((out / "demo_summary.json").read_text())


def test_stitch_hand_off(demo):
    _, s = demo
    st = s["stages"]["stitch"]
    assert st["junctions"] == st["segments"] - 1 >= 1
    assert st["overlaps_exact"] is True
    assert st["max_shift_error_px"] <= 0.25


def test_centreline_hand_off(demo):
    _, s = demo
    c = s["stages"]["centreline"]
    assert c["slices_compared"] > 50
    # The per-slice centre of mass of fibre area is compared with the truth centre of mass of the
    # fibres; with ~17 fibres in a section that centroid lies ~2 voxels from the design axis itself.
    assert c["centroid_rms_error_voxel"] < 1.0
    assert c["centre_rms_error_voxel"] < 3.0


def test_tracked_fibres_match_truth(demo):
    _, s = demo
    t = s["stages"]["track"]
    assert t["recall"] >= 0.95
    assert t["precision"] >= 0.95
    assert t["rms_um"] <= 0.5
    assert t["fibres_tracked"] >= 0.9 * t["fibres_true"]


def test_model_hand_off(demo):
    out, s = demo
    m = s["stages"]["model"]
    from ct2fibre.io import read_fibres_csv

    fibres = read_fibres_csv(out / "fibres.csv")
    length_um = sum(float(np.linalg.norm(np.diff(f.points_um, axis=0), axis=1).sum()) for f in fibres)
    # 15 μm elements: the element count follows the tracked length (rounding per fibre).
    assert m["fibres"] == len(fibres)
    assert abs(m["elements"] - length_um / 15.0) <= len(fibres) + 0.05 * length_um / 15.0
    assert m["bottom_nodes"] > 0 and m["top_nodes"] > 0


@pytest.mark.parametrize("rotation", ["restricted", "free"])
def test_force_rises_with_strain(demo, rotation):
    out, s = demo
    r = s["stages"][f"yarn-tension-{rotation}"]
    assert r["final_strain"] == pytest.approx(0.02, rel=0.05)
    assert r["final_force_N"] > 0
    assert r["force_rises_with_strain"]
    assert (out / f"results_{rotation}" / "report.md").is_file()


def test_demo_report_written(demo):
    out, _ = demo
    text = (out / "demo_report.md").read_text()
    for stage in ("stitch", "preprocess", "centreline", "track", "migration", "model"):
        assert f"| {stage} |" in text


def test_solver_migration_on_frame0_matches_the_stage(demo):
    """The solver's dynamic migration on frame 0 uses the stage's analysis and R definition.

    The stage measures the tracked points against the scan's yarn profile; the solver measures
    the model's nodes (15 μm elements, resampled every voxel) against the same centreline
    method applied to its fibres painted into slices (the exact equality on a painted scan is
    tested in tests/solver). The residual here is what the scan holds that the tracked fibres do
    not (the mask's blur, untracked pieces near the top end). Per fibre the mean position Ȳ
    agrees to a few hundredths (measured: mean |ΔȲ| 0.03, worst 0.15 on a 35 μm fibre); the
    migration factor K, a ratio of small differences, is dominated by a few fibres: measured
    means 0.68 vs 0.89 /mm with one hair-like fibre at 1.06 vs 4.95, medians 0.56 vs 0.42.
    """
    import csv

    def rows(path):
        with open(path, newline="") as fh:
            return list(csv.DictReader(fh))

    out, s = demo
    stage = {int(r["fibre_id"]): r for r in rows(out / "migration.csv")}
    k_stage = float(np.median([float(r["migration_factor_per_mm"]) for r in stage.values()]))
    for rotation in ("restricted", "free"):
        per_fibre = rows(out / f"results_{rotation}" / "per_fibre.csv")
        first = min(int(r["record"]) for r in per_fibre)
        d0 = {int(r["fibre_id"]): r for r in per_fibre if int(r["record"]) == first}
        assert set(d0) == set(stage)
        dy = np.array([abs(float(d0[f]["mean_fibre_position"]) - float(stage[f]["mean_fibre_position"]))
                       for f in stage])
        assert dy.mean() < 0.05 and dy.max() < 0.25
        k0 = float(np.median([float(d0[f]["migration_factor_per_mm"]) for f in stage]))
        assert k0 == pytest.approx(k_stage, rel=0.5)
        assert s["stages"][f"yarn-tension-{rotation}"]["initial_mean_migration_factor_per_mm"] < 2 * \
            s["stages"]["migration"]["mean_migration_factor_per_mm"]
