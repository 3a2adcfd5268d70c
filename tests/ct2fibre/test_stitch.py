"""Stitching: overlap and shift accuracy (SD and image estimates), streaming, report, bad input, CLI."""

import json

import numpy as np
import pytest

from ct2fibre import InputError
from ct2fibre.io import open_volume, write_volume
from ct2fibre.stitch import estimate_junction, sd_curve, shift_slices, stitch

from ._imaging_synth import synth_segments, synth_yarn

# a small yarn that fits 64 x 64 px slices; packing 0.45 keeps the generator fast
YARN = dict(ny=64, nx=64, n_fibres=18, fibre_radius_px=4.0, yarn_radius_px=4.0 * np.sqrt(18 / 0.45))


def _err(j, truth):
    return float(np.hypot(j.shift_px[0] - truth["shift_px"][0], j.shift_px[1] - truth["shift_px"][1]))


@pytest.mark.parametrize(
    "overlap, drift, gain",
    [
        (10, (2.0, -3.0), 0.8),  # the study's starting overlap, integer drift, darker segment
        (37, (-1.63, 2.41), 1.2),  # sub-pixel drift, brighter segment
        (100, (3.27, 0.58), 0.8),  # long overlap, sub-pixel drift
    ],
)
def test_image_estimate_exact_overlap_and_subpixel_shift(overlap, drift, gain):
    segs, truth = synth_segments([overlap + 20, overlap + 20], [overlap], [(0.0, 0.0), drift],
                                 gains=[1.0, gain], seed=overlap, **YARN)
    res = stitch(segs, voxel_um=1.0, max_overlap=overlap + 20)
    (j,) = res.junctions
    assert j.overlap_slices == truth[0]["overlap_slices"]
    assert _err(j, truth[0]) <= 0.25
    assert 0 < j.confidence <= 1
    assert res.shape == (2 * (overlap + 20) - overlap, 64, 64)
    # both estimates are reported
    d = j.to_dict()
    assert d["sd_estimate"]["overlap_slices"] >= 10 and "image_estimate" in d
    assert d["overlap_slices"] == overlap and len(d["shift_px"]) == 2


def test_image_estimate_on_a_crop_around_the_yarn():
    segs, truth = synth_segments([50, 50], [21], [(0.0, 0.0), (-1.4, 2.2)], seed=12, **YARN)
    res = stitch(segs, voxel_um=1.0, crop_px=56)  # 56 x 56 of the 64 x 64 slices, the yarn (50 px) inside
    (j,) = res.junctions
    assert j.overlap_slices == 21 and _err(j, truth[0]) <= 0.25
    with pytest.raises(InputError, match="crop_px"):
        stitch(segs, voxel_um=1.0, crop_px=4)


def test_sd_estimate_on_a_sinuous_yarn():
    """The study's algorithm alone finds overlap and shift where the centreline wanders."""
    segs, truth = synth_segments([60, 60], [23], [(0.0, 0.0), (2.0, 1.0)], seed=4,
                                 axis_amplitude_px=4.0, axis_period_slices=40.0, **YARN)
    res = stitch(segs, voxel_um=1.0, method="sd")
    (j,) = res.junctions
    assert j.method == "sd" and j.image_overlap_slices is None
    assert j.overlap_slices == 23
    assert _err(j, truth[0]) < 0.35  # centroid noise limits the SD estimate
    assert j.sd_curve_min < 0.5


def test_straight_yarn_sd_fails_image_refinement_works():
    """A straight centreline leaves the SD curve flat; the image estimate still finds the junction."""
    segs, truth = synth_segments([70, 70], [41], [(0.0, 0.0), (1.37, -2.61)], gains=[1.0, 1.2], seed=3,
                                 axis_amplitude_px=0.0, **YARN)
    res = stitch(segs, voxel_um=1.0)
    (j,) = res.junctions
    assert j.overlap_slices == 41
    assert _err(j, truth[0]) <= 0.25
    assert j.sd_overlap_slices != 41  # the study's method picks a wrong overlap here ...
    assert j.agree is False and any("disagree" in w for w in j.warnings)  # ... and we say so
    assert any("disagree" in n for n in res.notes)


def test_three_segments_streamed_to_tiff_with_report(tmp_path):
    drifts = [(0.0, 0.0), (1.0, -2.0), (-2.0, 1.0)]  # integer: 'nearest' keeps grey values exact
    lengths, overlaps = [40, 45, 40], [12, 18]
    segs, truth = synth_segments(lengths, overlaps, drifts, seed=8, noise=0.0, **YARN)
    paths = []
    for k, s in enumerate(segs):
        paths.append(tmp_path / f"segment_{k + 1:02d}.tif")
        write_volume(paths[-1], s, voxel_um=0.8)
    out, rep = tmp_path / "stitched.tif", tmp_path / "stitch.json"
    res = stitch(paths, out, report=rep, interpolation="nearest", slab=7)
    report = json.loads(rep.read_text())
    assert [j["overlap_slices"] for j in report["junctions"]] == overlaps
    for j, t in zip(report["junctions"], truth):
        np.testing.assert_allclose(j["shift_px"], t["shift_px"], atol=0.25)
    assert res.volume is None
    # the stitched stack is the yarn in segment 1's frame, duplicate slices dropped
    ref = synth_yarn(sum(lengths) - sum(overlaps), seed=8, noise=0.0, **YARN).volume
    with open_volume(out) as v:
        assert v.shape == ref.shape and v.voxel_um == pytest.approx(0.8)
        got = np.asarray(v[:])
    inner = (slice(None), slice(4, -4), slice(4, -4))
    np.testing.assert_array_equal(got[inner], ref[inner])


def test_single_segment_is_copied_through(tmp_path):
    vol = synth_yarn(12, seed=1, **YARN).volume
    res = stitch([vol], tmp_path / "one.tif", report=tmp_path / "r.json", voxel_um=1.0)
    assert res.junctions == [] and any("single segment" in n for n in res.notes)
    with open_volume(tmp_path / "one.tif") as v:
        np.testing.assert_array_equal(np.asarray(v[:]), vol)
    assert json.loads((tmp_path / "r.json").read_text())["junctions"] == []


def test_bad_input():
    a = synth_yarn(30, seed=1, **YARN).volume
    with pytest.raises(InputError, match="x-y size"):
        stitch([a, a[:, :60]], voxel_um=1.0)
    with pytest.raises(InputError, match="dtype"):
        stitch([a, a.astype(np.uint16)], voxel_um=1.0)
    with pytest.raises(InputError, match="no segments"):
        stitch([], voxel_um=1.0)
    with pytest.raises(InputError, match="list of segments"):
        stitch(a, voxel_um=1.0)
    with pytest.raises(InputError, match="voxel"):
        stitch([a, a])
    with pytest.raises(InputError, match="min_overlap"):
        stitch([a, a[:5]], voxel_um=1.0)
    with pytest.raises(InputError, match="method"):
        stitch([a, a], voxel_um=1.0, method="magic")
    with pytest.raises(InputError, match="3-D"):
        stitch([a[0], a[0]], voxel_um=1.0)


def test_no_plausible_overlap_names_the_sd_minimum():
    # two different yarns: nothing repeats
    a = synth_yarn(30, seed=1, **YARN).volume
    b = synth_yarn(30, seed=2, **YARN).volume
    with pytest.raises(InputError, match=r"junction 1 .*no plausible overlap.*SD curve's minimum is [0-9.]+ px"):
        stitch([a, b], voxel_um=1.0)
    with pytest.raises(InputError, match=r"SD curve's minimum is [0-9.]+ px"):
        stitch([a, b], voxel_um=1.0, method="sd", max_sd_px=0.05)


def test_sd_curve_zero_at_the_true_overlap():
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(0, 1, (80, 2)), axis=0)
    tail, head = path[:50], path[30:] - np.array([2.0, -1.0])  # 20 slices repeat, head moved by (-2, 1)
    sd, sh = sd_curve(tail, head, np.arange(10, 41))
    assert int(np.arange(10, 41)[np.nanargmin(sd)]) == 20 and np.nanmin(sd) < 1e-12
    np.testing.assert_allclose(sh[10], [2.0, -1.0])
    with pytest.raises(InputError, match="too short"):
        estimate_junction(np.zeros((5, 8, 8)), np.zeros((5, 8, 8)), tail_centres=tail[:5], head_centres=head[:5])


def test_shift_slices_convention():
    b = np.zeros((1, 9, 9), np.float32)
    b[0, 4, 4] = 1
    s = shift_slices(b, (2, -1), interpolation="nearest")
    assert s[0, 6, 3] == 1
    s = shift_slices(b, (0.5, 0.0))
    assert s[0, 4, 4] == pytest.approx(0.5) and s[0, 5, 4] == pytest.approx(0.5)
    with pytest.raises(InputError, match="interpolation"):
        shift_slices(b, (0, 0), interpolation="cubic")


def test_cli_stitch(tmp_path, capsys):
    from ct2fibre._cli import main

    segs, truth = synth_segments([40, 40], [15], [(0.0, 0.0), (1.5, -0.5)], seed=6, **YARN)
    paths = []
    for k, s in enumerate(segs):
        paths.append(str(tmp_path / f"segment_{k + 1:02d}.tif"))
        write_volume(paths[-1], s, voxel_um=0.8)
    out, rep = tmp_path / "st.tif", tmp_path / "st.json"
    assert main(["stitch", *paths, "--out", str(out), "--report", str(rep), "--no-progress"]) == 0
    assert "junction 1: overlap 15 slices" in capsys.readouterr().out
    j = json.loads(rep.read_text())["junctions"][0]
    assert j["overlap_slices"] == 15
    np.testing.assert_allclose(j["shift_px"], truth[0]["shift_px"], atol=0.25)
    small = tmp_path / "small.tif"
    write_volume(small, segs[1][:, :50], voxel_um=0.8)
    assert main(["stitch", paths[0], str(small), "--out", str(out), "--no-progress"]) == 2
    assert "x-y size" in capsys.readouterr().err
    assert main(["stitch", paths[0], str(tmp_path / "missing.tif"), "--out", str(out), "--no-progress"]) == 2


def test_stitch_memory_does_not_grow_with_segments(tmp_path):
    import tracemalloc

    segs, _ = synth_segments([60] * 5, [20] * 4, [(0.0, 0.0), (1.0, 0.0), (0.0, -1.0), (1.0, 1.0), (0.0, 0.0)],
                             seed=2, **YARN)
    paths = []
    for k, s in enumerate(segs):
        paths.append(tmp_path / f"s{k}.tif")
        write_volume(paths[-1], s, voxel_um=1.0)
    peaks = []
    for n in (2, 5):
        tracemalloc.start()
        stitch(paths[:n], tmp_path / f"out{n}.tif", method="sd", slab=16)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # 5 segments (2.5x the output) need no more memory than 2 (within noise)
    assert peaks[1] < 1.3 * peaks[0]


def test_image_confidence_from_the_ncc_curve():
    """Dominance of the peak x its sharpness: flat -> 0, one clean peak -> ~1, a rival peak halves it."""
    from ct2fibre.stitch._estimate import _image_confidence, _paired_z

    n = np.arange(40)
    one = 0.1 + 0.8 * np.exp(-0.5 * ((n - 20) / 2.0) ** 2)
    assert _image_confidence(one, 20, np.inf) == pytest.approx(1.0)
    rival = one + 0.4 * np.exp(-0.5 * ((n - 32) / 2.0) ** 2)
    assert 0.4 < _image_confidence(rival, 20, np.inf) < 0.6  # (c1 - c2) / (c1 - baseline) = 0.5
    assert _image_confidence(np.full(40, 0.9), 20, np.inf) == 0.0
    assert _image_confidence(one, 20, 0.0) == 0.0  # the neighbour matches as well
    # sharpness: a consistent margin over the neighbour is significant, one lost in the scatter is not
    rng = np.random.default_rng(0)
    v = 0.5 + 0.05 * rng.standard_normal(32)
    assert _paired_z(v + 0.02, v + 0.002 * rng.standard_normal(32)) > 10
    assert _paired_z(v + 0.002, v + 0.05 * rng.standard_normal(32)) < 2


def test_low_texture_overlap_gets_lower_confidence():
    """Slices that barely change along z (slow twist) or heavy noise: lower confidence; none at all: error."""
    conf = {}
    for name, kw in [("textured", {}), ("slow twist", {"twist_slices_per_turn": 4000.0}), ("noisy", {"noise": 60.0})]:
        segs, truth = synth_segments([50, 50], [20], [(0.0, 0.0), (1.3, -2.4)], seed=4, **YARN, **kw)
        j = stitch(segs, voxel_um=1.0, max_overlap=50).junctions[0]
        if name == "textured":
            assert j.overlap_slices == 20 and _err(j, truth[0]) < 0.25
        conf[name] = j.confidence
    # measured: 1.00, 0.71 (and one slice off: the fibres barely move between slices), 0.71
    assert conf["textured"] > 0.9
    assert conf["slow twist"] < conf["textured"] - 0.15 and conf["noisy"] < conf["textured"] - 0.15
    # a straight yarn of fibres parallel to z: every overlap matches, nothing to find
    segs, _ = synth_segments([50, 50], [20], [(0.0, 0.0), (1.3, -2.4)], seed=4, **YARN,
                             twist_slices_per_turn=1e6, axis_amplitude_px=0.0)
    with pytest.raises(InputError, match=r"no plausible overlap.*confidence 0\.0"):
        stitch(segs, voxel_um=1.0, max_overlap=50)
