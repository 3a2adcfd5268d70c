"""Run reports: ``report.md`` with the numbers, matplotlib plots (PNG, Agg) and pyvista renders.

:func:`write_report` rebuilds everything from the files of a results folder (``history.csv``,
``per_fibre.csv``, ``diameter.csv``, ``frames/``), so it also works on a folder a killed run
left behind. :func:`write_sweep_report` overlays the runs of a sweep. :func:`render_fibres`
renders one frame off screen, coloured by stress; without a usable OpenGL (EGL/OSMesa) it logs a
warning and returns None (check :func:`rendering_available`).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ct2fibre._shared.atomic import atomic_path, atomic_write_text

from .output import read_csv_columns

__all__ = ["write_report", "write_sweep_report", "render_fibres", "rendering_available", "plot_curves"]

logger = logging.getLogger(__name__)

_GL_OK: bool | None = None
_PROBE = (
    "import pyvista as pv; pv.OFF_SCREEN = True; p = pv.Plotter(off_screen=True, window_size=(64, 48)); "
    "p.add_mesh(pv.Sphere()); img = p.screenshot(return_img=True); p.close(); "
    "import sys; sys.exit(0 if img.std() > 0 else 3)"
)


def _gl_env() -> dict:
    env = dict(os.environ)
    env.setdefault("PYVISTA_OFF_SCREEN", "true")
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    return env


def rendering_available() -> bool:
    """Whether pyvista can render off screen here (probed once in a subprocess, then cached).

    The probe runs in a child process because VTK may abort the process when no OpenGL driver
    is present (e.g. a bare machine without ``libegl1 libgl1-mesa-dri libgbm1``).
    """
    global _GL_OK
    if _GL_OK is None:
        try:
            r = subprocess.run([sys.executable, "-c", _PROBE], env=_gl_env(), capture_output=True, timeout=120)
            _GL_OK = r.returncode == 0
            if not _GL_OK:
                logger.warning("off-screen rendering unavailable (probe exit %s): %s", r.returncode,
                               r.stderr.decode(errors="replace").strip().splitlines()[-1:] or "")
        except (OSError, subprocess.TimeoutExpired) as exc:
            logger.warning("off-screen rendering unavailable: %s", exc)
            _GL_OK = False
    return _GL_OK


def render_fibres(
    frame_path: str | os.PathLike,
    png_path: str | os.PathLike,
    *,
    scalar: str = "max_principal_stress_Pa",
    clim: tuple[float, float] | None = None,
    title: str = "",
    window_size: tuple[int, int] = (900, 700),
    tube_radius_um: float | None = None,
) -> Path | None:
    """Render a ``.vtp`` frame off screen, fibres coloured by ``scalar``; write ``png_path`` atomically.

    Parameters
    ----------
    frame_path : str or PathLike
        A frame written by :func:`solver.output.write_frame` (coordinates in μm).
    png_path : str or PathLike
        Output PNG.
    scalar : str
        Cell array to colour by (stress in Pa is shown in MPa).
    clim : (float, float), optional
        Colour range in the scalar's unit (MPa for stresses).
    title : str
        Text in the upper left corner.
    window_size : (int, int)
        Image size in pixels.
    tube_radius_um : float, optional
        Draw fibres as tubes of this radius (μm); default: lines.

    Returns
    -------
    Path or None
        None (and a logged warning) when no OpenGL is available.
    """
    if not rendering_available():
        logger.warning("skipping render of %s: no off-screen OpenGL", frame_path)
        return None
    for k, v in _gl_env().items():
        os.environ.setdefault(k, v)
    import pyvista as pv

    pv.OFF_SCREEN = True
    mesh = pv.read(str(frame_path))
    label = scalar
    if scalar.endswith("_Pa") and scalar in mesh.cell_data:
        mesh.cell_data[scalar.replace("_Pa", "_MPa")] = mesh.cell_data[scalar] / 1e6
        label = scalar.replace("_Pa", "_MPa")
    geom = mesh.tube(radius=tube_radius_um) if tube_radius_um else mesh
    p = pv.Plotter(off_screen=True, window_size=list(window_size))
    p.set_background("white")
    p.add_mesh(geom, scalars=label if label in geom.cell_data or label in geom.point_data else None,
               cmap="turbo", clim=clim, line_width=2, render_lines_as_tubes=tube_radius_um is None,
               scalar_bar_args={"title": label.replace("_", " "), "color": "black", "vertical": True,
                                "position_x": 0.86, "position_y": 0.1, "height": 0.8, "width": 0.06})
    if title:
        p.add_text(title, font_size=10, color="black")
    p.camera_position = "xz"
    p.camera.azimuth = 30
    p.camera.elevation = 15
    p.reset_camera()
    png_path = Path(png_path)
    with atomic_path(png_path) as tmp:
        p.screenshot(str(tmp))
    p.close()
    return png_path


def plot_curves(png_path, curves: Sequence[tuple[np.ndarray, np.ndarray, str]], *, xlabel: str, ylabel: str,
                title: str = "", band: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
                hline: tuple[float, str] | None = None, xscale: float = 1.0) -> Path:
    """Line plot of ``(x, y, label)`` curves (optional shaded ``(x, lo, hi)`` bands), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    for x, lo, hi in band or []:
        ax.fill_between(np.asarray(x) * xscale, lo, hi, alpha=0.2)
    for x, y, lab in curves:
        ax.plot(np.asarray(x) * xscale, y, label=lab, lw=1.5)
    if hline is not None:
        ax.axhline(hline[0], color="k", ls="--", lw=1, label=hline[1])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    if any(lab for _, _, lab in curves) or hline is not None:
        ax.legend(fontsize=8)
    fig.tight_layout()
    png_path = Path(png_path)
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return png_path


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


_UNITS_NOTE = {
    "max_kinetic_internal_ratio": "kinetic/internal energy after the first 5 % of the run; < 0.05–0.1 is quasi-static",
    "max_energy_balance_error": "relative energy-balance error (solver's definition)",
    "initial_slope_N": "dF/dε over the first part of the curve",
    "added_mass_pct": "mass added by mass scaling, % of the physical mass",
    "max_high_frequency_share": "largest share of the kinetic energy alternating from step to step "
                                "(chatter; ≪ 0.5 expected, else lower dt_safety or raise [contact] damping_ratio)",
    "dt_safety_reductions": "times the energy guard lowered dt_safety to keep the projected energy-balance error "
                            "below 0.6 of the tolerance ([solver] energy_guard)",
    "final_dt_safety": "safety factor on the stable step at the end of the run",
    "projected_energy_balance_error": "energy-balance error projected to the end of the run at the last check "
                                      "(nan: the run was too short to project)",
    "wave_transit_time_s": "axial wave transit time L/c over the gauge length at this mass scaling",
    "loading_to_transit_ratio": "loading time / wave transit time; ≳ 100 for a quasi-static run",
    "quasi_static_mass_scaling": "largest mass scaling estimated to be quasi-static (1-2-5 rounded)",
    "max_force_imbalance_pct": "|top − bottom reaction| after the first 20 % of the run, % of the peak force "
                               "(inertia; a few % when quasi-static)",
}


def _sci(x: float) -> str:
    """1e7, 2e6, 1.5e8: a mass scaling as a TOML-ready number."""
    t = f"{x:.3g}"
    if "e" not in t:
        return t
    m, e = t.split("e")
    return f"{m}e{int(e)}"


def _quasi_static_lines(summary: dict) -> list[str]:
    """The kinetic/internal verdict; a prominent warning with a mass scaling to use when dynamic."""
    r = summary.get("max_kinetic_internal_ratio")
    if not (isinstance(r, float) and np.isfinite(r)):
        return []
    if r < 0.1:
        return [f"Quasi-static check: max kinetic/internal = {r:.3g} → quasi-static (kinetic energy small "
                "against internal energy).\n"]
    out = [f"> **WARNING — NOT quasi-static:** max kinetic/internal energy = {r:.3g} (> 0.1). Kinetic "
           "energy is a large share of the internal energy, so the forces include inertia and are not "
           "the static yarn response." + (
               f" The top and bottom reactions differ by up to {summary['max_force_imbalance_pct']:.3g} % of the "
               "peak force (the difference accelerates the yarn)."
               if isinstance(summary.get("max_force_imbalance_pct"), float) else "")]
    ms, qs = summary.get("mass_scaling"), summary.get("quasi_static_mass_scaling")
    tw, tl = summary.get("wave_transit_time_s"), summary.get("loading_time_s")
    if isinstance(qs, float) and isinstance(ms, (int, float)) and qs < ms:
        why = ""
        if isinstance(tw, float) and isinstance(tl, float):
            why = (f" (at mass scaling {_sci(ms)} an axial wave crosses the gauge length in {tw:.3g} s; the "
                   f"loading takes {tl:.3g} s = {tl / tw:.3g} transits, a quasi-static run needs ≳ 100; "
                   "the number of transits does not depend on the sample length)")
        out.append(f">\n> **Use `[load] mass_scaling = {_sci(qs)}`** or less{why}; the run then takes about "
                   f"{np.sqrt(ms / qs):.3g}× as many time steps. A lower `rate_mm_per_min` helps the same way.")
    else:
        n_tr = summary.get("loading_to_transit_ratio")
        more = (f" The loading already lasts {n_tr:.3g} axial wave transits: a high ratio only at the start is "
                "often a slack yarn tightening (internal energy still near zero) — see kinetic_internal_ratio.png."
                if isinstance(n_tr, float) and n_tr >= 100 else "")
        out.append(f">\n> Lower the mass scaling or the rate before reading the forces as static.{more}")
    return ["\n".join(out) + "\n"]


def _frame_table(out: Path) -> dict[str, np.ndarray] | None:
    p = out / "frames" / "frames.csv"
    if not p.exists():
        return None
    t = read_csv_columns(p)
    return t if len(t.get("frame", [])) else None


def _common_clim(frames: list[Path], scalar: str = "max_principal_stress_Pa") -> tuple[float, float] | None:
    """One colour range (MPa) for all rendered frames, so the pictures compare."""
    import pyvista as pv

    hi = 0.0
    for f in frames:
        m = pv.read(str(f))
        if scalar in m.cell_data and m.n_cells:
            hi = max(hi, float(np.nanmax(m.cell_data[scalar])) / 1e6)
    return (0.0, hi) if hi > 0 else None


def write_report(
    out_dir: str | os.PathLike,
    *,
    scene=None,
    status: str = "complete",
    diagnosis: str | None = None,
    summary: dict | None = None,
    strain_label: str = "strain",
    renders: bool | None = None,
) -> Path:
    """Write ``out_dir/report.md`` and its PNGs from the results folder's files.

    Parameters
    ----------
    out_dir : str or PathLike
        A results folder (``history.csv`` at least).
    scene : Scene, optional
        The scene (for its parameters and output choices).
    status : {"complete", "incomplete", "interrupted"}
        An incomplete run is marked INCOMPLETE with ``diagnosis`` at the top.
    diagnosis : str, optional
        Why the run stopped early.
    summary : dict, optional
        Numbers to tabulate.
    strain_label : str
        Label of the ``strain`` column in plots.
    renders : bool, optional
        Render frames at 0, 10, 20, 30 % strain (default: the scene's ``[output] renders``).

    Returns
    -------
    Path
        The report file.
    """
    out = Path(out_dir)
    summary = dict(summary or {})
    lines: list[str] = []
    title = scene.name if scene is not None else out.name
    kind = scene.load.kind if scene is not None else ""
    lines.append(f"# {title}: {kind} run report\n")
    if status == "complete":
        lines.append("**Status: COMPLETE**\n")
    elif status == "interrupted":
        lines.append(f"**Status: INCOMPLETE (interrupted)** — {diagnosis or ''}\n")
    else:
        lines.append(f"**Status: INCOMPLETE** — the solver stopped the run. Diagnosis: {diagnosis}\n")
        lines.append("Everything recorded up to the stop is kept in this folder.\n")
    qs_lines = _quasi_static_lines(dict(summary or {}))
    if qs_lines and "WARNING" in qs_lines[0]:
        lines += qs_lines  # prominently, under the status
    images: list[tuple[str, str]] = []
    hist = read_csv_columns(out / "history.csv") if (out / "history.csv").exists() else {}
    n = len(hist.get("time_s", []))
    lines.append(f"Recorded {n} history rows (`history.csv`).\n")

    if scene is not None:
        lines.append("## Scene\n")
        lines.append("| section | settings |\n| --- | --- |")
        for sec, body in scene.to_dict().items():
            if isinstance(body, dict):
                if sec == "contact" and body.get("pairing") == "auto":  # what "auto" ran
                    body = {**body, "pairing": f"auto ({scene.contact.pairing_for(scene.load.kind)})"}
                flat = ", ".join(f"{k} = {v}" for k, v in body.items() if not isinstance(v, dict))
                subs = "; ".join(f"[{sec}.{k}] " + ", ".join(f"{a} = {b}" for a, b in v.items())
                                 for k, v in body.items() if isinstance(v, dict))
                lines.append(f"| [{sec}] | {flat}{'; ' + subs if subs else ''} |")
        if scene.contact is None:
            lines.append("| [contact] | absent: no contact search |")
        lines.append("")

    if summary:
        lines.append("## Results\n")
        lines.append("| quantity | value | note |\n| --- | --- | --- |")
        for k, v in summary.items():
            if isinstance(v, (dict, list)):
                continue
            lines.append(f"| {k} | {_fmt(v)} | {_UNITS_NOTE.get(k, '')} |")
        if qs_lines:
            lines.append("")
            lines += qs_lines

    if n:
        s = hist["strain"]
        xl = strain_label
        images.append(("Force–strain", plot_curves(out / "force_strain.png", [(s, hist["force_N"], "top"),
                       (s, hist.get("force_bottom_N", np.full(n, np.nan)), "bottom")] if "force_bottom_N" in hist
                       else [(s, hist["force_N"], "")], xlabel=xl, ylabel="force_N (along the axis)",
                       title="Reaction force").name))
        if "kinetic_J" in hist:
            curves = [(s, hist[k], k) for k in ("kinetic_J", "internal_J", "external_work_J") if k in hist]
            images.append(("Energies", plot_curves(out / "energy.png", curves, xlabel=xl, ylabel="energy_J",
                                                   title="Energies").name))
        if "kinetic_internal_ratio" in hist:
            images.append(("Kinetic / internal energy", plot_curves(
                out / "kinetic_internal_ratio.png", [(s, hist["kinetic_internal_ratio"], "kinetic/internal")],
                xlabel=xl, ylabel="ratio", hline=(0.05, "5 %"), title="Quasi-static check").name))
        if "fibres_above_strength_pct" in hist:
            images.append(("Share of fibres above the strength", plot_curves(
                out / "fibres_above_strength.png", [(s, hist["fibres_above_strength_pct"], "")], xlabel=xl,
                ylabel="fibres above strength (%)", title="Fibres above the tensile strength").name))
        if "shear_stress_Pa" in hist:
            images.append(("Shear stress", plot_curves(
                out / "shear_stress.png", [(np.degrees(hist["shear_angle_rad"]), hist["shear_stress_Pa"] / 1e6, "")],
                xlabel="shear angle (deg)", ylabel="shear stress (MPa)", title="τ = F / (κ·A(t))").name))
        if "yarn_diameter_mean_um" in hist:
            images.append(("Yarn diameter", plot_curves(
                out / "yarn_diameter.png", [(s, hist["yarn_diameter_mean_um"], "mean"),
                                           (s, hist["yarn_diameter_mid_um"], "mid-length")],
                xlabel=xl, ylabel="diameter (μm)", title="Yarn diameter").name))

    per_path = out / "per_fibre.csv"
    if per_path.exists():
        per = read_csv_columns(per_path)
        if len(per.get("record", [])):
            rec = per["record"].astype(int)
            recs = np.unique(rec)
            strain = np.array([per["strain"][rec == r][0] for r in recs])
            for col, lab, fname, scale in (
                ("mean_max_principal_stress_Pa", "mean max principal stress per fibre (MPa)", "fibre_stress.png", 1e-6),
                ("mean_friction_force_N", "mean friction force per contact node (N)", "fibre_friction.png", 1.0),
                ("mean_normal_force_N", "mean normal force per contact node (N)", "fibre_normal.png", 1.0),
                ("migration_factor_per_mm", "migration factor K (1/mm)", "fibre_migration.png", 1.0),
            ):
                if col not in per:
                    continue
                vals = per[col] * scale
                # records with values (dynamic migration is computed on frames only)
                has = np.array([np.isfinite(vals[rec == r]).any() for r in recs])
                if not has.any():
                    continue
                rr, ss = recs[has], strain[has]
                med = np.array([np.nanmedian(vals[rec == r]) for r in rr])
                mean = np.array([np.nanmean(vals[rec == r]) for r in rr])
                lo = np.array([np.nanpercentile(vals[rec == r], 10) for r in rr])
                hi = np.array([np.nanpercentile(vals[rec == r], 90) for r in rr])
                hline = (scene.material.strength / 1e6, "strength") if (scene is not None and
                                                                          col.startswith("mean_max")) else None
                images.append((lab, plot_curves(out / fname, [(ss, mean, "mean over fibres"),
                                                              (ss, med, "median")],
                                                band=[(ss, lo, hi)], xlabel=strain_label, ylabel=lab,
                                                title=f"{lab} (band: 10–90 % of fibres)", hline=hline).name))

    dia_path = out / "diameter.csv"
    if dia_path.exists():
        dia = read_csv_columns(dia_path)
        if len(dia.get("record", [])):
            rec = dia["record"].astype(int)
            recs = np.unique(rec)
            pick = recs[np.unique(np.linspace(0, len(recs) - 1, min(5, len(recs))).astype(int))]
            curves = [(dia["z_um"][rec == r] / 1e3, dia["diameter_um"][rec == r],
                       f"strain {dia['strain'][rec == r][0]:.3f}") for r in pick]
            images.append(("Diameter along the yarn", plot_curves(out / "diameter_profile.png", curves,
                                                                   xlabel="z (mm)", ylabel="diameter (μm)",
                                                                   title="Yarn diameter along z").name))

    do_render = renders if renders is not None else (scene.output.renders if scene is not None else True)
    ft = _frame_table(out)
    if do_render and ft is not None:
        targets = [0.0, 0.1, 0.2, 0.3]
        smax = float(np.nanmax(ft["strain"]))
        picks = []
        for st in targets:
            if st > smax + 1e-6 and st > 0:
                continue
            j = int(np.argmin(np.abs(ft["strain"] - st)))
            if j not in [p for p, _ in picks]:
                picks.append((j, st))
        clim = _common_clim([out / "frames" / str(ft["file"][j]) for j, _ in picks]) if picks else None
        rendered = []
        for j, st in picks:
            png = render_fibres(out / "frames" / str(ft["file"][j]), out / f"render_{int(round(st * 100)):02d}.png",
                                title=f"{strain_label} = {ft['strain'][j]:.3f}", clim=clim)
            if png is None:
                lines.append("\n(Renders skipped: no off-screen OpenGL on this machine.)\n")
                break
            rendered.append((j, png))
            images.append((f"Fibres coloured by max principal stress at {strain_label} {ft['strain'][j]:.3f}",
                           png.name))

    if images:
        lines.append("## Plots\n")
        for cap, name in images:
            lines.append(f"### {cap}\n\n![{cap}]({name})\n")
    files = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
    lines.append("## Files\n")
    lines.append(", ".join(f"`{f}`" for f in files) + (", `frames/`" if (out / "frames").exists() else "") + "\n")
    return atomic_write_text(out / "report.md", "\n".join(lines))


def write_sweep_report(out_dir: str | os.PathLike, results: list, *, title: str, scene=None,
                       extra_curves: list | None = None, extra_lines: list[str] | None = None) -> Path:
    """Write ``out_dir/report.md`` for a sweep: a table of the runs and overlaid force–strain curves.

    Parameters
    ----------
    out_dir : str or PathLike
    results : list of RunResult
        The sweep's runs (each has ``label``, ``status``, ``history``, ``summary``, ``out_dir``).
    title : str
    scene : Scene, optional
    extra_curves : list of (png name, caption, curves, xlabel, ylabel), optional
        Further overlays (e.g. the replicate-averaged shear stress).
    extra_lines : list of str, optional
        Markdown lines added after the table.
    """
    out = Path(out_dir)
    lines = [f"# {title}\n"]
    bad = [r for r in results if r.status != "complete"]
    lines.append("**Status: COMPLETE**\n" if not bad else
                 f"**Status: INCOMPLETE** — {len(bad)} of {len(results)} runs did not complete: " +
                 "; ".join(f"{r.label}: {r.status} ({r.diagnosis})" for r in bad) + "\n")
    keys = []
    for r in results:
        for k, v in r.summary.items():
            if k not in keys and isinstance(v, (int, float)) and not isinstance(v, bool) and k in (
                    "friction", "peak_force_N", "final_force_N", "initial_slope_N", "max_kinetic_internal_ratio",
                    "final_fibres_above_strength_pct", "max_shear_stress_Pa", "final_shear_stress_Pa",
                    "wall_time_s", "n_steps"):
                keys.append(k)
    lines.append("| run | status | " + " | ".join(keys) + " |")
    lines.append("| --- | --- | " + " | ".join("---" for _ in keys) + " |")
    for r in results:
        rel = os.path.relpath(r.out_dir, out)
        lines.append(f"| [{r.label}]({rel}/report.md) | {r.status} | " +
                     " | ".join(_fmt(r.summary.get(k, "")) for k in keys) + " |")
    lines.append("")
    lines += extra_lines or []
    curves = [(r.history["strain"], r.history["force_N"], r.label) for r in results if len(r.history.get("strain", []))]
    if curves:
        png = plot_curves(out / "force_strain_overlay.png", curves, xlabel="strain", ylabel="force_N",
                          title=title)
        lines.append(f"## Force–strain\n\n![force–strain]({png.name})\n")
    for name, cap, cv, xl, yl in extra_curves or []:
        png = plot_curves(out / name, cv, xlabel=xl, ylabel=yl, title=cap)
        lines.append(f"## {cap}\n\n![{cap}]({png.name})\n")
    return atomic_write_text(out / "report.md", "\n".join(lines))
