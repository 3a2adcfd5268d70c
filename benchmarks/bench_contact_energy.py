"""Contact energy balance: node rules against group minima (``BeamContact(pairing=...)``).

Prints one table: the energy-balance error at the end of small contact runs (the regression
geometries of ``tests/solver/test_contact_energy.py``: a contact dragged over stepped radii,
two kinked chains sliding along each other) and, when scene files are given, of full scene
runs (yarn-tension scenes only, e.g. the tracked yarn, which stopped with the node rules), with the pairing
and the wall time per step.

Run:  /work/venv/bin/python benchmarks/bench_contact_energy.py [SCENE.toml ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "solver"))

from solver import SolverInstability  # noqa: E402
from test_contact_energy import drag_over_nodes, slide_kinked  # noqa: E402


def scene_row(path: str, pairing: str) -> tuple:
    from solver.scene import load_scene
    from solver.scenes import builder

    scene = load_scene(path).with_overrides({"contact.pairing": pairing})
    case = builder(scene.load.kind)(scene)
    sim = case.sim
    t0 = time.perf_counter()
    status = "complete"
    try:
        while sim.t < case.t_end_s * (1 - 1e-9):
            sim.step(500)
    except SolverInstability as exc:
        status = f"stopped ({str(exc).split(':')[0]})"
    wall = time.perf_counter() - t0
    e = sim.energies()
    return (Path(path).name, pairing, f"{case.strain_of_t(sim.t):.3f}", e["energy_balance_error"], status,
            1e3 * wall / max(sim.n_steps, 1))


def main(argv: list[str]) -> None:
    rows = []
    for pairing in ("nodes", "groups"):
        for mu in (0.0, 0.3):
            e, _ = drag_over_nodes("fibre", mu, pairing)
            rows.append(("drag over radius steps", pairing, f"mu {mu}", e["energy_balance_error"], "",
                         np.nan))
            e, _ = drag_over_nodes("element", mu, pairing)
            rows.append(("  same, element radii", pairing, f"mu {mu}", e["energy_balance_error"], "", np.nan))
            e, _ = slide_kinked(pairing, mu)
            rows.append(("kinked chains sliding", pairing, f"mu {mu}", e["energy_balance_error"], "",
                         np.nan))
    for path in argv:
        for pairing in ("nodes", "groups"):
            rows.append(scene_row(path, pairing))
    print(f"{'case':28s} {'pairing':8s} {'param':>8s} {'energy error':>13s} {'ms/step':>8s}  status")
    for name, pairing, param, err, status, ms in rows:
        ms_txt = "-" if not np.isfinite(ms) else f"{ms:.3f}"
        print(f"{name:28s} {pairing:8s} {param:>8s} {err:13.3g} {ms_txt:>8s}  {status}")


if __name__ == "__main__":
    main(sys.argv[1:])
