"""``yarn-tension``: stretch a yarn (or any fibre set) between two reference points (seed 000).

Set-up (REFERENCE.md, *Yarn tension*): the fibre ends on the bottom and top faces are
kinematically coupled to one reference point each; the bottom point is fixed, the top one moves
along the yarn axis at ``rate_mm_per_min`` (constant rate with a smooth start) to ``strain``.
``end_rotation = "restricted"`` clamps the rotations of both points (the yarn twists tighter),
``"free"`` leaves them free (the yarn untwists). Mass scaling defaults to the study's 1e9; the
history reports the kinetic/internal energy ratio so a user sees whether the run was
quasi-static.

Outputs (only what ``[output]`` names is computed):

- ``history.csv``: ``time_s, strain, force_N`` (reaction along the axis at the top point) and
  ``force_bottom_N``; ``energy`` adds the energy terms and ``kinetic_internal_ratio``;
  ``moment`` the reaction moment about the axis; ``contact`` the yarn's mean normal and friction
  force per contact node; ``diameter`` the mean yarn diameter; ``fibres = [max_principal_stress]``
  adds the yarn mean and ``fibres_above_strength_pct``.
- ``per_fibre.csv`` (one row per fibre and record): mean and max of the element maximum
  principal stress; mean friction and normal force per contact node (the study's definition:
  the fibre's total over its nodes with normal force > 0, divided by their number); Hearle's
  migration parameters on the current shape (dynamic migration), on frame records only (NaN
  on the others).
- ``diameter.csv``: yarn diameter in ``[output] diameter_bins`` slices along the axis.
"""

from __future__ import annotations

import logging

import numpy as np

from ..scene import Scene
from ._common import (contact_providers, initial_slope, norm_rows, per_fibre_max, per_fibre_mean,
                      quasi_static_check, scene_material, simulation_kwargs)
from ._driver import LoadCase
from ._geometry import BeamGeometry, scene_geometry

__all__ = ["build", "build_tension", "yarn_diameter_profile"]

logger = logging.getLogger(__name__)

#: Per-fibre columns of dynamic migration (the migration CSV's Hearle parameters).
_MIGRATION_COLUMNS = ("mean_fibre_position", "rms_deviation", "migration_intensity_per_mm", "migration_factor_per_mm")

#: Strains the report renders (those up to the scene's strain).
RENDER_STRAINS = (0.0, 0.1, 0.2, 0.3)


def yarn_diameter_profile(x_m: np.ndarray, axis: np.ndarray, z0_m: float, z1_m: float, n_bins: int):
    """Yarn diameter in slices along the axis from node positions.

    In each of ``n_bins`` equal slices between ``z0_m`` and ``z1_m`` (positions along ``axis``)
    the yarn centre is the mean of the nodes in the slice and the diameter is
    ``D = 2·√2·r_rms``, with r_rms the root-mean-square distance of the nodes from the centre —
    exact for fibres filling a circle uniformly, and less sensitive to a few hair fibres than
    the largest distance.

    Parameters
    ----------
    x_m : (N, 3) float64
        Node positions (m).
    axis : (3,) float64
        Unit yarn axis.
    z0_m, z1_m : float
        Slice range along the axis (m).
    n_bins : int
        Number of slices.

    Returns
    -------
    z_m : (n_bins,) float64
        Slice centres along the axis.
    diameter_m : (n_bins,) float64
        NaN where a slice holds fewer than 3 nodes.
    centre_m : (n_bins, 3) float64
        Slice centres (mean node position).
    count : (n_bins,) int64
    """
    z = x_m @ axis
    edges = np.linspace(z0_m, z1_m, n_bins + 1)
    b = np.clip(np.searchsorted(edges, z, side="right") - 1, 0, n_bins - 1)
    inside = (z >= z0_m - 1e-12) & (z <= z1_m + 1e-12)
    b, xs = b[inside], x_m[inside]
    cnt = np.bincount(b, minlength=n_bins)
    centre = np.stack([np.bincount(b, weights=xs[:, j], minlength=n_bins) for j in range(3)], axis=1)
    centre = centre / np.maximum(cnt, 1)[:, None]
    d = xs - centre[b]
    d = d - np.outer(d @ axis, axis)
    r2 = np.bincount(b, weights=(d * d).sum(axis=1), minlength=n_bins) / np.maximum(cnt, 1)
    diam = np.where(cnt >= 3, 2 * np.sqrt(2) * np.sqrt(r2), np.nan)
    return 0.5 * (edges[:-1] + edges[1:]), diam, centre, cnt


def _migration_fn():
    from ct2fibre._shared.types import Fibre
    from ct2fibre.migration import analyse_migration, yarn_from_fibres

    return analyse_migration, yarn_from_fibres, Fibre


def _axis_frame(axis: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose rows are e1, e2, axis (so ``x @ R.T`` has the axis as z).

    The identity for the z axis, so a scan's frame (and its pixel grid) is kept.
    """
    a = axis / np.linalg.norm(axis)
    t = np.array([0.0, 1.0, 0.0]) if abs(a[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = np.cross(t, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(a, e1), a])


def build_tension(scene: Scene, geo: BeamGeometry | None = None) -> LoadCase:
    """Assemble the tension simulation for ``scene`` (``yarn-tension``, ``fibre-tension``, ``bundle-tension``).

    Parameters
    ----------
    scene : Scene
    geo : BeamGeometry, optional
        Geometry to use instead of the scene's ``[geometry]`` source.

    Returns
    -------
    LoadCase
    """
    from .. import BeamSystem, ReferencePoint, Simulation, SmoothRamp

    geo = scene_geometry(scene) if geo is None else geo
    mat = scene_material(scene)
    system = BeamSystem.from_arrays(geo.nodes_m, geo.elements, geo.radius_m, mat, element_fibre=geo.element_fibre)
    axis = geo.axis / np.linalg.norm(geo.axis)
    L = geo.length_m
    ld = scene.load
    stretch_m = ld.strain * L
    t_end = stretch_m / ld.rate_m_per_s
    ramp = SmoothRamp(vector_m=tuple(axis * stretch_m), duration_s=t_end, kind="rate")
    rot = ld.end_rotation
    bottom = ReferencePoint(geo.bottom_nodes, rotation=rot, fixed=True)
    top = ReferencePoint(geo.top_nodes, rotation=rot, displacement=ramp)
    providers = contact_providers(scene, t_end)
    contact = providers[0] if providers else None
    sim = Simulation(system, bcs=[bottom, top], providers=providers, **simulation_kwargs(scene))

    out = scene.output
    want_stress = "max_principal_stress" in out.fibres
    want_fric = "friction" in out.fibres
    want_normal = "normal_force" in out.fibres
    want_mig = "migration" in out.fibres
    F = geo.n_fibres
    node_fibre = geo.node_fibre
    strength = scene.material.strength
    mig_fn = _migration_fn() if want_mig else None
    mig_opts = {"step_um": out.migration_step_um, "pixel_um": out.migration_pixel_um,
                "smooth_um": out.migration_smooth_um}

    def strain_of_t(t: float) -> float:
        return float(np.asarray(ramp(t), float) @ axis) / L

    energy_keys = list(sim.energies().keys()) if "energy" in out.history else []
    cols = ["time_s", "strain", "force_N", "force_bottom_N", "top_displacement_m"]
    if "moment" in out.history:
        cols += ["moment_axis_Nm", "moment_bottom_axis_Nm"]
    cols += energy_keys
    if want_stress:
        cols += ["mean_max_principal_stress_Pa", "fibres_above_strength_pct"]
    if "contact" in out.history:
        cols += ["n_contact_nodes", "mean_normal_force_N", "mean_friction_force_N"]
    if "diameter" in out.history:
        cols += ["yarn_diameter_mean_um", "yarn_diameter_mid_um"]

    def top_z() -> float:
        return geo.z_top_m + float(np.asarray(ramp(sim.t), float) @ axis)

    def contact_fields():
        o = contact.outputs()
        nf = norm_rows(o["normal_force_N"])
        ff = norm_rows(o["friction_force_N"]) if "friction_force_N" in o else np.zeros_like(nf)
        return nf, ff

    def history_row() -> dict:
        f_top, m_top = sim.reaction(top)
        f_bot, m_bot = sim.reaction(bottom)
        u = float(np.asarray(ramp(sim.t), float) @ axis)
        row = {"time_s": sim.t, "strain": u / L, "force_N": float(np.asarray(f_top) @ axis),
               "force_bottom_N": -float(np.asarray(f_bot) @ axis), "top_displacement_m": u}
        if "moment" in out.history:
            row["moment_axis_Nm"] = float(np.asarray(m_top) @ axis)
            row["moment_bottom_axis_Nm"] = -float(np.asarray(m_bot) @ axis)
        if energy_keys:
            e = sim.energies()
            row.update({k: float(e.get(k, np.nan)) for k in energy_keys})
        if want_stress:
            s = sim.element_results()["max_principal_stress_Pa"]
            row["mean_max_principal_stress_Pa"] = float(np.nanmean(per_fibre_mean(s, geo.element_fibre, F)))
            row["fibres_above_strength_pct"] = 100.0 * float(np.mean(per_fibre_max(s, geo.element_fibre, F) > strength))
        if "contact" in out.history:
            nf, ff = contact_fields()
            inc = nf > 0
            n = int(inc.sum())
            row["n_contact_nodes"] = n
            row["mean_normal_force_N"] = float(nf[inc].sum() / n) if n else 0.0
            row["mean_friction_force_N"] = float(ff[inc].sum() / n) if n else 0.0
        if "diameter" in out.history:
            _, d, _, _ = yarn_diameter_profile(sim.x, axis, geo.z_bottom_m, top_z(), out.diameter_bins)
            row["yarn_diameter_mean_um"] = float(np.nanmean(d) * 1e6) if np.isfinite(d).any() else float("nan")
            mid = d[len(d) // 2]
            row["yarn_diameter_mid_um"] = float(mid * 1e6)
        return row

    fcols = None
    if out.fibres:
        fcols = ["record", "time_s", "strain", "fibre_id"]
        if want_stress:
            fcols += ["mean_max_principal_stress_Pa", "max_max_principal_stress_Pa"]
        if want_fric or want_normal:
            fcols += ["n_contact_nodes"]
        if want_fric:
            fcols += ["mean_friction_force_N"]
        if want_normal:
            fcols += ["mean_normal_force_N"]
        if want_mig:
            fcols += list(_MIGRATION_COLUMNS)

    def per_fibre_rows(at_frame: bool = True) -> dict:
        rows: dict = {"fibre_id": geo.fibre_ids}
        if want_stress:
            s = sim.element_results()["max_principal_stress_Pa"]
            rows["mean_max_principal_stress_Pa"] = per_fibre_mean(s, geo.element_fibre, F)
            rows["max_max_principal_stress_Pa"] = per_fibre_max(s, geo.element_fibre, F)
        if want_fric or want_normal:
            nf, ff = contact_fields()
            inc = nf > 0
            n = np.bincount(node_fibre[inc], minlength=F)
            rows["n_contact_nodes"] = n
            with np.errstate(invalid="ignore", divide="ignore"):
                if want_fric:
                    rows["mean_friction_force_N"] = np.where(
                        n > 0, np.bincount(node_fibre[inc], weights=ff[inc], minlength=F) / np.maximum(n, 1), 0.0)
                if want_normal:
                    rows["mean_normal_force_N"] = np.where(
                        n > 0, np.bincount(node_fibre[inc], weights=nf[inc], minlength=F) / np.maximum(n, 1), 0.0)
        if want_mig:  # on frames only: it paints the yarn into slices (≈ 1 min per frame at study scale)
            rows.update(_dynamic_migration(mig_fn, sim.x, geo, axis, mig_opts, top_z()) if at_frame else
                        {c: np.full(F, np.nan) for c in _MIGRATION_COLUMNS})
        return rows

    dcols = ["record", "time_s", "strain", "z_um", "diameter_um", "n_nodes"] if "diameter" in out.history else None

    def diameter_rows() -> dict:
        z, d, _, cnt = yarn_diameter_profile(sim.x, axis, geo.z_bottom_m, top_z(), out.diameter_bins)
        return {"z_um": z * 1e6, "diameter_um": d * 1e6, "n_nodes": cnt}

    fibre_index = geo.element_fibre
    fibre_id_el = geo.fibre_ids[geo.element_fibre]

    def frame() -> dict:
        er = sim.element_results()
        return {
            "points_m": np.array(sim.x),
            "elements": geo.elements,
            "cell_data": {"max_principal_stress_Pa": er["max_principal_stress_Pa"],
                          "axial_force_N": er["axial_force_N"],
                          "fibre_index": fibre_index, "fibre_id": fibre_id_el},
            "point_data": {"displacement_um": (np.asarray(sim.x) - geo.nodes_m) * 1e6},
        }

    EA = np.pi * geo.radius_m**2 * mat.E1_Pa

    def summary(h: dict) -> dict:
        s, f = h["strain"], h["force_N"]
        smax = float(np.nanmax(s)) if len(s) else 0.0
        d = {
            "final_strain": float(s[-1]),
            "peak_force_N": float(np.nanmax(f)),
            "final_force_N": float(f[-1]),
            "initial_slope_N": initial_slope(s, f, x_max=max(0.02, 0.1 * smax)),
            "n_fibres": F,
            "n_nodes": int(len(geo.nodes_m)),
            "n_elements": int(len(geo.elements)),
            "gauge_length_mm": L * 1e3,
            "rate_mm_per_min": ld.rate_mm_per_min,
            "end_rotation": rot,
            "mass_scaling": ld.mass_scaling,
            "rotary_inertia_scaling": scene.solver.rotary_inertia_scaling,
            "friction": scene.contact.friction if scene.contact else None,
        }
        if "kinetic_internal_ratio" in h:
            k = h["kinetic_internal_ratio"]
            late = s > 0.05 * smax
            d["max_kinetic_internal_ratio"] = float(np.nanmax(k[late])) if late.any() else float("nan")
        d.update(quasi_static_check(L, t_end, mat.E1_Pa, mat.density_kg_m3, ld.mass_scaling))
        # inertia shows directly as top and bottom reactions that differ (their difference
        # accelerates the yarn); after the first 20 % of the run, relative to the peak force
        fb, late20 = h["force_bottom_N"], s > 0.2 * smax
        peak = float(np.nanmax(np.abs(f))) if len(f) else 0.0
        if late20.any() and peak > 0:
            d["max_force_imbalance_pct"] = 100.0 * float(np.nanmax(np.abs(f[late20] - fb[late20]))) / peak
        if "energy_balance_error" in h:
            d["max_energy_balance_error"] = float(np.nanmax(np.abs(h["energy_balance_error"])))
        if "added_mass_pct" in h:
            d["added_mass_pct"] = float(h["added_mass_pct"][-1])
        if "fibres_above_strength_pct" in h:
            d["final_fibres_above_strength_pct"] = float(h["fibres_above_strength_pct"][-1])
        if "mean_max_principal_stress_Pa" in h:
            d["final_mean_max_principal_stress_MPa"] = float(h["mean_max_principal_stress_Pa"][-1]) / 1e6
        for col in ("mean_normal_force_N", "mean_friction_force_N", "n_contact_nodes"):
            if col in h:
                d[f"final_{col}"] = float(h[col][-1])
        if "yarn_diameter_mean_um" in h and np.isfinite(h["yarn_diameter_mean_um"][0]):
            d0, d1 = float(h["yarn_diameter_mean_um"][0]), float(h["yarn_diameter_mean_um"][-1])
            d.update(initial_yarn_diameter_um=d0, final_yarn_diameter_um=d1,
                     yarn_diameter_change_pct=100.0 * (d1 - d0) / d0)
        if want_mig:
            with np.errstate(all="ignore"):
                k0 = _dynamic_migration(mig_fn, geo.nodes_m, geo, axis, mig_opts, geo.z_top_m)
                k1 = _dynamic_migration(mig_fn, sim.x, geo, axis, mig_opts, top_z())
            d["initial_mean_migration_factor_per_mm"] = float(np.nanmean(k0["migration_factor_per_mm"])) \
                if np.isfinite(k0["migration_factor_per_mm"]).any() else float("nan")
            d["final_mean_migration_factor_per_mm"] = float(np.nanmean(k1["migration_factor_per_mm"])) \
                if np.isfinite(k1["migration_factor_per_mm"]).any() else float("nan")
        d["sum_EA_N"] = float(np.sum(per_fibre_mean(EA, geo.element_fibre, F)))
        return d

    return LoadCase(
        kind=scene.load.kind, sim=sim, t_end_s=t_end, strain_of_t=strain_of_t,
        history_columns=cols, history_row=history_row, frame=frame, summary=summary,
        per_fibre_columns=fcols, per_fibre_rows=per_fibre_rows if fcols else None,
        diameter_columns=dcols, diameter_rows=diameter_rows if dcols else None,
        frame_strains=[s for s in RENDER_STRAINS if s <= ld.strain + 1e-9],
        info={"geometry_meta": {k: v for k, v in geo.meta.items() if k != "helix_angle_rad"}},
    )


def _dynamic_migration(fn, x_m, geo: BeamGeometry, axis, opts: dict, z_top_m: float) -> dict:
    """Hearle's Ȳ, D, I, K of every fibre on the current shape (dynamic migration).

    The same code and definitions as the ``ct2fibre migration`` stage on a scan: the node
    positions (μm, yarn axis as z) are the fibre centrelines, resampled every
    ``migration_step_um`` along z like the tracked points of a scan
    (:func:`ct2fibre.migration.analyse_migration` with ``step_um``); the yarn centre and radius
    R come from :func:`ct2fibre.migration.yarn_from_fibres`, which paints the fibre sections
    into slices and measures them as ``ct2fibre centreline`` measures a scan (trimmed centroid,
    radius holding 95 % of the fibre area, optional smoothing along z). The slices span the gauge
    length between the end faces (``geo.z_bottom_m`` … ``z_top_m`` along the axis), the field of
    view of a scan of the yarn: nodes pushed past an end face are not observations.
    """
    analyse, yarn_from_fibres, Fibre = fn
    R = _axis_frame(axis)
    x_um = (np.asarray(x_m) @ R.T) * 1e6
    start = geo.fibre_node_start
    step = opts["step_um"]
    nan = np.full(geo.n_fibres, np.nan)
    empty = {"mean_fibre_position": nan, "rms_deviation": nan, "migration_intensity_per_mm": nan,
             "migration_factor_per_mm": nan}
    z_lo = max(float(x_um[:, 2].min()), geo.z_bottom_m * 1e6)  # axis-frame z = position along the axis
    z_hi = min(float(x_um[:, 2].max()), z_top_m * 1e6)
    # and inside the end-face nodes themselves: tracked ends sit a fraction of a voxel apart
    # around a face, and a plane below most of them would hold only a few fibres' sections
    # (a bogus yarn centre that smoothing then spreads along z)
    if geo.bottom_nodes.size:
        z_lo = max(z_lo, float(x_um[geo.bottom_nodes, 2].max()))
    if geo.top_nodes.size:
        z_hi = min(z_hi, float(x_um[geo.top_nodes, 2].min()))
    z_planes = np.arange(np.ceil(z_lo / step) * step, z_hi, step)  # slices inside the fibres' span
    if z_planes.size < 2:
        return empty
    rad_um = np.bincount(geo.element_fibre, weights=geo.radius_m, minlength=geo.n_fibres) \
        / np.maximum(np.bincount(geo.element_fibre, minlength=geo.n_fibres), 1) * 1e6
    yarn = yarn_from_fibres(x_um, start, rad_um, z_planes, pixel_um=opts["pixel_um"],
                            smooth_um=opts["smooth_um"] or None)
    if yarn.valid.sum() < 2:
        return empty
    fibres = [Fibre(int(geo.fibre_ids[f]), x_um[start[f]:start[f + 1]]) for f in range(geo.n_fibres)]
    h = analyse(fibres, yarn, step_um=step)
    return {"mean_fibre_position": h.mean_fibre_position, "rms_deviation": h.rms_deviation,
            "migration_intensity_per_mm": h.migration_intensity_per_mm,
            "migration_factor_per_mm": h.migration_factor_per_mm}


def build(scene: Scene) -> LoadCase:
    """Builder of the ``yarn-tension`` kind."""
    return build_tension(scene)
