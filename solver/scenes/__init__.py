"""Scene runners, one module per load kind, and :func:`run_scene`, the entry point.

Load kinds (``[load] kind``):

- ``yarn-tension`` (:mod:`.yarn_tension`): a yarn between two reference points (seed 000);
- ``friction-study`` (:mod:`.friction_study`): yarn tension at several μ, a dask sweep;
- ``sve-shear`` (:mod:`.sve_shear`): picture-frame shear of statistical volume elements (seed 002);
- ``fibre-tension`` (:mod:`.fibre_tension`): one fibre, recovers E1;
- ``bundle-tension`` (:mod:`.bundle_tension`): an ideal helical bundle against the ideal-yarn slope.

A scene with a ``[sweep]`` grid, a friction study and an SVE study with ``replicates > 1`` run as
sweeps (:mod:`solver.sweep`): each grid point in ``RESULTS/runs/<label>/`` and a sweep report in
``RESULTS/report.md``.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path

from ct2fibre._shared.atomic import atomic_write_text
from ct2fibre._shared.errors import InputError, file_error

from ..scene import Scene, load_scene, scene_from_dict, scene_to_toml
from ._driver import LoadCase, RunResult, read_status, run_case

__all__ = ["run_scene", "RunResult", "LoadCase", "BUILDERS", "builder"]

logger = logging.getLogger(__name__)


def builder(kind: str) -> Callable[[Scene], LoadCase]:
    """The ``build(scene) -> LoadCase`` function of a single-run load kind."""
    if kind == "yarn-tension":
        from .yarn_tension import build
    elif kind == "fibre-tension":
        from .fibre_tension import build
    elif kind == "bundle-tension":
        from .bundle_tension import build
    elif kind == "sve-shear":
        from .sve_shear import build
    else:
        raise InputError(f"[load] kind = {kind!r} is not a single-run kind")
    return build


BUILDERS = ("yarn-tension", "fibre-tension", "bundle-tension", "sve-shear")


def _is_sweep(scene: Scene) -> bool:
    return bool(scene.sweep) or scene.load.kind == "friction-study" or (
        scene.load.kind == "sve-shear" and scene.geometry.sve is not None and scene.geometry.sve.replicates > 1)


def run_scene(
    scene_or_path: Scene | str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    resume: bool = False,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: Callable[[float], None] | None = None,
    base_dir: str | os.PathLike | None = None,
    on_record: Callable[[dict], None] | None = None,
) -> RunResult:
    """Run a scene (or a sweep of scenes) into a results folder.

    Parameters
    ----------
    scene_or_path : Scene, dict in the TOML layout, or path to a scene ``.toml``
        Ignored when ``resume`` (the folder's own ``scene.toml`` is used); may be None then.
    out_dir : str or PathLike
        Results folder: new or empty, or an earlier run's folder with ``resume=True``.
    resume : bool
        Continue an interrupted run from its last checkpoint (complete runs are left as they are).
    scheduler : str, optional
        ``dask.distributed`` scheduler address for sweeps (default: a LocalCluster).
    n_workers : int, optional
        Local-cluster workers for sweeps.
    progress : callable, optional
        ``progress(fraction)`` as the run (or the sweep) advances.
    base_dir : str or PathLike, optional
        Folder that relative file paths of a dict scene refer to (default the working folder).
    on_record : callable, optional
        ``on_record(dict)`` after each record of a single run (not a sweep), with ``strain``,
        ``strain_label``, ``energy_balance_error``, ``projected_energy_balance_error`` (NaN until
        projected), ``dt_safety`` and ``dt_safety_reductions`` (the CLI shows them beside its bar).

    Returns
    -------
    RunResult
        ``status`` is ``"complete"``, ``"incomplete"`` (SolverInstability: the report says why) or
        ``"interrupted"``; ``history`` holds ``history.csv``'s columns; ``runs`` a sweep's runs.

    Examples
    --------
    >>> from solver.scenes import run_scene                      # doctest: +SKIP
    >>> res = run_scene("examples/fibre_tension.toml", "out")    # doctest: +SKIP
    >>> res.status, res.summary["E1_recovered_Pa"]               # doctest: +SKIP
    >>> run_scene({"geometry": {"model": "model/model.npz"}, "contact": {"friction": 0.3},
    ...            "load": {"kind": "yarn-tension", "end_rotation": "free"}}, "out2")  # doctest: +SKIP
    """
    out = Path(out_dir)
    if resume:
        if not (out / "scene.toml").exists():
            raise file_error(out, "not a results folder of `solver run` (no scene.toml): cannot resume")
        scene = load_scene(out / "scene.toml")
    else:
        if scene_or_path is None:
            raise InputError("give a scene (file or Scene) to run, or resume=True with an existing results folder")
        if isinstance(scene_or_path, Scene):
            scene = scene_or_path
        elif isinstance(scene_or_path, dict):
            scene = scene_from_dict(scene_or_path, base_dir=base_dir or ".")
        else:
            scene = load_scene(scene_or_path)
    if _is_sweep(scene):
        return _run_sweep(scene, out, resume=resume, scheduler=scheduler, n_workers=n_workers, progress=progress)
    return run_case(scene, builder(scene.load.kind), out, resume=resume, progress=progress, on_record=on_record)


def _sweep_tasks(scene: Scene):
    from ..sweep import expand_grid

    if scene.sweep:
        base = scene
        tasks = expand_grid(scene)
        if scene.load.kind == "friction-study":
            from .friction_study import tasks as ft

            tasks = [(f"{lab}_{l2}", s2, {**ov, **o2}) for lab, s, ov in tasks for l2, s2, o2 in ft(s)]
        return base, tasks
    if scene.load.kind == "friction-study":
        from .friction_study import tasks as ft

        return scene, ft(scene)
    from .sve_shear import replicate_tasks

    return scene, replicate_tasks(scene)


def _run_sweep(scene: Scene, out: Path, *, resume: bool, scheduler, n_workers, progress) -> RunResult:
    from ..report import write_sweep_report
    from ..sweep import run_tasks

    if not resume:
        if out.exists() and any(out.iterdir()):
            raise file_error(out, "results folder exists and is not empty; choose a new folder or --resume it")
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "scene.toml", scene_to_toml(scene))
    base, tasks = _sweep_tasks(scene)
    prog = (lambda d, n: progress(d / n)) if progress else None
    results = run_tasks(tasks, out, scheduler=scheduler, n_workers=n_workers, resume=resume, progress=prog)
    status = "complete" if all(r.status == "complete" for r in results) else "incomplete"
    if scene.load.kind == "friction-study":
        from .friction_study import report

        rep = report(out, scene, results)
    elif scene.load.kind == "sve-shear":
        from .sve_shear import replicate_report

        rep = replicate_report(out, scene, results)
    else:
        rep = write_sweep_report(out, results, title=f"{scene.name}: sweep of {', '.join(scene.sweep)}", scene=scene)
    diag = "; ".join(f"{r.label}: {r.diagnosis}" for r in results if r.status != "complete") or None
    atomic_write_text(out / "run.json", json.dumps({"status": status, "kind": "sweep", "name": scene.name,
                                                    "diagnosis": diag}, indent=2))
    return RunResult(out_dir=out, status=status, history={}, report_path=rep, diagnosis=diag, runs=results,
                     label=scene.name, summary={"n_runs": len(results)})
