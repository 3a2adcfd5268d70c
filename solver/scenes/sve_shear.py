"""``sve-shear``: picture-frame shear of statistical volume elements of curved fibres (seed 002).

Set-up (REFERENCE.md, *Statistical volume element shear*; our reading of seed 002, Fig. 1):

- The SVE holds curved fibres running along z, with normally distributed diameters
  (7.41 ± 0.315 μm), fibre volume content 55 %, a square cross-section of side
  a = ``side_length_radii`` mean radii and length κ·a along the fibres
  (:func:`solver.scenes._sve_fibres.make_sve_fibres`).
- Four rigid walls parallel to the fibres bound the cross-section as a hinged picture frame;
  the corner O at the origin is fixed, the opposite corner C moves outward along the diagonal
  at ``velocity_pct_diag_per_ms`` % of the diagonal per ms, so the frame shears to angle β:
  the sides turn to u₁ = (cos β/2, sin β/2), u₂ = (sin β/2, cos β/2) and the area falls to
  a²·cos β (the fibre volume content rises). Walls are frictionless node-to-surface penalty
  contacts (:class:`ShearFrame`).
- Fibre ends are tied to the frame: each end node follows the frame's affine map
  (x, y) = X₁u₁ + X₂u₂ through a stiff tie spring (fibres that leave the SVE through a side wall
  are tied to that wall, ends on the z faces are held transversally), and the end rotations
  are fixed.
- An initial tensile stress ``initial_stress_MPa`` (seed: 40 MPa, ~1 % of the strength) is put
  into every element by shortening its rest length by σ₀/E₁ (the ends are tied, so it stays).
- Beam-to-beam contact with μ = ``[contact] friction`` (seed: 0.24).
- Output: the force F on the walls at the fixed corner along the diagonal, and the shear
  stress τ = F / (κ·A(t)) with A(t) = a²·cos β the current cross-section area (seed 002,
  Eq. 1), against the shear angle β. Five replicates (``replicates``, seeds seed … seed+4) run
  as a sweep; the sweep report averages τ(β) over them and smooths it (moving average).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ct2fibre._shared.errors import InputError

from ..scene import Scene
from ._common import contact_providers, norm_rows, scene_material, simulation_kwargs
from ._driver import LoadCase
from ._geometry import BeamGeometry, _from_model, _polylines_to_geometry

__all__ = ["build", "ShearFrame", "frame_kinematics", "replicate_tasks", "replicate_report", "average_curves"]

logger = logging.getLogger(__name__)


def frame_kinematics(a_m: float, velocity_m_s: float, ramp_s: float = 0.0):
    """Shear angle of the picture frame over time for a corner moving at (smoothly reached) constant speed.

    The moving corner's distance from the fixed one is 2a·cos(π/4 − β/2), so after a travel d
    β = 2·(π/4 − arccos(cos(π/4) + d / 2a)). The corner speed rises linearly from 0 to
    ``velocity_m_s`` over ``ramp_s`` (d = v t² / 2 t_r), then stays constant (d = v (t − t_r/2)):
    no velocity jump at the start.

    Returns
    -------
    beta_of_t : callable
        t (s) → β (rad).
    t_of_beta : callable
        β (rad) → t (s) (on the constant-speed part; exact for β past the ramp).
    """
    c45 = math.cos(math.pi / 4)
    tr = float(ramp_s)

    def travel(t: float) -> float:
        t = max(t, 0.0)
        if t < tr:
            return velocity_m_s * t * t / (2 * tr)
        return velocity_m_s * (t - 0.5 * tr)

    def beta_of_t(t: float) -> float:
        c = min(1.0, c45 + travel(t) / (2 * a_m))
        return 2 * (math.pi / 4 - math.acos(c))

    def t_of_beta(beta: float) -> float:
        return 2 * a_m * (math.cos(math.pi / 4 - beta / 2) - c45) / velocity_m_s + 0.5 * tr

    return beta_of_t, t_of_beta


def _frame_axes(beta: float) -> tuple[np.ndarray, np.ndarray]:
    h = 0.5 * beta
    return np.array([math.cos(h), math.sin(h)]), np.array([math.sin(h), math.cos(h)])


class ShearFrame:
    """Picture-frame walls and end ties of an SVE as one force provider (frictionless walls).

    Parameters
    ----------
    a_m : float
        Side of the square cross-section at β = 0 (m); the frame spans [0, a]² in (x, y).
    beta_of_t : callable
        Shear angle β(t) in rad.
    tie_nodes : (T,) int array
        Nodes tied to the frame (fibre ends); they follow (x, y) = X₁u₁ + X₂u₂, z fixed.
    wall_of_tie : (T,) int array
        Wall a tie belongs to (0: y = 0 side, 1: x = 0 side, 2: x = a side, 3: y = a side,
        -1: an end on a z face), for the force measured at the fixed corner.
    node_radius_m : (N,) float array
        Contact radius of each node.
    wall_stiffness_N_m, tie_stiffness_N_m : float
        Penalty stiffness per node.
    tie_damping_ratio : float
        Damping of the tie springs (fraction of critical per node).
    name : str
    reference_m : (N, 3) float array, optional
        Reference positions the ties map (default the system's ``x0``); an initial stress is
        put in by building the fibres shorter than these.

    Notes
    -----
    Walls 0 (side OA) and 1 (side OB) meet at the fixed corner O; walls 2 (AC) and 3 (BC) at
    the moving corner C. ``fixed_corner_force_N`` is the force the fibres exert on walls 0 and 1
    (contact + ties), projected on the diagonal (positive when the fibres push the walls apart).
    Energies: ``frame_elastic_J`` (stored in the penalty and tie springs now) and
    ``frame_motion_J`` (minus the work the frame has done on the fibres, minus the stored part),
    so their sum is minus the frame's work, as the energy balance expects.
    The cost per step is O(N) numpy work (4 half-plane tests per node).
    """

    def __init__(self, a_m: float, beta_of_t, tie_nodes, wall_of_tie, node_radius_m, *,
                 wall_stiffness_N_m: float, tie_stiffness_N_m: float, tie_damping_ratio: float = 0.1,
                 name: str = "frame", reference_m=None) -> None:
        self.name = name
        self.reference_m = None if reference_m is None else np.asarray(reference_m, np.float64)
        self.a = float(a_m)
        self.beta_of_t = beta_of_t
        self.tie_nodes = np.asarray(tie_nodes, np.int64)
        self.wall_of_tie = np.asarray(wall_of_tie, np.int64)
        self.r = np.asarray(node_radius_m, np.float64)
        self.kw = float(wall_stiffness_N_m)
        self.kt = float(tie_stiffness_N_m)
        self.zeta = float(tie_damping_ratio)
        self._work = 0.0
        self._elastic = 0.0
        self._elastic0 = None
        self._f_prev = None
        self._x_prev = None
        self.fixed_corner_force_N = 0.0
        self.wall_contact_nodes = 0

    def prepare(self, system, node_mass_kg: np.ndarray) -> None:
        self.X0 = np.array(system.x0 if self.reference_m is None else self.reference_m, np.float64)
        self.m = np.asarray(node_mass_kg, np.float64)
        mt = self.m[self.tie_nodes]
        self.ct = 2 * self.zeta * np.sqrt(self.kt * mt)
        # energy stored in the ties at the start (an initial stress): part of the initial energy
        d = np.asarray(system.x0, np.float64)[self.tie_nodes] - self.targets(0.0)
        self._elastic0 = self._elastic = 0.5 * self.kt * float(np.sum(d * d))

    def stable_dt(self) -> float:
        k = self.kw + self.kt
        return float(2.0 * np.sqrt(self.m.min() / k) * 0.5)

    def targets(self, t: float) -> np.ndarray:
        """(T, 3) tie targets at time t."""
        u1, u2 = _frame_axes(self.beta_of_t(t))
        X = self.X0[self.tie_nodes]
        out = np.empty_like(X)
        out[:, 0] = X[:, 0] * u1[0] + X[:, 1] * u2[0]
        out[:, 1] = X[:, 0] * u1[1] + X[:, 1] * u2[1]
        out[:, 2] = X[:, 2]
        return out

    def add_forces(self, t, dt, x, v, f, m) -> None:
        fp = np.zeros_like(x)
        beta = self.beta_of_t(t)
        u1, u2 = _frame_axes(beta)
        a = self.a
        n1 = np.array([-u1[1], u1[0]])  # inward normal of side OA (wall 0)
        n2 = np.array([u2[1], -u2[0]])  # inward normal of side OB (wall 1)
        walls = ((np.zeros(2), n1), (np.zeros(2), n2), (a * u1, -n2), (a * u2, -n1))
        xy = x[:, :2]
        diag = np.array([1.0, 1.0]) / math.sqrt(2.0)
        fc = 0.0
        el = 0.0
        ncon = 0
        for w, (p, n) in enumerate(walls):
            g = (xy - p) @ n - self.r
            hit = np.flatnonzero(g < 0)
            if hit.size == 0:
                continue
            ncon += hit.size
            fn = -self.kw * g[hit]
            fv = np.outer(fn, n)
            fp[hit, :2] += fv
            el += 0.5 * self.kw * float(g[hit] @ g[hit])
            if w < 2:
                fc += float(fv.sum(axis=0) @ diag)
        tgt = self.targets(t)
        # target velocity by finite difference of the (smooth) frame motion
        h = max(dt, 1e-12)
        vt = (self.targets(t + h) - tgt) / h
        tn = self.tie_nodes
        d = x[tn] - tgt
        ft = -self.kt * d - self.ct[:, None] * (v[tn] - vt)
        np.add.at(fp, tn, ft)
        el += 0.5 * self.kt * float(np.sum(d * d))
        at_o = self.wall_of_tie < 2
        at_o &= self.wall_of_tie >= 0
        if at_o.any():
            fc += float(ft[at_o, :2].sum(axis=0) @ diag)
        f += fp
        # work over the step just taken, trapezoidal: ½(f_{n-1} + f_n)·(x_n − x_{n-1}), the same as
        # f_n centred at v_{n-1/2} and v_{n+1/2} (as the beam-beam and wall contacts book it);
        # exact for a penalty spring on a resting wall, where f_{n-1}·Δx drifts by ½kΣΔx²
        if self._f_prev is not None:
            self._work += 0.5 * float(np.sum((self._f_prev + fp) * (x - self._x_prev)))
        self._f_prev = fp
        self._x_prev = np.array(x, np.float64)
        self._elastic = el
        self.fixed_corner_force_N = fc
        self.wall_contact_nodes = ncon

    def energies(self) -> dict[str, float]:
        # stored now, and minus the frame's work on the fibres less what was stored at the start
        # (the initial tie stretch of an initial stress is part of the initial energy)
        e0 = self._elastic0 or 0.0
        return {f"{self.name}_elastic_J": self._elastic, f"{self.name}_motion_J": -self._work - self._elastic + e0}

    def outputs(self) -> dict[str, np.ndarray]:
        return {"fixed_corner_force_N": np.array(self.fixed_corner_force_N),
                "wall_contact_nodes": np.array(self.wall_contact_nodes)}

    def get_state(self) -> dict:
        d = {"work": self._work, "elastic": self._elastic, "force": self.fixed_corner_force_N,
             "ncon": self.wall_contact_nodes, "elastic0": -1.0 if self._elastic0 is None else self._elastic0}
        if self._f_prev is not None:
            d.update(f_prev=self._f_prev.copy(), x_prev=self._x_prev.copy())
        return d

    def set_state(self, d: dict) -> None:
        self._work = float(d["work"])
        self._elastic = float(d["elastic"])
        self.fixed_corner_force_N = float(d["force"])
        self.wall_contact_nodes = int(d["ncon"])
        e0 = float(d.get("elastic0", -1.0))
        self._elastic0 = None if e0 < 0 else e0
        if "f_prev" in d:
            self._f_prev = np.array(d["f_prev"], np.float64)
            self._x_prev = np.array(d["x_prev"], np.float64)


class _TieMotion:
    """Prescribed displacement of one tied fibre end: pre-stretch ramp, then the frame's shear map."""

    def __init__(self, X_m, x_rest_m, beta_of_t, t_pre_s):
        self.X = np.asarray(X_m, np.float64)
        self.pre = self.X - np.asarray(x_rest_m, np.float64)
        self.beta_of_t = beta_of_t
        self.t_pre = float(t_pre_s)

    def __call__(self, t: float) -> np.ndarray:
        if self.t_pre > 0 and t < self.t_pre:
            s = t / self.t_pre
            return self.pre * (s * s * (3 - 2 * s))
        u1, u2 = _frame_axes(self.beta_of_t(t))
        X = self.X
        return self.pre + np.array([X[0] * (u1[0] - 1) + X[1] * u2[0], X[0] * u1[1] + X[1] * (u2[1] - 1), 0.0])


def sve_geometry(scene: Scene) -> tuple[BeamGeometry, float, float]:
    """Fibres of the SVE as beams; returns (geometry, side a in m, length in m)."""
    from ._sve_fibres import make_sve_fibres

    c = scene.geometry.sve
    r_mean_um = 0.5 * c.diameter_mean_um
    a_um = c.side_length_radii * r_mean_um
    length_um = c.kappa * a_um
    sve = make_sve_fibres(side_um=a_um, length_um=length_um, fibre_volume_content=c.fibre_volume_content,
                          diameter_mean_um=c.diameter_mean_um, diameter_sd_um=c.diameter_sd_um, seed=c.seed)
    fibres = list(getattr(sve, "fibres", sve))
    le = scene.geometry.element_length_um * 1e-6
    lines, radii = [], []
    for fb in fibres:
        p = fb.points_um * 1e-6
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        s = np.r_[0, np.cumsum(seg)]
        n_el = max(1, int(round(s[-1] / le)))
        si = np.linspace(0, s[-1], n_el + 1)
        lines.append(np.column_stack([np.interp(si, s, p[:, j]) for j in range(3)]))
        r = fb.radius_um if fb.radius_um is not None else np.array([scene.geometry.fibre_radius_um])
        radii.append(float(np.mean(r)) * 1e-6)
    geo = _polylines_to_geometry(lines, radii, [fb.fibre_id for fb in fibres], (0, 0, 1))
    geo.meta = {"source": "sve", "side_m": a_um * 1e-6, "length_m": length_um * 1e-6}
    return geo, a_um * 1e-6, length_um * 1e-6


def build(scene: Scene) -> LoadCase:
    """Builder of the ``sve-shear`` kind."""
    from .. import BeamSystem, ReferencePoint, Simulation

    geo, a, length = sve_geometry(scene)
    mat = scene_material(scene)
    sigma0 = scene.load.initial_stress_MPa * 1e6
    # initial fibre stress: the beams are built shorter by σ₀/E₁ (z scaled about the mid-plane);
    # the end ties pull them to the SVE's length at the start, as the seed's pre-stressed elements
    eps0 = sigma0 / mat.E1_Pa
    x_rest = geo.nodes_m.copy()
    x_rest[:, 2] = 0.5 * length + (x_rest[:, 2] - 0.5 * length) / (1.0 + eps0)
    system = BeamSystem.from_arrays(x_rest, geo.elements, geo.radius_m, mat, element_fibre=geo.element_fibre)
    ld = scene.load
    diag = a * math.sqrt(2.0)
    v = ld.velocity_pct_diag_per_ms / 100.0 * diag / 1e-3
    # the corner reaches its speed over the first 5 % of the shear (no velocity jump at the start)
    t_shear = 2 * a * (math.cos(math.pi / 4 - math.radians(ld.shear_angle_deg) / 2) - math.cos(math.pi / 4)) / v
    beta_shear, t_of_beta = frame_kinematics(a, v, 0.05 * t_shear)
    # phase 1 (0 … t_pre): the end ties pull the shortened fibres to the SVE length (initial
    # stress) and the SVE relaxes; phase 2: shear at constant corner speed
    t_pre = 0.05 * t_of_beta(math.radians(ld.shear_angle_deg)) if eps0 > 0 else 0.0

    def beta_of_t(t: float) -> float:
        return beta_shear(t - t_pre) if t > t_pre else 0.0

    t_end = t_pre + t_of_beta(math.radians(ld.shear_angle_deg))

    ends = np.unique(np.r_[geo.fibre_node_start[:-1], geo.fibre_node_start[1:] - 1])
    X = geo.nodes_m[ends]
    r_node = np.zeros(len(geo.nodes_m))
    np.maximum.at(r_node, geo.elements[:, 0], geo.radius_m)
    np.maximum.at(r_node, geo.elements[:, 1], geo.radius_m)
    tol = r_node[ends] + 1e-9
    wall = np.full(len(ends), -1)
    wall[X[:, 1] <= tol] = 0
    wall[X[:, 0] <= tol] = 1
    wall[X[:, 0] >= a - tol] = 2
    wall[X[:, 1] >= a - tol] = 3
    frame = ShearFrame(a, beta_of_t, np.zeros(0, np.int64), np.zeros(0, np.int64), r_node,
                       wall_stiffness_N_m=mat.E1_Pa * 2 * float(np.mean(geo.radius_m)), tie_stiffness_N_m=0.0,
                       reference_m=geo.nodes_m)
    providers = [frame] + contact_providers(scene, t_end)
    contact = providers[1] if len(providers) > 1 else None
    # fibre ends tied to the frame: one reference point per end node following the frame's
    # affine map (x, y) = X₁u₁ + X₂u₂, z held; end rotations fixed (seed 002)
    ties = [ReferencePoint([int(n)], rotation="restricted",
                           displacement=_TieMotion(geo.nodes_m[n], x_rest[n], beta_of_t, t_pre)) for n in ends]
    sim = Simulation(system, bcs=ties, providers=providers, **simulation_kwargs(scene))
    fixed_side = [ties[i] for i in np.flatnonzero((wall == 0) | (wall == 1))]
    diag_u = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)

    def fixed_corner_force() -> float:
        f = frame.fixed_corner_force_N
        for rp in fixed_side:
            f += float(sim.reaction(rp)[0] @ diag_u)
        return f

    kappa = scene.geometry.sve.kappa
    vf0 = float(np.sum(math.pi * geo.radius_m**2 * system.rest_length_m * (1.0 + eps0))) / (a * a * length)

    energy_keys = list(sim.energies().keys()) if "energy" in scene.output.history else []
    cols = ["time_s", "strain", "force_N", "shear_angle_rad", "area_m2", "shear_stress_Pa",
            "fibre_volume_content", "wall_contact_nodes"] + energy_keys
    if contact is not None and "contact" in scene.output.history:
        cols += ["n_contact_nodes", "mean_normal_force_N", "mean_friction_force_N"]

    def history_row() -> dict:
        beta = beta_of_t(sim.t)
        area = a * a * math.cos(beta)
        F = fixed_corner_force()
        row = {"time_s": sim.t, "strain": math.tan(beta), "force_N": F, "shear_angle_rad": beta, "area_m2": area,
               "shear_stress_Pa": F / (kappa * area), "fibre_volume_content": vf0 / math.cos(beta),
               "wall_contact_nodes": frame.wall_contact_nodes}
        if energy_keys:
            e = sim.energies()
            row.update({k: float(e.get(k, np.nan)) for k in energy_keys})
        if "n_contact_nodes" in cols:
            o = contact.outputs()
            nf = norm_rows(o["normal_force_N"])
            ff = norm_rows(o["friction_force_N"])
            inc = nf > 0
            n = int(inc.sum())
            row.update({"n_contact_nodes": n, "mean_normal_force_N": float(nf[inc].sum() / n) if n else 0.0,
                        "mean_friction_force_N": float(ff[inc].sum() / n) if n else 0.0})
        return row

    def frame_out() -> dict:
        er = sim.element_results()
        return {"points_m": np.array(sim.x), "elements": geo.elements,
                "cell_data": {"max_principal_stress_Pa": er["max_principal_stress_Pa"],
                              "axial_force_N": er["axial_force_N"], "fibre_index": geo.element_fibre},
                "point_data": {"displacement_um": (np.asarray(sim.x) - geo.nodes_m) * 1e6}}

    def summary(h: dict) -> dict:
        tau = h["shear_stress_Pa"]
        return {"side_um": a * 1e6, "length_um": length * 1e6, "kappa": kappa, "n_fibres": geo.n_fibres,
                "n_elements": int(len(geo.elements)), "initial_fibre_volume_content": vf0,
                "final_shear_angle_deg": float(np.degrees(h["shear_angle_rad"][-1])),
                "max_shear_stress_Pa": float(np.nanmax(tau)), "final_shear_stress_Pa": float(tau[-1]),
                "velocity_pct_diag_per_ms": ld.velocity_pct_diag_per_ms,
                "friction": scene.contact.friction if scene.contact else 0.0,
                "initial_stress_MPa": ld.initial_stress_MPa, "mass_scaling": ld.mass_scaling}

    return LoadCase(kind="sve-shear", sim=sim, t_end_s=t_end, strain_of_t=lambda t: math.tan(beta_of_t(t)),
                    history_columns=cols, history_row=history_row, frame=frame_out, summary=summary,
                    strain_label="shear strain tan β", frame_strains=[])


def replicate_tasks(scene: Scene) -> list[tuple[str, Scene, dict]]:
    """One task per SVE replicate (seeds ``seed … seed + replicates − 1``)."""
    c = scene.geometry.sve
    out = []
    for k in range(c.replicates):
        ov = {"geometry.sve.seed": c.seed + k, "geometry.sve.replicates": 1}
        out.append((f"sve-seed-{c.seed + k}", scene.with_overrides(ov), ov))
    return out


def average_curves(curves: list[tuple[np.ndarray, np.ndarray]], *, n: int = 100, smooth: int = 5):
    """Average y(x) curves on a common x grid (their shared range) and smooth with a moving mean.

    Returns
    -------
    x : (n,) float64
    mean : (n,) float64
        Mean over the curves, smoothed with a centred moving average of ``smooth`` points.
    lo, hi : (n,) float64
        Smallest and largest curve value at each x.
    """
    x0 = max(float(np.nanmin(c[0])) for c in curves)
    x1 = min(float(np.nanmax(c[0])) for c in curves)
    x = np.linspace(x0, x1, n)
    ys = np.array([np.interp(x, c[0], c[1]) for c in curves])
    mean = ys.mean(axis=0)
    if smooth > 1:
        k = np.ones(smooth) / smooth
        pad = np.pad(mean, (smooth // 2, smooth - 1 - smooth // 2), mode="edge")
        mean = np.convolve(pad, k, mode="valid")
    return x, mean, ys.min(axis=0), ys.max(axis=0)


def replicate_report(out_dir, scene: Scene, results: list):
    """Sweep report of the replicates with the averaged, smoothed τ(β)."""
    from ..report import write_sweep_report

    ok = [r for r in results if len(r.history.get("shear_angle_rad", [])) > 1]
    extra, lines = [], []
    if ok:
        x, mean, lo, hi = average_curves([(r.history["shear_angle_rad"], r.history["shear_stress_Pa"]) for r in ok])
        cv = [(np.degrees(r.history["shear_angle_rad"]), r.history["shear_stress_Pa"] / 1e6, r.label) for r in ok]
        cv.append((np.degrees(x), mean / 1e6, f"mean of {len(ok)} (smoothed)"))
        extra.append(("shear_stress_overlay.png", "Shear stress of the replicates and their mean", cv,
                      "shear angle (deg)", "τ (MPa)"))
        from ct2fibre._shared.atomic import atomic_path

        with atomic_path(out_dir / "shear_stress_mean.csv") as tmp:
            np.savetxt(tmp, np.column_stack([x, mean, lo, hi]), delimiter=",", comments="",
                       header="shear_angle_rad,shear_stress_mean_Pa,shear_stress_min_Pa,shear_stress_max_Pa")
        thirds = np.array_split(np.arange(len(x)), 3)
        lines.append("Mean shear stress by third of the shear angle range (MPa): " +
                     ", ".join(f"{np.mean(mean[t]) / 1e6:.4g}" for t in thirds) + "\n")
    return write_sweep_report(out_dir, results, title=f"{scene.name}: SVE shear, {len(results)} replicates",
                              scene=scene, extra_curves=extra, extra_lines=lines)
