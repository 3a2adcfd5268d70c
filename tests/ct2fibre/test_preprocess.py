"""Preprocess: median backends, global Otsu, per-slice watershed, slab/file paths, bad input."""

import cv2
import numpy as np
import pytest
import scipy.ndimage as ndi
from skimage.filters import threshold_otsu

from ct2fibre import InputError
from ct2fibre.io import open_volume, write_volume
from ct2fibre.preprocess import (
    compute_threshold,
    iter_preprocess,
    median,
    otsu_from_histogram,
    otsu_threshold,
    preprocess,
    preprocess_to_tiff,
    separate_fibres,
    separation_score,
    watershed_slice,
)

from ._imaging_synth import synth_yarn


@pytest.fixture(scope="module")
def yarn():
    return synth_yarn(12, 80, 80, n_fibres=45, fibre_radius_px=4.0, seed=2)


@pytest.mark.parametrize(
    "dtype,size",
    [(np.uint8, 3), (np.uint8, 5), (np.uint8, 7), (np.uint16, 3), (np.uint16, 5), (np.uint16, 7), (np.float32, 3), (np.float64, 3)],
)
def test_median_per_slice_matches_scipy(dtype, size):
    rng = np.random.default_rng(0)
    hi = 255 if dtype == np.uint8 else 4000
    v = (rng.random((3, 21, 17)) * hi).astype(dtype)
    ref = ndi.median_filter(v, size=(1, size, size), mode="nearest")
    np.testing.assert_array_equal(median(v, size), ref)
    np.testing.assert_array_equal(median(v, size, threads=1), ref)


def test_median_3d_matches_scipy_and_out():
    rng = np.random.default_rng(1)
    v = (rng.random((6, 15, 13)) * 255).astype(np.uint8)
    out = np.empty_like(v)
    res = median(v, 3, mode="3d", out=out)
    assert res is out
    np.testing.assert_array_equal(out, ndi.median_filter(v, size=3, mode="nearest"))
    np.testing.assert_array_equal(median(v, 1), v)


@pytest.mark.parametrize("size", [0, 2, 4, 2.5, "3"])
def test_median_bad_size(size):
    with pytest.raises(InputError, match="odd"):
        median(np.zeros((2, 5, 5), np.uint8), size)


def test_median_bad_mode_shape_out():
    v = np.zeros((2, 5, 5), np.uint8)
    with pytest.raises(InputError, match="mode"):
        median(v, 3, mode="2d")
    with pytest.raises(InputError, match="3-D"):
        median(np.zeros((5, 5), np.uint8), 3)
    with pytest.raises(InputError, match="out"):
        median(v, 3, out=np.zeros((2, 5, 5), np.uint16))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_otsu_matches_skimage(dtype, yarn):
    v = yarn.volume.astype(dtype) * (3 if dtype != np.uint8 else 1)
    t = otsu_threshold(v)
    ref = threshold_otsu(v)
    # same class split: at most one grey level (or one of skimage's 256 float bins) apart
    step = 1.0 if dtype != np.float32 else (v.max() - v.min()) / 256
    assert abs(t - ref) <= step + 1e-6


def test_otsu_constant_and_empty():
    assert otsu_from_histogram(np.array([0, 5, 0]), np.array([0.0, 1.0, 2.0])) == 1.0
    with pytest.raises(InputError, match="empty"):
        otsu_from_histogram(np.zeros(3), np.arange(3.0))
    r = preprocess(np.full((2, 8, 8), 7, np.uint8))
    assert not r.mask.any()


def test_threshold_sample_is_consistent(yarn):
    t_all = compute_threshold(yarn.volume, sample=None)
    t_s = compute_threshold(yarn.volume, sample=4)
    assert abs(t_all - t_s) <= 3  # both split the bimodal histogram in its valley
    fibre, back = 170, 50
    assert back < t_s < fibre


def _two_discs(gap=0.0, r=6):
    m = np.zeros((30, 44), np.uint8)
    cv2.circle(m, (14, 15), r, 1, -1)
    cv2.circle(m, (int(14 + 2 * r + gap), 15), r, 1, -1)
    return m


def test_watershed_splits_touching_discs_8_connected():
    m = _two_discs(gap=-1)  # overlapping by 1 px: one 8-connected blob
    assert cv2.connectedComponents(m, connectivity=8)[0] - 1 == 1
    lab = watershed_slice(m)
    assert lab.max() == 2
    sep = (lab > 0).astype(np.uint8)
    assert cv2.connectedComponents(sep, connectivity=8)[0] - 1 == 2
    # the line is thin: nearly all fibre pixels keep a label
    assert (sep.sum() / m.sum()) > 0.95
    # labels never touch each other, even diagonally
    a = lab[:, :-1], lab[:, 1:]
    for p, q in [(lab[:, :-1], lab[:, 1:]), (lab[:-1], lab[1:]), (lab[:-1, :-1], lab[1:, 1:]), (lab[:-1, 1:], lab[1:, :-1])]:
        assert not np.any((p > 0) & (q > 0) & (p != q))
    del a


def test_watershed_keeps_single_and_elongated_fibres_whole():
    m = np.zeros((30, 60), np.uint8)
    cv2.circle(m, (12, 15), 6, 1, -1)
    for angle in range(0, 180, 15):  # a fibre inclined by 60 degrees: 10 x 5 px section
        m[:, 25:] = 0
        cv2.ellipse(m, (42, 15), (10, 5), angle, 0, 360, 1, -1)
        lab = watershed_slice(m)
        assert lab.max() == 2
    assert watershed_slice(np.zeros((5, 5), np.uint8)).max() == 0
    with pytest.raises(InputError, match="h_px"):
        watershed_slice(m, h_px=0)
    with pytest.raises(InputError, match="2-D"):
        watershed_slice(np.zeros((2, 5, 5), np.uint8))


def test_watershed_separation_score_on_synthetic_yarn(yarn):
    def score(**kw):
        r = preprocess(yarn.volume, labels=True, **kw)
        return separation_score(r.labels, yarn.centres, yarn.fibre_radius_px)

    raw_mask = preprocess(yarn.volume, watershed=False).mask
    raw = np.stack([cv2.connectedComponents(m.view(np.uint8))[1] for m in raw_mask])
    s_raw = separation_score(raw, yarn.centres, yarn.fibre_radius_px)
    s = score()
    assert s["n"] == yarn.centres.shape[0] * yarn.centres.shape[1]
    # 4 px fibres 0.3 px apart: the 3x3 median fills part of the necks, so
    # the default keeps ~70 % single labels, without the median ~97 %
    assert s["one_label"] >= 0.65
    assert s["one_label"] > s_raw["one_label"] + 0.4
    assert s["missed"] < 0.02 and s["split"] < 0.02
    s1 = score(median_size=1)
    assert s1["one_label"] >= 0.93
    # a truth mask is split perfectly
    assert separation_score(separate_fibres(yarn.truth_mask), yarn.centres, 4.0)["one_label"] > 0.99


def test_preprocess_mask_matches_truth(yarn):
    r = preprocess(yarn.volume)
    t = yarn.truth_mask
    dice = 2 * np.count_nonzero(r.mask & t) / (np.count_nonzero(r.mask) + np.count_nonzero(t))
    assert dice > 0.9
    assert r.labels is None and r.mask.dtype == bool
    r2 = preprocess(yarn.volume, threshold=r.threshold, watershed=False)
    assert np.count_nonzero(r2.mask) > np.count_nonzero(r.mask)  # lines removed some pixels
    with pytest.raises(InputError, match="threshold"):
        preprocess(yarn.volume, threshold="high")


@pytest.mark.parametrize("mode", ["per-slice", "3d"])
def test_slab_stream_equals_whole_array(yarn, mode):
    whole = preprocess(yarn.volume, median_mode=mode, labels=True, threshold_sample=5)
    thr, slabs = iter_preprocess(yarn.volume, slab=5, median_mode=mode, labels=True, threshold_sample=5)
    assert thr == whole.threshold
    parts = list(slabs)
    assert [p[0] for p in parts] == [0, 5, 10]
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), whole.mask)
    np.testing.assert_array_equal(np.concatenate([p[2] for p in parts]), whole.labels)


def test_preprocess_to_tiff(tmp_path, yarn):
    src = tmp_path / "grey.tif"
    write_volume(src, yarn.volume, voxel_um=0.8)
    thr = preprocess_to_tiff(src, tmp_path / "mask.tif", labels_out=tmp_path / "lab.tif", slab=4)
    ref = preprocess(yarn.volume, labels=True)
    assert thr == ref.threshold
    with open_volume(tmp_path / "mask.tif") as m:
        assert m.voxel_um == pytest.approx(0.8)
        np.testing.assert_array_equal(m.read(), ref.mask.astype(np.uint8) * 255)
    with open_volume(tmp_path / "lab.tif") as lab:
        np.testing.assert_array_equal(lab.read(), ref.labels)
    with pytest.raises(InputError, match="voxel"):
        preprocess_to_tiff(yarn.volume, tmp_path / "x.tif")


def test_preprocess_bad_input():
    with pytest.raises(InputError, match="3-D"):
        preprocess(np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="empty"):
        preprocess(np.zeros((0, 4, 4), np.uint8))
    with pytest.raises(InputError, match="grey"):
        preprocess(np.zeros((2, 4, 4), "U1"))
    with pytest.raises(InputError, match="slab"):
        iter_preprocess(np.zeros((2, 4, 4), np.uint8), slab=0)
    with pytest.raises(InputError, match="centres_px"):
        separation_score(np.zeros((2, 4, 4), int), np.zeros((3, 1, 2)), 1.0)


def test_cli_preprocess(tmp_path, yarn, capsys):
    from ct2fibre._cli import main

    src = tmp_path / "grey.tif"
    write_volume(src, yarn.volume, voxel_um=0.8)
    out = tmp_path / "mask.tif"
    assert main(["preprocess", str(src), "--out", str(out), "--no-progress", "--threshold-sample", "all"]) == 0
    assert "threshold" in capsys.readouterr().out
    with open_volume(out) as m:
        np.testing.assert_array_equal(m.read() > 0, preprocess(yarn.volume, threshold_sample=None).mask)
    assert main(["preprocess", str(tmp_path / "nope.tif"), "--out", str(out)]) == 2
    assert main(["preprocess", str(src), "--out", str(out), "--median", "4"]) == 2
    assert main(["preprocess", str(src), "--out", str(out), "--threshold", "abc"]) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("size", [3, 5, 7])
def test_tall_image_median_equals_per_slice_median(dtype, size):
    """One medianBlur over stacked slices (edge rows recomputed) is exactly the per-slice median."""
    from ct2fibre.preprocess._median import median_slice

    rng = np.random.default_rng(size)
    for shape in [(4, 2 * size, 9), (3, 23, 17), (1, 30, 5)]:
        v = (rng.random(shape) * 250).astype(dtype)
        ref = np.stack([median_slice(s, size) for s in v])
        for threads in (1, 2):
            assert np.array_equal(median(v, size, threads=threads), ref)


def test_fused_median_threshold_watershed_equals_separate_steps():
    """preprocess with a given threshold (fused chunks) == median, threshold, watershed one by one."""
    from ct2fibre.preprocess import separate_fibres
    from ct2fibre.preprocess._threshold import apply_threshold

    rng = np.random.default_rng(3)
    v = (rng.random((70, 24, 20)) * 255).astype(np.uint8)
    mask = apply_threshold(median(v, 3, threads=1), 127.0)
    labels = separate_fibres(mask, threads=1)
    for threads in (1, 2):
        r = preprocess(v, threshold=127.0, labels=True, threads=threads)
        assert np.array_equal(r.labels, labels)
        assert np.array_equal(r.mask, labels > 0)
        r2 = preprocess(v, threshold=127.0, watershed=False, threads=threads)
        assert np.array_equal(r2.mask, mask.astype(bool))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16])
@pytest.mark.parametrize("size", [3, 5, 7])
def test_fused_median_threshold_equals_median_then_threshold(dtype, size):
    """The majority-filter kernel is exactly (per-slice median > T), edges replicated, any T."""
    from ct2fibre.preprocess._threshold import median_threshold

    rng = np.random.default_rng(size)
    info = np.iinfo(dtype)
    for shape in [(3, 23, 17), (2, 1, 9), (2, 6, 1), (1, 2, 2)]:
        v = rng.integers(max(info.min, -300), min(info.max, 3000), shape, endpoint=True).astype(dtype)
        ref_med = ndi.median_filter(v, size=(1, size, size), mode="nearest")
        for thr in [float(np.median(v)) + 0.5, float(np.median(v)), info.min - 1.0, info.max + 0.0, np.nan]:
            out = np.full(shape, 7, np.uint8)
            median_threshold(v, size, thr, out)
            np.testing.assert_array_equal(out, (ref_med > thr).astype(np.uint8), err_msg=f"{shape} T={thr}")


def test_parallel_preprocess_is_voxel_identical_to_serial():
    """2 threads (dynamic runs of slices, median overlapping the watershed) == 1 thread, Otsu included."""
    y = synth_yarn(37, 64, 64, n_fibres=30, fibre_radius_px=4.0, noise=15.0, seed=5)
    ref = preprocess(y.volume, labels=True, threads=1)
    assert ref.labels.max() >= 20
    for th in (2, 3):
        r = preprocess(y.volume, labels=True, threads=th)
        assert r.threshold == ref.threshold
        np.testing.assert_array_equal(r.labels, ref.labels)
        np.testing.assert_array_equal(r.mask, ref.mask)
        np.testing.assert_array_equal(preprocess(y.volume, threads=th).mask, ref.mask)
    # and the unfused steps give the same voxels
    m = median(y.volume, 3, threads=1) > ref.threshold
    np.testing.assert_array_equal(separate_fibres(m, threads=1), ref.labels)
