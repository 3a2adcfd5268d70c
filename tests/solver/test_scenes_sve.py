"""SVE generator (seed 002) and a tiny sve-shear run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.scene import scene_from_dict
from solver.scenes import run_scene
from solver.scenes._sve_fibres import make_sve_fibres, pack_discs


def test_sve_fibres_fill_the_square_at_the_volume_content_without_overlaps():
    a = 20 * 3.705
    fibres = make_sve_fibres(side_um=a, length_um=2 * a, fibre_volume_content=0.55, seed=3)
    r = np.array([f.radius_um[0] for f in fibres])
    assert np.sum(np.pi * r**2) / a**2 == pytest.approx(0.55, abs=0.02)
    assert 2 * r.mean() == pytest.approx(7.41, abs=0.2)
    assert np.std(2 * r) == pytest.approx(0.315, rel=0.5)
    for k in (0, len(fibres[0].points_um) // 2, -1):
        xy = np.array([f.points_um[k, :2] for f in fibres])
        assert np.all(xy >= r[:, None] - 1e-6) and np.all(xy <= a - r[:, None] + 1e-6)
        d = np.linalg.norm(xy[:, None] - xy[None], axis=2) - (r[:, None] + r[None])
        np.fill_diagonal(d, np.inf)
        assert d.min() > -0.02 * r.mean()
    # the fibres are curved: lateral travel along z of the order of the waviness
    travel = [np.ptp(f.points_um[:, 0]) + np.ptp(f.points_um[:, 1]) for f in fibres]
    assert np.median(travel) > 0.3 * r.mean()


def test_pack_discs_removes_overlaps():
    rng = np.random.default_rng(0)
    r = np.full(30, 1.0)
    xy, ov = pack_discs(r, 12.0, rng=rng)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert ov == 0.0 or ov < 1e-3
    assert d.min() > 2.0 - 1e-3


def test_tiny_sve_shear_run_reports_tau_of_the_current_area(tmp_path):
    scene = scene_from_dict({
        "name": "sve", "geometry": {"element_length_um": 8,
                                    "sve": {"side_length_radii": 8, "kappa": 1, "replicates": 1, "seed": 1}},
        "material": {"name": "carbon"}, "contact": {"friction": 0.24},
        "load": {"kind": "sve-shear", "shear_angle_deg": 10, "velocity_pct_diag_per_ms": 1.0,
                 "initial_stress_MPa": 40.0, "mass_scaling": 1e8},
        "output": {"history": ["force", "contact", "energy"], "frames": 0, "records": 10, "renders": False},
        # the energy balance closes to ≈ 6 % here (shear frame + wall and fibre contact with friction)
        "solver": {"energy_tolerance": 0.15}})
    res = run_scene(scene, tmp_path / "sve")
    assert res.status == "complete", res.diagnosis
    h = res.history
    assert math.degrees(h["shear_angle_rad"][-1]) == pytest.approx(10.0, rel=1e-3)
    a = 8 * 3.705e-6
    np.testing.assert_allclose(h["area_m2"], a * a * np.cos(h["shear_angle_rad"]), rtol=1e-9)
    np.testing.assert_allclose(h["shear_stress_Pa"], h["force_N"] / (1.0 * h["area_m2"]), rtol=1e-9)
    vf = h["fibre_volume_content"]
    assert vf[-1] > vf[0] and vf[0] == pytest.approx(0.55, abs=0.05)
    assert np.any(h["n_contact_nodes"] > 0)
    assert np.nanmax(np.abs(h["energy_balance_error"])) < 0.1  # measured 0.057
    assert np.any(np.abs(h["force_N"][1:]) > 0)


def test_contact_free_sve_shear_closes_the_energy_balance(tmp_path):
    """Walls, end ties and the initial stress book their work exactly (trapezoidal wall work).

    Without beam-beam contact the remaining terms are the frame's penalty walls, the tied fibre
    ends and the pre-stress; with the frame's work booked as f_{n-1}·Δx the balance was off by
    6.6e-3 on an 8-radii SVE to 30° (mass scaling 1e8; a drift of ½kΣΔx² per wall spring) and by
    6.1e-2 in this coarse run (mass scaling 1e10, 10°); booked as ½(f_{n-1} + f_n)·Δx they close
    to 4e-9 and 1.4e-6.
    """
    scene = scene_from_dict({
        "name": "sve", "geometry": {"element_length_um": 8,
                                    "sve": {"side_length_radii": 8, "kappa": 1, "replicates": 1, "seed": 2}},
        "material": {"name": "carbon"},
        "load": {"kind": "sve-shear", "shear_angle_deg": 10, "velocity_pct_diag_per_ms": 1.0,
                 "initial_stress_MPa": 40.0, "mass_scaling": 1e10},
        "output": {"history": ["force", "energy"], "frames": 0, "records": 10, "renders": False}})
    res = run_scene(scene, tmp_path / "sve")
    assert res.status == "complete", res.diagnosis
    h = res.history
    assert np.max(h["wall_contact_nodes"]) > 0  # the walls do push fibres
    assert np.max(np.abs(h["frame_elastic_J"])) > 1e-3 * np.max(np.abs(h["external_work_J"]) + h["internal_J"])
    assert np.nanmax(np.abs(h["energy_balance_error"])) < 1e-4
