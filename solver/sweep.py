"""Sweeps: many scenes as independent tasks on ``dask.distributed``.

A friction study, both end rotations, the SVE replicates or a user's ``[sweep]`` grid are lists of
``(label, Scene)`` tasks; :func:`run_tasks` submits each as one task (a whole ``run_scene`` in
``OUT/runs/<label>/``) to a :class:`distributed.LocalCluster` (one single-threaded worker process
per core by default) or to a running scheduler given by address, so a study that outgrows one
machine runs on a cluster unchanged — the workers must then see ``OUT`` on a shared file system.

Each task writes its own results folder as it goes, so a sweep interrupted half-way keeps its
finished runs; ``resume=True`` skips the complete ones and resumes the others from their
checkpoints.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import re
from collections.abc import Callable
from pathlib import Path

from ct2fibre._shared.atomic import atomic_write_text
from ct2fibre._shared.errors import InputError

from .scene import Scene

__all__ = ["expand_grid", "run_tasks", "task_label"]

logger = logging.getLogger(__name__)


def task_label(overrides: dict) -> str:
    """Folder-safe label of one grid point: ``friction-0.1_end_rotation-free``."""
    parts = []
    for k, v in overrides.items():
        parts.append(f"{k.split('.')[-1]}-{v}")
    lab = "_".join(parts) or "run"
    return re.sub(r"[^A-Za-z0-9_.+-]", "", lab)


def expand_grid(scene: Scene, grid: dict[str, tuple] | None = None) -> list[tuple[str, Scene, dict]]:
    """The Cartesian product of a ``[sweep]`` grid as ``(label, scene, overrides)`` tasks.

    Parameters
    ----------
    scene : Scene
        Base scene (its own ``sweep`` table is used when ``grid`` is None).
    grid : dict of str to sequence, optional
        Dotted key to values.

    Returns
    -------
    list of (str, Scene, dict)
    """
    grid = dict(scene.sweep if grid is None else grid)
    if not grid:
        raise InputError("the sweep grid is empty: add e.g. [sweep] \"contact.friction\" = [0.1, 0.3]")
    keys = list(grid)
    tasks = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        ov = dict(zip(keys, combo))
        tasks.append((task_label(ov), scene.with_overrides(ov), ov))
    labels = [t[0] for t in tasks]
    if len(set(labels)) != len(labels):
        raise InputError(f"sweep labels collide: {labels}")
    return tasks


def _run_one(scene: Scene, out_dir: str, resume: bool, n_threads: int | None = None):
    """Worker side of one task (module-level so dask can pickle it). ``n_threads``: numba
    threads for this task (a local cluster's share of the cores per worker; None: numba's)."""
    from .scenes import run_scene

    if n_threads is not None:
        import numba

        numba.set_num_threads(max(1, min(int(n_threads), numba.config.NUMBA_NUM_THREADS)))
    return run_scene(scene, out_dir, resume=resume)


def run_tasks(
    tasks: list[tuple[str, Scene, dict]],
    out_dir: str | os.PathLike,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list:
    """Run each task's scene in ``out_dir/runs/<label>`` as an independent dask task.

    Parameters
    ----------
    tasks : list of (label, Scene, overrides)
        From :func:`expand_grid` or a study builder.
    out_dir : str or PathLike
        The sweep's results folder (``runs/`` and ``sweep.json`` inside).
    scheduler : str, optional
        Address of a running ``dask.distributed`` scheduler (``tcp://host:8786``); default: a
        :class:`~distributed.LocalCluster` started for this sweep and closed after it.
    n_workers : int, optional
        Worker processes of the local cluster (default: min(tasks, CPU cores)).
    resume : bool
        Skip complete runs (read from their folders; no cluster is started when all are
        complete), resume the others from their checkpoints.
    progress : callable, optional
        ``progress(done, total)`` as tasks finish.

    Returns
    -------
    list of RunResult
        In the order of ``tasks``.
    """
    from distributed import Client, LocalCluster, as_completed

    from .scenes._driver import _result_from_folder, read_status

    out = Path(out_dir)
    runs = out / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    index = {"tasks": [{"label": lab, "overrides": ov, "folder": f"runs/{lab}"} for lab, _, ov in tasks]}
    atomic_write_text(out / "sweep.json", json.dumps(index, indent=2, default=str))

    jobs = []
    results: dict[str, object] = {}
    for lab, sc, _ in tasks:
        sub = runs / lab
        st = read_status(sub).get("status")
        if resume and st == "complete":
            results[lab] = _result_from_folder(sub)  # nothing to run: no worker needed
        elif resume and (sub / "checkpoint.npz").exists():
            jobs.append((lab, sc, str(sub), True))
        elif resume and st is None and sub.exists():
            # started but killed before its first checkpoint: start again
            for p in sorted(sub.rglob("*"), reverse=True):
                p.unlink() if p.is_file() else p.rmdir()
            jobs.append((lab, sc, str(sub), False))
        else:
            jobs.append((lab, sc, str(sub), False))

    if not jobs:
        logger.info("sweep: all %d runs already complete", len(tasks))
        return _ordered(tasks, results)
    n_workers = n_workers or max(1, min(len(jobs), os.cpu_count() or 1))
    cluster = None
    if scheduler:
        client = Client(scheduler)
        logger.info("sweep of %d tasks on scheduler %s", len(jobs), scheduler)
    else:
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
        logger.info("sweep of %d tasks on a LocalCluster of %d workers", len(jobs), n_workers)
    try:
        # each local worker gets its share of the cores for its numba threads (2 workers on 2
        # cores: 1 each, no oversubscription); a user's cluster keeps its own settings
        n_thr = None if scheduler else max(1, (os.cpu_count() or 1) // n_workers)
        futs = {client.submit(_run_one, sc, sub, rs, n_thr, pure=False, key=f"scene-{lab}-{os.getpid()}"): lab
                for lab, sc, sub, rs in jobs}
        done = 0
        for fut in as_completed(futs):
            lab = futs[fut]
            results[lab] = fut.result()
            done += 1
            logger.info("sweep task %s: %s (%d/%d)", lab, results[lab].status, done, len(jobs))
            if progress is not None:
                progress(done, len(jobs))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return _ordered(tasks, results)


def _ordered(tasks, results: dict) -> list:
    ordered = []
    for lab, _, _ in tasks:
        r = results[lab]
        r.label = lab
        ordered.append(r)
    return ordered
