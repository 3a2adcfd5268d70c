"""Tiny tension scenes run end to end through run_scene, checked against physics.

Sizes are chosen so each run takes about a second once the kernels are compiled; mass scaling is
1e5 (1e6 where only outputs or bookkeeping are checked), not the study's 1e9: a sub-millimetre
bundle at 1e9 is dynamic, its wave speed is 7 cm/s.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from solver.scene import scene_from_dict
from solver.scenes import run_scene
from solver.scenes.bundle_tension import ideal_yarn_slope


def _tension(kind="yarn-tension", *, n=7, twist=34.0, rot="restricted", mu=None, cut=False, strain=0.03,
             length=600.0, records=12, history=("force", "energy"), fibres=(), frames=0, penalty=4.0,
             energy_tolerance=0.1, mass_scaling=1e5):
    d = {"name": f"{kind}-{rot}-{mu}",
         "geometry": {"fibre_radius_um": 5, "element_length_um": 25,
                      "helix": {"n_fibres": n, "length_um": length, "twist_turns_per_cm": twist,
                                "staple_cut": cut}},
         "load": {"kind": kind, "end_rotation": rot, "strain": strain, "mass_scaling": mass_scaling},
         "output": {"history": list(history), "fibres": list(fibres), "frames": frames, "records": records,
                    "renders": False},
         "solver": {"energy_tolerance": energy_tolerance}}
    if mu is not None:
        d["contact"] = {"friction": mu, "penalty_scale": penalty}
    return scene_from_dict(d)


def test_single_fibre_recovers_E1(tmp_path):
    scene = scene_from_dict({
        "name": "fibre", "geometry": {"fibre_radius_um": 5, "element_length_um": 50,
                                      "helix": {"n_fibres": 1, "length_um": 1000, "twist_turns_per_cm": 0}},
        "load": {"kind": "fibre-tension", "strain": 0.01, "mass_scaling": 1e4},
        "output": {"history": ["force"], "frames": 0, "records": 20, "renders": False}})
    res = run_scene(scene, tmp_path / "r")
    assert res.status == "complete"
    assert res.summary["E1_recovered_Pa"] == pytest.approx(7.02e9, rel=0.01)
    # the results-folder contract
    with open(tmp_path / "r" / "history.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert header[:3] == ["time_s", "strain", "force_N"]
    assert (tmp_path / "r" / "report.md").read_text().count("E1_recovered_Pa") == 1


@pytest.fixture(scope="module")
def restricted_bundle(tmp_path_factory):
    """7-fibre frictionless helical bundle, restricted end rotation (shared by two tests)."""
    return run_scene(_tension("bundle-tension", mu=0.0, history=("force", "moment")),
                     tmp_path_factory.mktemp("restricted") / "r")


def test_ideal_helix_bundle_initial_slope(restricted_bundle):
    """Initial slope of a 7-fibre helical bundle vs the ideal-yarn prediction.

    Ideal yarn (assumptions: every fibre follows the yarn strain affinely on a helix of fixed
    radius and twist, no slip, bending and torsion of the fibres neglected): a fibre at helix
    angle θ takes the strain ε·cos²θ and adds E·A·cos³θ·ε to the axial force, so
    dF/dε = Σ E·A·cos³θ. Frictionless contact keeps the ring on the core (the fixed radius),
    restricted end rotation keeps the twist.
    """
    res = restricted_bundle
    assert res.status == "complete", res.diagnosis
    s = res.summary
    E, A = 7.02e9, math.pi * (5e-6) ** 2
    theta = math.atan(2 * math.pi * 10.4e-6 * 3400)  # ring radius ≈ 10.4 μm at 34 turns/cm
    pred = ideal_yarn_slope(E, np.full(7, A), np.r_[0.0, np.full(6, theta)])
    assert s["ideal_yarn_slope_N"] == pytest.approx(pred, rel=0.01)
    assert s["initial_slope_N"] == pytest.approx(s["ideal_yarn_slope_N"], rel=0.05)
    # the helices matter: the bundle is clearly below 7 straight fibres
    assert s["initial_slope_N"] < 0.97 * 7 * E * A


def test_restricted_end_rotation_is_stiffer_than_free(tmp_path, restricted_bundle):
    r = restricted_bundle
    f = run_scene(_tension("bundle-tension", mu=0.0, rot="free", history=("force", "moment")), tmp_path / "f")
    assert r.status == f.status == "complete"
    assert r.summary["initial_slope_N"] > 1.3 * f.summary["initial_slope_N"]
    # quasi-static at mass scaling 1e5: top and bottom reactions agree
    assert r.summary["max_force_imbalance_pct"] < 2.0
    # the free end turns (untwists) and so carries no torque; the restricted one does
    assert abs(f.history["moment_axis_Nm"][-1]) < 0.1 * abs(r.history["moment_axis_Nm"][-1])


def test_low_friction_staple_bundle_is_weaker(tmp_path):
    """7 fibres at 50 turns/cm, the centre fibre cut once (staple): it carries load only through
    friction with the ring pressing on it (the transverse pressure of the twisted ring).

    At μ = 0.1 the two staple pieces slip and pick up less than half the stress they reach at
    μ = 0.3 (measured 29 vs 65 MPa mean at 2 % strain); the bundle is ≈ 5 % weaker. Since the
    contact energy fix the energy balance closes to < 0.1 % here, so the default-like tolerance
    of 0.02 holds.
    """
    def run(mu, name):
        return run_scene(_tension(n=7, twist=50.0, mu=mu, cut=True, strain=0.02, length=400.0, records=6,
                                  history=("force", "contact", "energy"), fibres=("max_principal_stress",),
                                  energy_tolerance=0.02), tmp_path / name)

    from solver.scenes._geometry import scene_geometry

    geo = scene_geometry(_tension(n=7, twist=50.0, mu=0.1, cut=True, length=400.0))
    n_el = np.diff(geo.fibre_node_start) - 1
    assert geo.n_fibres == 8 and n_el[0] + n_el[1] + 1 == 400 // 25  # the centre cut in two, one element out
    lo, hi = run(0.1, "lo"), run(0.3, "hi")
    assert lo.status == hi.status == "complete", (lo.diagnosis, hi.diagnosis)
    for r in (lo, hi):
        assert r.summary["max_energy_balance_error"] < 0.01
    f_lo, f_hi = lo.history["force_N"], hi.history["force_N"]
    # weaker at every recorded strain past the start, ≈ 5 % at 2 % strain
    assert np.all(f_lo[2:] < f_hi[2:])
    assert f_lo[-1] < 0.98 * f_hi[-1]
    # the staple pieces (fibres 0 and 1: the cut centre fibre) take far less stress at μ = 0.1
    def staple_stress(r):
        with open(r.out_dir / "per_fibre.csv", newline="") as fh:
            rows = [row for row in csv.DictReader(fh)]
        last = max(int(row["record"]) for row in rows)
        return np.mean([float(row["mean_max_principal_stress_Pa"]) for row in rows
                        if int(row["record"]) == last and int(row["fibre_id"]) in (0, 1)])

    s_lo, s_hi = staple_stress(lo), staple_stress(hi)
    assert 0 < s_lo < 0.6 * s_hi
    assert hi.history["mean_normal_force_N"][-1] > 0
    assert hi.history["mean_friction_force_N"][-1] > lo.history["mean_friction_force_N"][-1]


def test_contact_free_scene_never_calls_the_contact_kernels(tmp_path, monkeypatch):
    from solver import contact as contact_mod
    from solver import node_contact as node_mod
    from solver._kernels import contact as kern
    from solver._kernels import contact_node as kern_node

    calls = {"n": 0, "built": 0}

    def counting(real):
        def f(*a):
            calls["n"] += 1
            return real(*a)
        return f

    for mod, names in ((kern, ("_pair_forces", "_pair_forces_par")),
                       (kern_node, ("_entry_forces", "_entry_forces_par"))):
        for name in names:
            monkeypatch.setattr(mod, name, counting(getattr(mod, name)))
    for mod, name in ((contact_mod, "BeamContact"), (node_mod, "NodeChainContact")):
        class Spy(getattr(mod, name)):
            def __init__(self, *a, **k):
                calls["built"] += 1
                super().__init__(*a, **k)

        monkeypatch.setattr(mod, name, Spy)
    res = run_scene(_tension(records=3, strain=0.005, mass_scaling=1e6), tmp_path / "free")
    assert res.status == "complete"
    assert calls == {"n": 0, "built": 0}
    assert "contact" not in " ".join(res.history)
    # the same scene with [contact] does build and call them (the spies work)
    res = run_scene(_tension(records=3, strain=0.005, mu=0.0, mass_scaling=1e6), tmp_path / "with")
    assert calls["built"] == 1 and calls["n"] > 0


def test_outputs_only_when_requested(tmp_path):
    out = tmp_path / "few"
    run_scene(_tension(records=3, strain=0.005, history=("force",)), out)
    names = {p.name for p in out.iterdir()}
    assert "per_fibre.csv" not in names and "diameter.csv" not in names and "frames" not in names
    with open(out / "history.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert "kinetic_J" not in header and "mean_max_principal_stress_Pa" not in header


def test_yarn_outputs_per_fibre_migration_diameter_frames(tmp_path):
    out = tmp_path / "all"
    # mass scaling 1e6: still quasi-static here (kinetic/internal 0.006), 3× fewer steps than 1e5
    res = run_scene(_tension(n=7, mu=0.3, strain=0.02, records=4, frames=2, mass_scaling=1e6,
                             history=("force", "energy", "contact", "diameter"),
                             fibres=("max_principal_stress", "friction", "normal_force", "migration")), out)
    assert res.status == "complete", res.diagnosis
    with open(out / "per_fibre.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 7 * 5  # 7 fibres x (4 records + the initial one)
    last = [r for r in rows if r["record"] == "4"]
    assert all(float(r["mean_max_principal_stress_Pa"]) > 0 for r in last)
    assert any(float(r["mean_normal_force_N"]) > 0 for r in last)
    assert all(np.isfinite(float(r["migration_factor_per_mm"])) for r in last)
    # dynamic migration on the frame records only (first and last here), NaN in between
    with_k = {r["record"] for r in rows if np.isfinite(float(r["migration_factor_per_mm"]))}
    assert with_k == {"0", "4"}
    # the centre fibre sits on the axis: it has the smallest mean position Ȳ
    y = [float(r["mean_fibre_position"]) for r in last]
    assert int(np.argmin(y)) == 0
    assert (out / "diameter.csv").exists()
    d = res.history["yarn_diameter_mean_um"]
    assert 20 < d[0] < 40  # centre + ring at ≈10.4 μm of 5 μm fibres: ≈ 31 μm across
    assert len(list((out / "frames").glob("frame_*.vtp"))) >= 2
    report = (out / "report.md").read_text()
    assert "final_fibres_above_strength_pct" in report
    assert "pairing = auto (node-chain)" in report  # what the default ran
    assert 0.0 <= res.summary["max_high_frequency_share"] < 0.5  # no chatter


def test_kill_and_resume_gives_the_uninterrupted_history(tmp_path):
    """A run hard-killed (os._exit, no clean-up) mid-way and resumed equals an uninterrupted run."""
    import subprocess
    import sys
    from pathlib import Path

    from solver.scene import scene_to_toml

    scene = _tension(mu=0.3, strain=0.006, records=6, history=("force", "energy", "contact"), mass_scaling=1e6) \
        .with_overrides({"output.checkpoint_minutes": 0.0})
    full = run_scene(scene, tmp_path / "full")
    toml = tmp_path / "scene.toml"
    toml.write_text(scene_to_toml(scene))
    part = tmp_path / "part"
    code = ("import os, sys; from solver.scenes import run_scene; "
            "run_scene(sys.argv[1], sys.argv[2], progress=lambda f: os._exit(9) if f > 0.5 else None)")
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-c", code, str(toml), str(part)], cwd=root, timeout=120,
                          env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert proc.returncode == 9
    rows = (part / "history.csv").read_text().splitlines()
    assert 2 < len(rows) < 10  # killed mid-way: the rows so far are on disk
    res = run_scene(None, part, resume=True)
    assert res.status == "complete"
    for k in ("time_s", "strain", "force_N", "kinetic_J", "mean_normal_force_N"):
        np.testing.assert_allclose(res.history[k], full.history[k], rtol=1e-12, atol=1e-300, err_msg=k)


@pytest.mark.parametrize("source", ["fibres", "model"])
def test_yarn_tension_from_a_fibre_csv_or_model_file(tmp_path, source):
    """A tracked/true fibre CSV (through ct2fibre.model) or a model.npz, from a dict scene."""
    from ct2fibre._shared.types import Fibre
    from ct2fibre.io import write_fibres_csv
    from ct2fibre.model import build_model, save_model

    z = np.linspace(0.0, 300.0, 31)
    fibres = [Fibre(0, np.column_stack([0 * z, 0 * z, z])),
              Fibre(1, np.column_stack([10.5 * np.cos(z / 400), 10.5 * np.sin(z / 400), z]))]
    if source == "fibres":
        write_fibres_csv(tmp_path / "fibres.csv", fibres)
        geometry = {"fibres": "fibres.csv", "fibre_radius_um": 5, "element_length_um": 25}
    else:
        save_model(tmp_path / "model.npz", build_model(fibres, element_length_um=25, radius_um=5))
        geometry = {"model": "model.npz"}
    d = {"geometry": geometry, "contact": {"friction": 0.3},
         "load": {"kind": "yarn-tension", "strain": 0.01, "mass_scaling": 1e5},
         "output": {"history": ["force"], "frames": 0, "records": 5, "renders": False}}
    res = run_scene(d, tmp_path / "out", base_dir=tmp_path)
    assert res.status == "complete", res.diagnosis
    assert res.summary["n_fibres"] == 2
    # two nearly straight fibres: slope close to 2 E A
    assert res.summary["initial_slope_N"] == pytest.approx(2 * 7.02e9 * math.pi * 25e-12, rel=0.1)


def test_yarn_tension_from_a_phantom(tmp_path):
    """``[geometry.phantom]``: the phantom's truth fibres (no volume rendered) through ct2fibre.model."""
    d = {"geometry": {"fibre_radius_um": 5, "element_length_um": 25,
                      "phantom": {"preset": "tiny", "seed": 0, "params": {"n_slices": 100}}},
         "contact": {"friction": 0.3},
         "load": {"kind": "yarn-tension", "strain": 0.003, "mass_scaling": 1e5},
         "output": {"history": ["force", "energy"], "frames": 0, "records": 3, "renders": False}}
    res = run_scene(d, tmp_path / "ph")
    assert res.status == "complete", res.diagnosis
    s = res.summary
    assert s["n_fibres"] >= 10  # the tiny preset has 14 fibres per section
    assert s["gauge_length_mm"] == pytest.approx(99 * 1.0e-3, rel=0.05)  # 100 slices of 1 μm
    assert s["final_force_N"] > 0
    # the quasi-static numbers are reported: wave transit time and a suggested mass scaling
    assert s["loading_to_transit_ratio"] == pytest.approx(
        s["loading_time_s"] / s["wave_transit_time_s"], rel=1e-12)
    assert s["quasi_static_mass_scaling"] >= 1.0
