"""Accuracy of preprocess, centreline and stitch on the tiny phantom (ct2fibre.phantom) with its truth."""

import numpy as np
import pytest

from ct2fibre.centreline import yarn_centreline
from ct2fibre.preprocess import preprocess, separation_score
from ct2fibre.stitch import stitch

phantom = pytest.importorskip("ct2fibre.phantom")


@pytest.fixture(scope="module")
def ph():
    return phantom.make_phantom("tiny", seed=0)


def test_watershed_separation_on_phantom(ph):
    c, r = ph.truth_sections_px()
    no_median = separation_score(preprocess(ph.volume, median_size=1, labels=True).labels, c, r)
    assert no_median["one_label"] > 0.97
    # the study's 3x3 median closes the 0.4 px gaps of the phantom's packed fibres, so part
    # of the sections merge; still far better than no watershed at all
    study = separation_score(preprocess(ph.volume, labels=True).labels, c, r)
    assert study["one_label"] > 0.6 and study["split"] < 0.03 and study["missed"] < 0.01
    mask = preprocess(ph.volume, watershed=False).mask
    import cv2

    raw = np.stack([cv2.connectedComponents(s.view(np.uint8))[1] for s in mask])
    assert separation_score(raw, c, r)["one_label"] < 0.2


@pytest.mark.parametrize("trim", [0.0, 1.5])
def test_centreline_on_phantom(ph, trim):
    vs = ph.voxel_um
    y = yarn_centreline(ph.volume, voxel_um=vs, trim=trim)
    t = ph.yarn
    assert y.valid.all()
    # the yarn centre is the centroid of the fibre area: compare with the truth fibre-area centroid
    ex = y.x_um - t.attrs["fibre_area_centroid_x_um"]
    ey = y.y_um - t.attrs["fibre_area_centroid_y_um"]
    assert np.sqrt(np.mean(ex**2 + ey**2)) / vs < 1.0
    # R95 of the fibre area is close to the design yarn radius
    assert np.median(y.radius_um) == pytest.approx(np.median(t.radius_um), rel=0.1)


def _rms_px(x_um, y_um, tx_um, ty_um, vs):
    return float(np.sqrt(np.nanmean((x_um - tx_um) ** 2 + (y_um - ty_um) ** 2)) / vs)


def test_centreline_on_ring_spun_crop_both_truths():
    """271 fibres: < 0.5 px from the truth fibre-area centroid; the design-axis error is the packing's own offset."""
    ph = phantom.make_phantom("ring-spun", seed=0, n_slices=48)
    vs, t = ph.voxel_um, ph.yarn
    a = t.attrs
    assert np.array_equal(a["design_axis_x_um"], t.x_um) and np.array_equal(a["design_axis_y_um"], t.y_um)
    y = yarn_centreline(ph.volume, voxel_um=vs)
    assert y.valid.all()
    e_centroid = _rms_px(y.x_um, y.y_um, a["fibre_area_centroid_x_um"], a["fibre_area_centroid_y_um"], vs)
    e_design = _rms_px(y.x_um, y.y_um, t.x_um, t.y_um, vs)
    offset = _rms_px(a["fibre_area_centroid_x_um"], a["fibre_area_centroid_y_um"], t.x_um, t.y_um, vs)
    assert e_centroid < 0.5  # target < 1 voxel; measured 0.22 px on 120 slices
    # the truth centroid itself sits ~2 px off the design axis (a finite packing is not centred on
    # its disc), so a centroid cannot reach < 1 px there; what remains is that offset
    assert offset > 1.0
    assert abs(e_design - offset) < e_centroid + 0.05


@pytest.mark.parametrize(
    "k, overlaps, subpixel, seed",
    [(3, (10, 12), True, 1), (2, (100, 100), True, 2), (3, (30, 60), False, 3)],
)
def test_stitch_phantom_segments(ph, k, overlaps, subpixel, seed):
    segs, truth = phantom.make_segments(ph, k, seed=seed, min_overlap=overlaps[0], max_overlap=overlaps[1],
                                        subpixel=subpixel, brightness=0.2)
    res = stitch(segs, voxel_um=ph.voxel_um, max_overlap=120)
    for j, t in zip(res.junctions, truth["junctions"]):
        assert j.overlap_slices == t["overlap_slices"]
        assert np.hypot(*(np.asarray(j.shift_px) - t["shift_px"])) <= 0.1  # target 0.25; measured < 0.01
        # the study's estimate is reported beside it and agrees here
        assert j.sd_overlap_slices == t["overlap_slices"] and j.agree
    assert res.shape[0] == ph.shape[0]
