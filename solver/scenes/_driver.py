"""The run loop shared by every load kind: records, frames, checkpoints, resume, report.

A load builder returns a :class:`LoadCase` (the assembled :class:`solver.Simulation` plus what to
measure); :func:`run_case` advances it record by record and writes the results folder:

``RESULTS/``
    ``scene.toml`` (the validated scene, paths absolute), ``run.json`` (status), ``history.csv``,
    ``per_fibre.csv`` and ``diameter.csv`` when requested, ``frames/frame_NNNN.vtp`` +
    ``frames/frames.csv``, ``checkpoint.npz``, ``report.md`` with ``*.png``.

Rows are appended and flushed as they are computed; a checkpoint (``sim.get_state()`` + the
number of rows of each table) is written atomically every ``[output] checkpoint_minutes`` of wall
time and at the end. ``resume=True`` rebuilds the case from ``RESULTS/scene.toml``, restores the
checkpoint, cuts the tables back to the checkpoint's rows, and continues: the integrator replays
the same steps, so the resumed history equals the uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ct2fibre._shared.atomic import atomic_write_text
from ct2fibre._shared.errors import InputError, file_error

from ..output import CsvAppender, load_checkpoint, read_csv_columns, save_checkpoint, write_frame
from ..scene import Scene, load_scene, scene_to_toml

__all__ = ["LoadCase", "RunResult", "run_case", "read_status"]

logger = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.npz"
STATUS = "run.json"


@dataclass
class LoadCase:
    """What one load kind assembled: the simulation and how to measure it.

    Attributes
    ----------
    kind : str
        The load kind.
    sim : solver.Simulation
    t_end_s : float
        Simulated time of the run.
    strain_of_t : callable
        ``strain_of_t(t) -> float``: the nominal strain (or shear angle in rad for sve-shear)
        the load has applied at time t.
    history_columns : list of str
        Columns of ``history.csv`` (the first three are ``time_s,strain,force_N``).
    history_row : callable
        ``history_row() -> dict`` at the current state.
    per_fibre_columns, per_fibre_rows
        Columns and callable for ``per_fibre.csv`` (None: not requested);
        ``per_fibre_rows(at_frame)`` is told whether the record is also a frame (costly
        per-fibre outputs such as dynamic migration are computed on frames only).
    diameter_columns, diameter_rows
        Columns and callable for ``diameter.csv`` (None: not requested).
    frame : callable
        ``frame() -> dict(points_m=, elements=, cell_data=, point_data=)``.
    summary : callable
        ``summary(history: dict of arrays) -> dict`` of report numbers.
    strain_label : str
        Axis label for plots.
    frame_strains : list of float
        Strains at which frames must exist (the report renders them).
    """

    kind: str
    sim: Any
    t_end_s: float
    strain_of_t: Callable[[float], float]
    history_columns: list[str]
    history_row: Callable[[], dict]
    frame: Callable[[], dict]
    summary: Callable[[dict], dict]
    per_fibre_columns: list[str] | None = None
    per_fibre_rows: Callable[[bool], dict] | None = None
    diameter_columns: list[str] | None = None
    diameter_rows: Callable[[], dict] | None = None
    strain_label: str = "strain"
    frame_strains: list[float] = field(default_factory=list)
    info: dict = field(default_factory=dict)


@dataclass
class RunResult:
    """Outcome of :func:`solver.scenes.run_scene`.

    Attributes
    ----------
    out_dir : Path
    status : str
        ``"complete"``, ``"incomplete"`` (stopped by :class:`solver.SolverInstability`) or
        ``"interrupted"``; a sweep is complete when all its runs are.
    history : dict of str to ndarray
        ``history.csv`` columns (for a sweep: empty; see ``runs``).
    report_path : Path
    diagnosis : str or None
    runs : list of RunResult
        The runs of a sweep (empty for a single run).
    summary : dict
        Report numbers.
    """

    out_dir: Path
    status: str
    history: dict[str, np.ndarray]
    report_path: Path
    diagnosis: str | None = None
    runs: list["RunResult"] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    label: str = ""


def read_status(out_dir: str | Path) -> dict:
    """``run.json`` of a results folder ({} when absent)."""
    p = Path(out_dir) / STATUS
    if not p.exists():
        return {}
    return json.loads(p.read_text(encoding="utf-8"))


def _write_status(out_dir: Path, **kw) -> None:
    d = read_status(out_dir)
    d.update(kw)
    atomic_write_text(out_dir / STATUS, json.dumps(d, indent=2, default=float))


def _scene_hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _advance(sim, t_target: float, chunk: int, on_chunk: Callable[[], None]) -> None:
    """Step ``sim`` until ``sim.t`` reaches ``t_target`` (the last step may pass it by < dt)."""
    while True:
        remaining = t_target - sim.t
        if remaining <= 1e-12 * max(1.0, abs(t_target)) or remaining <= 1e-9 * sim.dt:
            return
        n = int(math.ceil(remaining / sim.dt - 1e-9))
        sim.step(max(1, min(chunk, n)))
        on_chunk()


def _frame_records(t_rec: np.ndarray, strain: np.ndarray, n_frames: int, targets: list[float]) -> set[int]:
    n = len(t_rec) - 1
    if n_frames <= 0:
        return set()
    recs = set(np.unique(np.round(np.linspace(0, n, max(n_frames, 2) if n_frames > 1 else 1)).astype(int)))
    if n_frames == 1:
        recs = {0}
    for s in targets:
        if s <= strain[-1] + 1e-12:
            recs.add(int(np.argmin(np.abs(strain - s))))
    return recs


def run_case(
    scene: Scene,
    build: Callable[[Scene], LoadCase],
    out_dir: str | Path,
    *,
    resume: bool = False,
    progress: Callable[[float], None] | None = None,
    interrupt_after_records: int | None = None,
    on_record: Callable[[dict], None] | None = None,
) -> RunResult:
    """Run one load case into ``out_dir`` (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The validated scene (ignored on resume: ``out_dir/scene.toml`` is used).
    build : callable
        ``build(scene) -> LoadCase``.
    out_dir : str or Path
        Results folder; must be new or empty unless ``resume``.
    resume : bool
        Continue from ``out_dir/checkpoint.npz``.
    progress : callable, optional
        ``progress(fraction)`` after each record (the CLI draws a bar with it).
    interrupt_after_records : int, optional
        Testing aid: raise KeyboardInterrupt after this many records of this session.
    on_record : callable, optional
        ``on_record(dict)`` after each record: ``strain`` (and ``strain_label``), ``energy_balance_error``,
        ``projected_energy_balance_error`` (NaN until projected), ``dt_safety`` and
        ``dt_safety_reductions`` (the energy guard's).

    Returns
    -------
    RunResult
    """
    from .. import SolverInstability
    from ..report import write_report

    out = Path(out_dir)
    if resume:
        scene_file = out / "scene.toml"
        if not scene_file.exists():
            raise file_error(out, "not a results folder of `solver run` (no scene.toml): cannot resume")
        status = read_status(out)
        if status.get("status") == "complete":
            logger.info("%s: run already complete, nothing to resume", out)
            return _result_from_folder(out)
        scene = load_scene(scene_file)
        ckpt = load_checkpoint(out / CHECKPOINT)
        if ckpt["run"]["scene_hash"] != _scene_hash(scene_file.read_text(encoding="utf-8")):
            raise file_error(scene_file, "changed since the checkpoint was written: cannot resume")
    else:
        if out.exists() and any(out.iterdir()):
            raise file_error(out, "results folder exists and is not empty; choose a new folder or --resume it")
        out.mkdir(parents=True, exist_ok=True)
        text = scene_to_toml(scene)
        atomic_write_text(out / "scene.toml", text)
        ckpt = None

    case = build(scene)
    sim = case.sim
    if sim.end_time_s is None:
        sim.end_time_s = case.t_end_s  # (the energy guard's projection)
    n_rec = scene.output.records
    t_rec = np.linspace(0.0, case.t_end_s, n_rec + 1)
    strain_rec = np.array([case.strain_of_t(t) for t in t_rec])
    frame_set = _frame_records(t_rec, strain_rec, scene.output.frames, case.frame_strains)

    if ckpt is None:
        k0, n_frames_done, wall_before = 0, 0, 0.0
        hist = CsvAppender(out / "history.csv", case.history_columns)
        per = CsvAppender(out / "per_fibre.csv", case.per_fibre_columns) if case.per_fibre_columns else None
        dia = CsvAppender(out / "diameter.csv", case.diameter_columns) if case.diameter_columns else None
        fidx = CsvAppender(out / "frames" / "frames.csv", ["frame", "record", "time_s", "strain", "file"]) \
            if frame_set else None
        _write_status(out, status="running", kind=scene.load.kind, name=scene.name, diagnosis=None)
    else:
        run = ckpt["run"]
        sim.set_state(ckpt["sim"])
        k0, n_frames_done, wall_before = int(run["next_record"]), int(run["frames"]), float(run["wall_s"])
        hist = CsvAppender(out / "history.csv", case.history_columns, resume_rows=int(run["history_rows"]))
        per = CsvAppender(out / "per_fibre.csv", case.per_fibre_columns, resume_rows=int(run["per_fibre_rows"])) \
            if case.per_fibre_columns else None
        dia = CsvAppender(out / "diameter.csv", case.diameter_columns, resume_rows=int(run["diameter_rows"])) \
            if case.diameter_columns else None
        fidx = CsvAppender(out / "frames" / "frames.csv", ["frame", "record", "time_s", "strain", "file"],
                           resume_rows=n_frames_done) if frame_set else None
        for p in (out / "frames").glob("frame_*.vtp"):
            if int(p.stem.split("_")[1]) >= n_frames_done:
                p.unlink()
        _write_status(out, status="running", diagnosis=None)
        logger.info("resuming %s at record %d/%d (t = %.4g s)", out, k0, n_rec, sim.t)

    tables = [t for t in (hist, per, dia, fidx) if t is not None]
    ckpt_every_s = scene.output.checkpoint_minutes * 60.0
    t_start = time.monotonic()
    last_ckpt = [time.monotonic()]
    next_record = [k0]
    frames_done = [n_frames_done]

    def checkpoint() -> None:
        for t in tables:
            t.sync()
        state = {
            "sim": sim.get_state(),
            "run": {
                "next_record": next_record[0],
                "history_rows": hist.n_rows,
                "per_fibre_rows": per.n_rows if per else 0,
                "diameter_rows": dia.n_rows if dia else 0,
                "frames": frames_done[0],
                "wall_s": wall_before + time.monotonic() - t_start,
                "scene_hash": _scene_hash((out / "scene.toml").read_text(encoding="utf-8")),
            },
        }
        save_checkpoint(out / CHECKPOINT, state)
        last_ckpt[0] = time.monotonic()

    def maybe_checkpoint() -> None:
        if time.monotonic() - last_ckpt[0] >= ckpt_every_s and ckpt_every_s > 0:
            checkpoint()

    status, diagnosis = "complete", None
    chunk = max(1, scene.solver.check_every)
    done_this_session = 0
    try:
        if ckpt is None:
            checkpoint()  # a run killed before its first periodic checkpoint can still resume
        for k in range(k0, n_rec + 1):
            _advance(sim, t_rec[k], chunk, maybe_checkpoint)
            row = case.history_row()
            hist.append(row)
            if per is not None:
                rows = case.per_fibre_rows(k in frame_set)
                per.append_block({"record": k, "time_s": sim.t, "strain": row["strain"], **rows})
            if dia is not None:
                rows = case.diameter_rows()
                dia.append_block({"record": k, "time_s": sim.t, "strain": row["strain"], **rows})
            if k in frame_set:
                fr = case.frame()
                name = f"frame_{frames_done[0]:04d}.vtp"
                write_frame(out / "frames" / name, fr["points_m"], fr["elements"],
                            cell_data=fr.get("cell_data"), point_data=fr.get("point_data"),
                            field_data={"time_s": sim.t, "strain": row["strain"]})
                fidx.append({"frame": frames_done[0], "record": k, "time_s": sim.t,
                             "strain": row["strain"], "file": name})
                frames_done[0] += 1
            next_record[0] = k + 1
            if ckpt_every_s == 0 or k == n_rec:
                checkpoint()
            else:
                maybe_checkpoint()
            if progress is not None:
                progress((k + 1) / (n_rec + 1))
            if on_record is not None:
                on_record({"strain": float(row["strain"]), "strain_label": case.strain_label,
                           "energy_balance_error": float(sim.energies()["energy_balance_error"]),
                           "projected_energy_balance_error": float(sim.projected_energy_balance_error),
                           "dt_safety": float(sim.dt_safety), "dt_safety_reductions": int(sim.dt_safety_reductions)})
            done_this_session += 1
            if interrupt_after_records is not None and done_this_session >= interrupt_after_records:
                raise KeyboardInterrupt
    except SolverInstability as exc:
        status = "incomplete"
        diagnosis = f"{exc} (diagnosis: {getattr(exc, 'diagnosis', '')}; suggested dt: " \
                    f"{getattr(exc, 'suggested_dt_s', None)}; t = {getattr(exc, 't', sim.t)} s, " \
                    f"step {getattr(exc, 'n_steps', sim.n_steps)})"
        logger.error("run stopped by a solver instability: %s", diagnosis)
    except KeyboardInterrupt:
        status = "interrupted"
        diagnosis = "interrupted by the user; resume with `solver run --resume RESULTS`"
        for t in tables:
            t.close()
        _finish(out, scene, case, status, diagnosis, wall_before + time.monotonic() - t_start)
        raise
    finally:
        for t in tables:
            t.close()
    return _finish(out, scene, case, status, diagnosis, wall_before + time.monotonic() - t_start,
                   write_report=write_report)


def _finish(out: Path, scene: Scene, case: LoadCase, status: str, diagnosis: str | None, wall_s: float,
            write_report=None) -> RunResult:
    if write_report is None:
        from ..report import write_report
    hist = read_csv_columns(out / "history.csv")
    summary: dict = {}
    try:
        summary = case.summary(hist) if len(hist.get("time_s", [])) else {}
    except Exception as exc:  # a summary must never lose the run's files
        logger.warning("could not summarise the history: %s", exc)
    summary["wall_time_s"] = wall_s
    summary["n_steps"] = int(case.sim.n_steps)
    summary["dt_s"] = float(case.sim.dt)
    summary["max_high_frequency_share"] = float(case.sim.max_high_frequency_share)
    summary["dt_safety_reductions"] = int(case.sim.dt_safety_reductions)
    summary["final_dt_safety"] = float(case.sim.dt_safety)
    summary["projected_energy_balance_error"] = float(case.sim.projected_energy_balance_error)
    summary.update(case.info)
    _write_status(out, status=status, diagnosis=diagnosis, summary=summary)
    report = write_report(out, scene=scene, status=status, diagnosis=diagnosis, summary=summary,
                          strain_label=case.strain_label)
    return RunResult(out_dir=out, status=status, history=hist, report_path=report, diagnosis=diagnosis,
                     summary=summary, label=scene.name)


def _result_from_folder(out: Path) -> RunResult:
    st = read_status(out)
    hist = read_csv_columns(out / "history.csv") if (out / "history.csv").exists() else {}
    return RunResult(out_dir=out, status=st.get("status", "unknown"), history=hist,
                     report_path=out / "report.md", diagnosis=st.get("diagnosis"),
                     summary=st.get("summary", {}), label=st.get("name", out.name))
