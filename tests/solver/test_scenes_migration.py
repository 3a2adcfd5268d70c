"""Dynamic migration in the solver is the ``migration`` stage's analysis on the frame's fibres.

The stage measures Hearle's K against the yarn profile ``ct2fibre centreline`` takes from a
scan. Here the "scan" is a binary mask painted independently (numpy, below) from the beam
model's own fibres, so the stage (``yarn_centreline`` on the mask, then ``analyse_migration``
on the fibres resampled every 1 μm like a scan's slices) and the solver's frame 0 see the same
fibres and the same pixel grid: their K must agree to round-off. Tolerance: rtol 1e-9 — both
sides do the same floating-point operations except the painting (interpolated section centres
agree to ~1e-13 μm), and a pixel can only flip on an exact tie with the fibre radius.
"""

from __future__ import annotations

import numpy as np

from ct2fibre._shared.types import Fibre
from ct2fibre.centreline import yarn_centreline
from ct2fibre.io import write_fibres_csv
from ct2fibre.migration import analyse_migration
from solver.scene import scene_from_dict
from solver.scenes._geometry import scene_geometry
from solver.scenes.yarn_tension import build_tension


def _migrating_fibres(n=6, length_um=200.0):
    """Fibres on helices whose radius migrates (sine in z), centred at (60, 60) μm."""
    rng = np.random.default_rng(3)
    z = np.arange(0.0, length_um + 1e-9, 2.0)
    out = []
    for k in range(n):
        r = 12.0 + 9.0 * np.sin(2 * np.pi * z / 150.0 + k) + rng.normal(0, 0.2, z.size)
        a = 2 * np.pi * k / n + 2 * np.pi * z / 400.0
        p = np.column_stack([60 + r * np.cos(a), 60 + r * np.sin(a), z])
        out.append(Fibre(k + 1, p, np.full(z.size, 3.5)))
    return out


def _paint(fibres_um: list[np.ndarray], radius_um: np.ndarray, nz: int, size: int) -> np.ndarray:
    """Binary slices z = 0, 1, … μm (1 μm pixels, pixel centre at col · 1 μm) of the fibre discs."""
    m = np.zeros((nz, size, size), bool)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float64)
    for p, r in zip(fibres_um, radius_um):
        for k in range(nz):
            if p[0, 2] <= k <= p[-1, 2]:
                cx, cy = np.interp(k, p[:, 2], p[:, 0]), np.interp(k, p[:, 2], p[:, 1])
                m[k] |= (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r
    return m


def test_solver_frame0_migration_equals_the_stage(tmp_path):
    write_fibres_csv(tmp_path / "fibres.csv", _migrating_fibres())
    sc = scene_from_dict({
        "name": "mig", "geometry": {"fibres": str(tmp_path / "fibres.csv"), "element_length_um": 15},
        "load": {"kind": "yarn-tension", "strain": 0.01, "mass_scaling": 1e6},
        "output": {"history": ["force"], "fibres": ["migration"], "frames": 0, "renders": False,
                   "migration_smooth_um": 5.0}})
    geo = scene_geometry(sc)
    lc = build_tension(sc, geo)
    got = lc.per_fibre_rows()
    # the stage on the model's fibres (the solver's frame 0), against a painted "scan" of them
    x_um = np.asarray(lc.sim.x) * 1e6
    start = geo.fibre_node_start
    fib = [x_um[start[f]:start[f + 1]] for f in range(len(start) - 1)]
    radius_um = np.array([3.5] * len(fib))
    assert np.allclose(geo.radius_m * 1e6, 3.5)
    nz = int(np.floor(x_um[:, 2].max())) + 1
    assert x_um[:, 2].min() >= 0 and np.isclose(x_um[:, 2].min(), 0.0, atol=1e-6)
    yarn = yarn_centreline(_paint(fib, radius_um, nz, 120), voxel_um=1.0, smooth_um=5.0)
    ref = analyse_migration([Fibre(i + 1, p) for i, p in enumerate(fib)], yarn, step_um=1.0)
    k_ref = ref.migration_factor_per_mm
    assert np.all(np.isfinite(k_ref)) and np.all(k_ref > 0.5)  # the fibres do migrate
    np.testing.assert_allclose(got["migration_factor_per_mm"], k_ref, rtol=1e-9)
    np.testing.assert_allclose(got["mean_fibre_position"], ref.mean_fibre_position, rtol=1e-9)


def test_nodes_pushed_past_an_end_face_are_not_observations(tmp_path):
    """Slices span the gauge length only: a fibre end pushed 3 μm below the bottom face (as a free
    end does under load) must not create one-fibre "yarn" slices that skew R and the centre."""
    from solver.scenes.yarn_tension import _dynamic_migration, _migration_fn

    write_fibres_csv(tmp_path / "fibres.csv", _migrating_fibres())
    sc = scene_from_dict({
        "name": "mig", "geometry": {"fibres": str(tmp_path / "fibres.csv"), "element_length_um": 15},
        "load": {"kind": "yarn-tension", "strain": 0.01, "mass_scaling": 1e6},
        "output": {"history": ["force"], "fibres": ["migration"], "frames": 0, "renders": False}})
    geo = scene_geometry(sc)
    opts = {"step_um": 1.0, "pixel_um": 1.0, "smooth_um": 5.0}
    k0 = _dynamic_migration(_migration_fn(), geo.nodes_m, geo, geo.axis, opts, geo.z_top_m)["migration_factor_per_mm"]
    x = geo.nodes_m.copy()
    x[geo.fibre_node_start[0], 2] -= 3e-6  # first node of fibre 1, below the bottom face
    k1 = _dynamic_migration(_migration_fn(), x, geo, geo.axis, opts, geo.z_top_m)["migration_factor_per_mm"]
    np.testing.assert_allclose(k1[1:], k0[1:], rtol=0.02)
