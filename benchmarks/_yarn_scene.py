"""The benchmarks' ring-spun yarn scene (15 μm elements, μ 0.3, restricted ends, 100 records)."""

from __future__ import annotations

from solver.scene import scene_from_dict
from solver.scenes._geometry import scene_geometry
from solver.scenes.yarn_tension import build_tension


def ring_spun_case(mm: float, rate_mm_per_min: float = 100.0, *, contact: dict | None = None, solver: dict | None = None):
    """Build the yarn-tension LoadCase of a ``mm`` long ring-spun yarn to 30 % at mass scaling 1e9.

    ``contact``: the ``[contact]`` table (None: no contact); ``solver``: the ``[solver]`` table
    (``check_every`` 50 unless given).
    """
    d = {"name": "bench", "geometry": {"element_length_um": 15, "phantom": {
        "preset": "ring-spun", "seed": 0, "params": {"n_slices": int(round(mm * 1000 / 0.81147))}}},
        "load": {"kind": "yarn-tension", "end_rotation": "restricted", "strain": 0.3,
                 "rate_mm_per_min": rate_mm_per_min, "mass_scaling": 1e9},
        "output": {"history": ["force", "energy"], "frames": 0, "records": 100, "renders": False},
        "solver": {"check_every": 50, **(solver or {})}}
    if contact is not None:
        d["contact"] = contact
    scene = scene_from_dict(d)
    return build_tension(scene, scene_geometry(scene))


def run_to_marks(case, marks, on_mark) -> str:
    """Step ``case`` in chunks of 50 steps until the last of ``marks`` (strains, ascending) or the
    end; call ``on_mark(k)`` when strain ``marks[k]`` is passed. Returns "" or where a stop came."""
    sim = case.sim
    sim.end_time_s = case.t_end_s
    k = 0
    try:
        while sim.t < case.t_end_s and k < len(marks):
            sim.step(50)
            if case.strain_of_t(sim.t) >= marks[k] - 1e-9:
                on_mark(k)
                k += 1
    except Exception as exc:  # a stop: report where
        return f"stopped at {100 * case.strain_of_t(sim.t):.1f} %: {str(exc)[:60]}"
    return ""
