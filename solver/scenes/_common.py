"""Pieces every load builder shares: material, simulation options, contact, per-fibre reductions."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from ct2fibre._shared.errors import InputError

from ..scene import Scene

__all__ = ["scene_material", "simulation_kwargs", "contact_providers", "per_fibre_mean", "initial_slope",
           "quasi_static_check"]

#: Loading time / axial wave transit time a tension run needs to be quasi-static. Measured on the
#: ring-spun phantom (0.78 mm, 282 fibres, μ = 0.3, 100 mm/min): at mass scaling 1e9 a 30 % pull
#: lasts 12.8 transits and stays dynamic (kinetic/internal 0.47 at 4 % strain, 0.10 at 7 %; top
#: and bottom reactions up to 20 % of the peak force apart); at 1e7 a 6 % pull (25.7 transits)
#: has kinetic/internal 0.02 from 2 % strain and the reactions agree within 6 %. 100 transits
#: leaves a margin over both.
QUASI_STATIC_TRANSITS = 100.0

logger = logging.getLogger(__name__)


def scene_material(scene: Scene):
    """The :class:`solver.Material` of ``[material]`` (PET or carbon, with the scene's overrides)."""
    from .. import Material

    m = scene.material
    base = Material.pet() if m.name == "PET" else Material.carbon()
    over = m.overrides()
    return dataclasses.replace(base, **over) if over else base


def simulation_kwargs(scene: Scene) -> dict:
    """Keyword arguments of :class:`solver.Simulation` from ``[load]`` and ``[solver]``."""
    s = scene.solver
    kw = dict(
        mass_scaling=scene.load.mass_scaling,
        damping_per_s=scene.load.damping_per_s,
        dt_safety=s.dt_safety,
        energy_tolerance=s.energy_tolerance,
        energy_guard=s.energy_guard,
        check_every=s.check_every,
        quasi_static=s.quasi_static,
        rotary_inertia_scaling=s.rotary_inertia_scaling,
    )
    if s.threads != "auto":
        kw["parallel"] = s.threads == "parallel"
    if s.target_dt_s is not None:
        kw["target_dt_s"] = s.target_dt_s
    return kw


def contact_providers(scene: Scene, t_end_s: float = 1.0) -> list:
    """Contact force providers named by ``[contact]`` (none without the table: no contact search).

    The contact module is imported only here, so a contact-free scene never loads its kernels.
    """
    if scene.contact is None:
        return []
    from ..contact import BeamContact

    c = scene.contact
    pairing = c.pairing_for(scene.load.kind)
    kw = {"friction": c.friction, "penalty_scale": c.penalty_scale, "overclosure": c.overclosure,
          "pairing": pairing, "damping_ratio": c.damping_ratio, "adaptive_skin": c.adaptive_skin}
    if c.threads != "auto":  # (auto: BeamContact's default, threads for large models)
        kw["parallel"] = c.threads == "parallel"
        kw["parallel_rebuild"] = c.threads in ("rebuild", "parallel")
    if c.skin_um is not None:
        kw["skin_m"] = c.skin_um * 1e-6
    if c.smoothing_um is not None:
        kw["smoothing_m"] = c.smoothing_um * 1e-6
    if c.overclosure == "ramp":
        kw["overclosure_ramp_s"] = 0.05 * t_end_s
    if pairing == "node-chain":
        from ..node_contact import NodeChainContact

        kw.pop("pairing")
        return [NodeChainContact(sides=c.sides, **kw)]
    if c.sides == "one":  # (pairing = "auto" chose the group pairing)
        raise InputError(f'[contact] sides = "one" applies to the node-chain contact only; the '
                         f'"{scene.load.kind}" scene runs pairing = "{pairing}" (both sides): remove it')
    return [BeamContact(**kw)]


def per_fibre_mean(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """Mean of ``values`` grouped by ``index`` (0..n-1); NaN for empty groups."""
    cnt = np.bincount(index, minlength=n).astype(np.float64)
    tot = np.bincount(index, weights=values, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def per_fibre_max(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """Maximum of ``values`` grouped by ``index``; -inf for empty groups."""
    out = np.full(n, -np.inf)
    np.maximum.at(out, index, values)
    return out


def initial_slope(x: np.ndarray, y: np.ndarray, *, x_max: float) -> float:
    """Least-squares slope of y(x) through the points with 0 < x ≤ x_max (NaN if fewer than 2)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    sel = (x > 0) & (x <= x_max) & np.isfinite(y)
    if sel.sum() < 2:
        return float("nan")
    A = np.column_stack([x[sel], np.ones(sel.sum())])
    return float(np.linalg.lstsq(A, y[sel], rcond=None)[0][0])


def norm_rows(a: np.ndarray) -> np.ndarray:
    """Magnitude of per-node vectors ((N,) returned unchanged, (N, 3) reduced)."""
    a = np.asarray(a, np.float64)
    return np.linalg.norm(a, axis=1) if a.ndim == 2 else np.abs(a)


def _round_down_125(x: float) -> float:
    """Largest 1-2-5 number (1e6, 2e6, 5e6, 1e7, ...) not above ``x`` (≥ 1)."""
    if not np.isfinite(x) or x <= 1.0:
        return 1.0
    e = np.floor(np.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= x * (1 + 1e-12):
            return float(m * 10**e)
    return float(10**e)  # pragma: no cover


def quasi_static_check(length_m: float, loading_time_s: float, E_Pa: float, density_kg_m3: float,
                       mass_scaling: float) -> dict:
    """Axial wave transit time against loading time, and a mass scaling that would be quasi-static.

    The axial wave speed of the fibres is c = √(E / (ρ·s)) with s the mass scaling, the transit
    time over the gauge length is t_w = L / c. A run is quasi-static when the loading lasts
    :data:`QUASI_STATIC_TRANSITS` transits or more; the largest such mass scaling is
    s_w = (t_load / (N·L))² · E / ρ. For a pull to strain ε at speed v, t_load / t_w = ε·c / v does
    not depend on the length: PET pulled 30 % at 100 mm/min gets 12.8 transits at the study's
    1e9 and needs s ≲ 1.6e7 whatever the sample length. The suggestion is s_w rounded down to a
    1-2-5 number (never below 1). (The measured kinetic/internal ratio is not used to scale it:
    it peaks while a slack yarn tightens, when the internal energy is still near zero.)

    Parameters
    ----------
    length_m, loading_time_s : float
        Gauge length (m) and loading time (s).
    E_Pa, density_kg_m3 : float
        Axial modulus (Pa) and density (kg/m³) of the fibres.
    mass_scaling : float
        The run's mass scaling.

    Returns
    -------
    dict
        ``wave_transit_time_s`` (at the run's mass scaling), ``loading_time_s``,
        ``loading_to_transit_ratio`` and ``quasi_static_mass_scaling`` (the suggestion).
    """
    c = np.sqrt(E_Pa / (density_kg_m3 * mass_scaling))
    t_w = length_m / c
    s_wave = (loading_time_s / (QUASI_STATIC_TRANSITS * length_m)) ** 2 * E_Pa / density_kg_m3
    return {"wave_transit_time_s": float(t_w), "loading_time_s": float(loading_time_s),
            "loading_to_transit_ratio": float(loading_time_s / t_w),
            "quasi_static_mass_scaling": _round_down_125(s_wave)}
