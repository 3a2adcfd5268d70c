"""Tracker: accuracy on small synthetic yarns, slab-border continuity, robustness, CLI."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ct2fibre import InputError
from ct2fibre.track import TrackParams, TrackWarning, cylinder_correlation, fibre_table, track_fibres
from ct2fibre.track._synthetic import synthetic_yarn
from ct2fibre.track.score import score_tracks

VOX = 0.81


def _bounds(shape, vs):
    Z, Y, X = shape
    return ((0, X * vs), (0, Y * vs), (0, Z * vs))


@pytest.fixture(scope="module")
def yarn():
    return synthetic_yarn((160, 72, 72), VOX, n_fibres=9, snr=6.0, free_ends=2, seed=3)


@pytest.fixture(scope="module")
def tracked(yarn):
    vol, _ = yarn
    return track_fibres(vol, voxel_um=VOX, params=TrackParams(min_length_um=20.0))


def test_accuracy_on_synthetic_yarn(yarn, tracked):
    vol, truth = yarn
    s = score_tracks(tracked.fibres, truth, bounds_um=_bounds(vol.shape, VOX))
    assert s.recall >= 0.97, s
    assert s.precision >= 0.97, s
    assert s.rms_um <= 0.5 * VOX, s
    assert s.completeness >= 0.93, s
    assert s.merges == 0, s
    assert s.free_ends == 2 and s.free_ends_found == 1.0, s
    assert s.free_end_error_um <= 4 * 5.0, s


def test_fibre_output(tracked):
    f = tracked.fibres[0]
    assert f.points_um.shape[1] == 3 and f.radius_um is not None
    assert np.all(np.diff(f.points_um[:, 2]) > 0)  # ordered along the fibre
    assert 3.5 <= np.median(f.radius_um) <= 6.5  # truth radius 5 μm
    tab = fibre_table(tracked.fibres)
    assert len(tab["fibre_id"]) == len(tracked.fibres)
    assert np.all(tab["curved_length_um"] >= tab["chord_length_um"] - 1e-9)
    assert np.all(tab["tilt_deg"] < 35)


@pytest.mark.parametrize("slab", [17, 40])
def test_tracks_continue_across_slab_borders(yarn, tracked, slab):
    vol, truth = yarn
    res = track_fibres(vol, voxel_um=VOX, params=TrackParams(min_length_um=20.0), slab=slab)
    s = score_tracks(res.fibres, truth, bounds_um=_bounds(vol.shape, VOX))
    assert s.fragmentation == 0.0, s
    assert s.completeness >= 0.93, s
    assert len(res.fibres) == len(tracked.fibres)
    for f in res.fibres:  # no point repeated at a border
        assert np.all(np.diff(f.points_um[:, 2]) > 0)
    # no fibre ends at a slab border unless a truth fibre ends there
    borders_um = np.arange(slab, vol.shape[0], slab) * VOX
    truth_ends = np.array([f.points_um[k, 2] for f in truth for k in (0, -1)])
    for f in res.fibres:
        for z in (f.points_um[0, 2], f.points_um[-1, 2]):
            near_border = np.min(np.abs(borders_um - z)) < 2.0
            if near_border:
                assert np.min(np.abs(truth_ends - z)) < 10.0, (slab, z)


def test_cylinder_correlation_orientation():
    vol, truth = synthetic_yarn((40, 40, 40), VOX, n_fibres=1, twist_per_mm=0.0, snr=np.inf, seed=0,
                                yarn_radius_um=0.0)
    c, d = cylinder_correlation(vol, voxel_um=VOX, points_um=truth[0].points_um[15:25])
    assert np.all(c > 85)
    assert np.all(d[:, 2] > np.cos(np.radians(5)))


def test_constant_volume_warns_and_finds_nothing():
    with pytest.warns(TrackWarning, match="constant"):
        res = track_fibres(np.zeros((30, 32, 32), np.uint16), voxel_um=VOX, params=TrackParams(min_length_um=10))
    assert res.fibres == []


def test_no_seed_warns():
    vol, _ = synthetic_yarn((40, 48, 48), VOX, n_fibres=3, snr=0.7, seed=1)
    with pytest.warns(TrackWarning, match="min_seed_correlation"):
        res = track_fibres(vol, voxel_um=VOX, params=TrackParams(min_length_um=10, min_seed_correlation=99.5))
    assert res.fibres == []


def test_wrong_voxel_size_warns_with_suggestion():
    vol, _ = synthetic_yarn((40, 64, 64), VOX, n_fibres=5, snr=8, seed=2)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        track_fibres(vol, voxel_um=VOX / 2.5, params=TrackParams(min_length_um=5))
    msgs = [str(w.message) for w in rec if issubclass(w.category, TrackWarning)]
    assert any("voxel size" in m and "would make them match" in m for m in msgs), msgs


def test_bad_input():
    with pytest.raises(InputError, match="3-D"):
        track_fibres(np.zeros((10, 10)), voxel_um=1.0)
    with pytest.raises(InputError, match="voxel_um"):
        track_fibres(np.zeros((10, 10, 10)))
    with pytest.raises(InputError, match="mask_radius_um"):
        TrackParams(mask_radius_um=3.0)
    with pytest.raises(InputError, match="unknown"):
        TrackParams().replace(cone=3)


def test_cli_track(tmp_path, yarn):
    from ct2fibre._cli import main
    from ct2fibre.io import read_fibres, write_volume

    vol, truth = yarn
    tif = write_volume(tmp_path / "v.tif", vol[:80], voxel_um=VOX)
    out = tmp_path / "fibres.csv"
    rc = main(["track", str(tif), "--out", str(out), "--min-length-um", "20", "--vtp", str(tmp_path / "f.vtp"),
               "--table", str(tmp_path / "table.csv"), "--slab", "30"])
    assert rc == 0
    fib = read_fibres(out)
    assert len(fib) == len(read_fibres(tmp_path / "f.vtp")) >= 8
    assert (tmp_path / "table.csv").read_text().startswith("fibre_id,n_points,chord_length_um")
    # nothing to find: exit 1, no file
    blank = write_volume(tmp_path / "blank.tif", np.zeros((20, 30, 30), np.uint8), voxel_um=VOX)
    assert main(["track", str(blank), "--out", str(tmp_path / "none.csv")]) == 1
    assert not (tmp_path / "none.csv").exists()
    assert main(["track", str(tif), "--out", str(tmp_path / "x.txt")]) == 2


def test_tiny_phantom_accuracy():
    from ct2fibre.phantom import make_phantom

    ph = make_phantom("tiny", seed=1)
    res = track_fibres(ph.volume, voxel_um=ph.voxel_um, params=TrackParams(min_length_um=50.0))
    long_truth = [f for f in ph.fibres if f.curved_length_um >= 60.0]
    s = score_tracks(res.fibres, long_truth)
    assert s.recall >= 0.97, s
    assert s.precision >= 0.95, s  # tracks of the shorter truth fibres count against it here
    assert s.rms_um <= 0.5 * ph.voxel_um, s
    assert s.completeness >= 0.93, s
    assert s.fragmentation <= 0.05, s
    full = score_tracks(res.fibres, ph.fibres)
    assert full.precision >= 0.98, full


def test_narrow_fibre_off_grid_correlates_high():
    """4 voxels per diameter, axis half a voxel off the grid: the interpolated template is accounted for."""
    vs = 2.5
    vol, truth = synthetic_yarn((40, 24, 24), vs, n_fibres=1, twist_per_mm=0.0, snr=np.inf, seed=0,
                                yarn_radius_um=0.0, blur_um=0.5 * vs)
    pts = truth[0].points_um[15:25]
    assert np.allclose((pts[:, :2] / vs) % 1.0, 0.5)  # centred between voxels
    c, _ = cylinder_correlation(vol, voxel_um=vs, points_um=pts)
    assert np.all(c >= 95), c


def test_small_fibres_4px_are_tracked():
    from ct2fibre.phantom import make_phantom

    vs = 2.5  # 10 μm fibres: 4 voxels per diameter
    ph = make_phantom("tiny", seed=3, voxel_um=vs, n_slices=96, width_px=48, height_px=48, psf_sigma_px=0.7)
    with pytest.warns(TrackWarning, match="min_seed_correlation=70"):
        res = track_fibres(ph.volume, voxel_um=vs, params=TrackParams(min_length_um=50.0))
    long_truth = [f for f in ph.fibres if f.curved_length_um >= 60.0]
    s = score_tracks(res.fibres, long_truth)
    assert s.recall >= 0.8 and s.rms_um <= 0.5 * vs, s
    assert score_tracks(res.fibres, ph.fibres).precision >= 0.98
    res = track_fibres(ph.volume, voxel_um=vs, params=TrackParams(min_length_um=50.0, min_seed_correlation=70.0))
    s = score_tracks(res.fibres, long_truth)
    assert s.recall >= 0.95 and s.rms_um <= 0.5 * vs, s


def test_staple_ends_found_and_not_merged():
    """Many free ends (100 μm staples): lines stop at each end instead of joining the next fibre."""
    from ct2fibre.phantom import make_phantom

    ph = make_phantom("tiny", seed=2, n_slices=160, staple_length_um=100.0)
    res = track_fibres(ph.volume, voxel_um=ph.voxel_um, params=TrackParams(min_length_um=20.0))
    truth = [f for f in ph.fibres if f.curved_length_um >= 20.0]
    s = score_tracks(res.fibres, truth, bounds_um=((0, 100), (0, 100), (0, 160)))
    assert s.free_ends >= 30, s
    assert s.free_ends_found >= 0.9, s  # within 2 diameters
    assert s.free_end_median_um <= 5.0, s  # the phantom's rounded cap reaches one radius past the end
    assert s.merges <= 1 and s.recall >= 0.98, s


def test_score_counts_fibres_cut_by_a_face():
    from ct2fibre._shared.types import Fibre

    z = np.linspace(0, 50, 11)
    inner = Fibre(1, np.column_stack([np.full(11, 30.0), np.full(11, 30.0), z]), radius_um=np.full(11, 5.0))
    cut = Fibre(2, np.column_stack([np.full(11, 2.0), np.full(11, 30.0), z]), radius_um=np.full(11, 5.0))
    b = ((0, 60), (0, 60), (0, 50))
    s = score_tracks([inner], [inner, cut], bounds_um=b)
    assert s.n_face_cut == 1 and s.face_cut_recall == 0.0 and abs(s.recall - 0.5) < 0.02, s
    s = score_tracks([inner, cut], [inner, cut], bounds_um=b)
    assert s.n_face_cut == 1 and s.face_cut_recall == 1.0, s
    outside = Fibre(3, np.column_stack([np.full(11, -3.0), np.full(11, 30.0), z]), radius_um=np.full(11, 5.0))
    s = score_tracks([inner, cut], [inner, cut, outside], bounds_um=b)
    assert s.n_face_cut == 2 and abs(s.outside_share - 1 / 3) < 0.02 and s.recall_inside == 1.0, s


@pytest.mark.parametrize("gap_vox", [7, 4, 2, 0])
def test_fibre_cut_by_the_face(gap_vox):
    """Axis ``gap_vox`` voxels from x = 0 (radius 6 voxels): the template is clipped at the face."""
    vol, truth = synthetic_yarn((60, 40, 40), VOX, n_fibres=1, twist_per_mm=0.0, snr=8, seed=0,
                                yarn_radius_um=0.0)
    shift = int(round(truth[0].points_um[0, 0] / VOX)) - gap_vox
    vol = np.roll(vol, -shift, axis=2)
    vol[:, :, -shift:] = np.median(vol)
    truth[0].points_um[:, 0] -= shift * VOX
    res = track_fibres(vol, voxel_um=VOX, params=TrackParams(min_length_um=20))
    assert len(res.fibres) == 1
    s = score_tracks(res.fibres, truth, bounds_um=_bounds(vol.shape, VOX))
    assert s.recall >= 0.95 and s.rms_um <= 0.55 * VOX, s
    assert s.n_face_cut == (1 if gap_vox * VOX <= 5.0 else 0), s


class _Huge:
    shape = (19710, 20000, 20000)
    dtype = np.dtype(np.uint16)

    def __getitem__(self, key):  # pragma: no cover - must not be read
        raise AssertionError("the tracker read a slab it cannot hold")


def test_huge_stack_fails_clearly_before_reading():
    with pytest.raises(InputError, match="MB"):
        track_fibres(_Huge(), voxel_um=VOX)


def test_full_hemisphere_search(yarn):
    vol, truth = yarn
    res = track_fibres(vol[:60], voxel_um=VOX, params=TrackParams(min_length_um=20.0, orientation_cone_deg=90.0,
                                                                  angular_sampling_deg=10.0))
    short = [type(f)(f.fibre_id, f.points_um[f.points_um[:, 2] < 60 * VOX], f.radius_um[f.points_um[:, 2] < 60 * VOX])
             for f in truth]
    s = score_tracks(res.fibres, [f for f in short if f.n_points > 30])
    assert s.recall >= 0.9 and s.rms_um <= 0.6, s


def test_smoothing_matches_scipy_gaussian():
    from scipy import ndimage

    from ct2fibre.track._correlation import _Engine

    eng = _Engine(TrackParams(), VOX)
    v = np.random.default_rng(4).random((9, 23, 31)).astype(np.float32)
    ref = ndimage.gaussian_filter(v, eng.sigma, mode="nearest", truncate=3.0)
    assert np.max(np.abs(eng.smooth(v) - ref)) < 1e-5


def test_half_height_radius_of_a_disc():
    from ct2fibre.track._correlation import _Engine
    from ct2fibre.track._trace import _radius_vox

    eng = _Engine(TrackParams(), VOX)
    yy, xx = np.mgrid[:41, :41]
    r_true = 5.0  # voxels: a sharp disc, half-height at the rim
    sl = np.clip(r_true + 0.5 - np.hypot(yy - 20.3, xx - 19.6), 0.0, 1.0).astype(np.float32)
    sm = np.repeat(sl[None], 5, axis=0)
    pts = np.array([[19.6, 20.3, 2.0], [19.6, 20.3, 0.0], [3.0, 3.0, 2.0]])  # centre, centre at a face, background
    orient = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, 0.93], [0.0, 0.0, 1.0]])
    r = _radius_vox(sm, pts, orient, eng, (0.0, 1.0))
    assert abs(r[0] - r_true) < 0.1 and abs(r[1] - r_true) < 0.1
    assert np.isnan(r[2])  # no fibre: the centre is not above the background
