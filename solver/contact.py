"""Beam-to-beam contact with Coulomb friction, as a solver force provider.

:class:`BeamContact` implements the ``ForceProvider`` protocol of
:mod:`solver.integrate`: the integrator calls :meth:`BeamContact.add_forces`
every step. A scene without a ``[contact]`` table never builds one, so it does
no contact search at all.

Model
-----
* Broad phase: Verlet list of the segment pairs whose surfaces are at most
  ``skin`` apart, found by spatial hashing of segment boxes inflated by
  ``radius + skin/2``. Rebuilt only when the motion since the build could have
  brought a pair from beyond the skin into contact, judged relative to an affine
  map ``X -> F X + c`` of that motion (the least-squares fit, or a translation,
  whichever bounds better): with ``sigma`` the smallest singular value of F and
  ``rho`` the largest node residual, no gap of a pair missing from the list can
  be negative while ``sigma skin - (1 - sigma) R_hi - 2 rho > 0`` (derivation:
  :func:`solver._kernels.contact_skin._affine_skin_test`). A uniformly stretched
  yarn then keeps its list; the old test (every node within ``skin/2`` of a
  common translation) is the case F = I. (On the ring-spun yarn's tension run
  the rebuild count is about unchanged: relative motion of neighbouring fibres in
  the dynamic run, not the stretch, uses the skin; ``bench_yarn_tension.py``.)
  When the translations fail, the fitted map adds to the affine fit a field
  piecewise linear along the reference's principal axis (slabs of about five
  elements: :func:`solver._kernels.contact_skin._axial_map_residuals`), which follows a
  stretch that varies along the yarn (the strain wave from the pulled ends) and
  leaves the bulk of the elements ~5x smaller residuals. Each step, a pair whose bound
  ``sigma (g_ref + R) - R - rho_i - rho_j`` from its gap at the build is still
  positive is skipped without a closest-point computation (it cannot act).
* Partial rebuilds: the test runs per element on skin credits ``c_e`` (every pair missing
  from the list had a gap above ``c_i + c_j`` at the build; a full build gives ``skin / 2``):
  the list holds while every margin ``sigma c_e + (sigma - 1) r_e - rho_e`` is positive. When
  one runs out, only the elements whose margin fell below a quarter of the skin (and every
  oversize element) are searched again, if they are at most a tenth of all; the others keep
  their pairs and their margins as credits (:func:`solver._kernels.contact_skin._credit_margins`),
  else the list is rebuilt in full. (:class:`solver.NodeChainContact` then builds again only
  the entries of nodes whose elements' pairs changed.) A few fast fibres (a stretched yarn's largest residuals)
  then cost a search of their own elements instead of all. Same forces as full rebuilds.
  3 mm ring-spun yarn at 20 % strain, 150 steps: 14 of 17 rebuilds partial (~2,300 of 57,537
  elements searched), broad phase 19.3 -> 12.3 ms per step serial, 15.6 -> 10.2 with threads.
* Adaptive skins (``adaptive_skin``, the default): each element searched again gets a skin
  ``s_e`` of its own, ``2 _SKIN_STEPS`` times its recent residual speed (per skin test, since
  the last build), between ``skin`` and ``_SKIN_MAX_FACTOR skin``; a search lists the pairs
  within ``(s_i + s_j) / 2`` and gives credits ``s_e / 2``, so the invariant above holds. In the
  ring-spun yarn's tension run 0.1 % of the elements move 10-100 times faster than the median
  (0.2-0.6 against 0.002 um per step at 15 %, the same ones from rebuild to rebuild) and used up
  the one skin every 5-6 steps; with their own skins the list lasts 14-17 steps. Once the
  translations and the affine map fail, the skin test goes straight to the fitted axial map
  until the next build.
* Narrow phase: closest points of the two centreline segments (robust for
  parallel and crossing segments), gap ``g = d - r_i - r_j`` with one contact
  radius per fibre chain (:func:`contact_radii`). With ``pairing="groups"``,
  segments within 10° of parallel take their contact point at the middle of their
  overlap instead (blended into the closest points from 5.7° to 10°:
  ``ct2fibre._shared._segment_kernels.segment_contact_point``). Their closest points
  would flip from one end of the overlap to the other as the tilt changes sign, and
  in a dense yarn that see-saw created nearly all the energy of long runs (1 mm
  ring-spun yarn at 20 mm/min: 1.36 % → 1e-5 at 30 %). The forces include the
  term of the moving point, ``f (n · d1) ds/dx``, so they stay conservative.
* Which pairs act (``pairing``): ``"nodes"`` rules (a contact clamped to a node
  shared by two elements counts once; at a concave kink the two neighbouring minima
  near the node count as one, the deeper, while their feet lie within a quarter
  element of the node, and as two, a line contact, beyond), or ``"groups"``: each element keeps, per partner
  fibre chain, the pair of smallest gap with weight 1/2, seen from both sides (energy
  ``sum_groups (k_n/4) min(g, 0)^2``; against a much coarser chain the fine side alone,
  weight 1: :func:`group_side_weights`). A minimum of continuous gaps is continuous,
  so a contact never switches on or off at a finite depth where its closest point
  passes a node or a kink, or steps between nearly parallel chains: the contact
  force is conservative and the energy balance closes.
* Normal: penalty ``k_n (-g)`` plus damping ``2 ζ sqrt(k_n m_eff)`` on the
  approach speed, never adhesive. ``k_n`` defaults to
  ``0.25 · penalty_scale · E1 · π r² / L`` (median element), which puts the
  contact's own stable step at the beams' axial step for the median element's nodes
  (the lightest nodes set it lower: :func:`default_stiffness`); :meth:`stable_dt`
  reports it to the integrator.
* Friction: a tangential spring ``k_t = tangential_ratio · k_n`` per pair
  (elastic stick), capped at ``μ N`` (slip); the spring is carried while the
  element pair stays in the candidate list and reset when the pair opens.
  Static and kinetic coefficients are equal unless ``friction_static`` is set.
* Exclusions: segments sharing a node, and segments of the same fibre closer
  than ``exclusion_radii · (r_i + r_j)`` along it; a fibre's distant parts do
  contact each other.

Energies (:meth:`energies`), all part of the solver's energy balance:
``contact_elastic_J`` (stored now, normal and tangential springs),
``contact_damping_J`` and ``friction_dissipated_J`` (cumulative), and
``contact_overclosure_J`` (minus the energy a ramped-out initial overclosure
put in). Their sum is the work done by the system against the contact forces.

Limitations: friction acts at the centreline closest points (translational
slip velocity only, no rolling resistance or friction moments on the nodes).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from ._kernels import contact as _k

__all__ = ["BeamContact", "contact_radii", "damped_step_factor", "group_side_weights"]

logger = logging.getLogger(__name__)

_OVERCLOSURE_MODES = ("report", "keep", "ramp")
#: default soft-minimum width of a group, as a fraction of the median element contact radius (BeamContact smoothing_m)
_SMOOTHING_RADII = 0.01
#: contact damping ratio up to which the stable step's factor ``c`` was measured (the scenes' default)
DAMPING_CALIBRATED = 0.3
#: a partial rebuild searches again the elements whose skin margin fell below this fraction of the
#: skin (with every oversize element) and keeps the other pairs; ...
_PARTIAL_MARGIN = 0.25
#: ... unless more than this share of the elements would be searched: then a full rebuild
_PARTIAL_MAX_SHARE = 0.1
#: ``adaptive_skin``: an element searched again gets a skin lasting this many steps at its recent
#: residual speed (the largest residual per step since the last build, or half the one before) ...
_SKIN_STEPS = 40
#: ... between the skin and this many times it
_SKIN_MAX_FACTOR = 8.0
#: slabs of the skin test's fitted map (:func:`solver._kernels.contact_skin._axial_map_residuals`) span about
#: this many median elements along the axis (3 mm ring-spun yarn at 15 %: 5 leaves median element
#: residuals of 0.013 um per rebuild interval, 20 of 0.019, one affine map 0.10) ...
_SLAB_ELEMENTS = 5
#: ... and are at most this many
_MAX_SLABS = 4096
#: element count from which the default (``parallel=None``) runs the contact kernels on numba threads
#: (when numba has more than one): 3 mm ring-spun yarn at 20 % strain, 2 free cores, 50 against 88 ms per step
PARALLEL_MIN_ELEMENTS = 2000
#: element count from which ``parallel=True`` also runs the pair-list rebuild over threads
#: (below it the threads' start-up outweighs the search; same list either way)
PARALLEL_REBUILD_MIN_ELEMENTS = 2_000
#: the scatter of pair forces to nodes cuts lists of at least SCATTER_PARTS_MIN_PAIRS pairs into
#: SCATTER_PARTS parts (ranges of pairs, one node buffer each, run over threads with ``parallel``): a
#: fixed number, not the threads', so the forces are the same bit for bit on any number of threads
SCATTER_PARTS = 2
SCATTER_PARTS_MIN_PAIRS = 20_000


def damped_step_factor(damping_ratio: float) -> float:
    """Factor (<= 1) on a penalty spring's stable step for its damping ratio ζ.

    The integrator's leap-frog (damping on the lagged half-step velocity) is stable for a damped
    spring up to ``dt = (2 / ω) f(ζ)``, ``f(ζ) = sqrt(1 + ζ²) − ζ`` (the central-difference bound of
    Belytschko, Liu & Moran, *Nonlinear Finite Elements*; tested against the amplification
    matrix): damping shortens the step. The contact's factors ``c`` (:meth:`BeamContact.stable_dt`)
    were measured with ζ up to :data:`DAMPING_CALIBRATED`, so the factor is ``f(ζ) / f(0.3)`` above
    it and 1 below (the scenes' and the class's defaults are unchanged). 1 mm ring-spun yarn,
    20 mm/min to 30 %: ζ = 0.6 at the ζ = 0.3 step warned of chatter at 5,000 steps and ended with
    an energy-balance error of 1.2e-3; with the factor (0.761) 5.2e-7 (docs/solver.md).
    """
    z = float(damping_ratio)
    if z <= DAMPING_CALIBRATED:
        return 1.0
    z0 = DAMPING_CALIBRATED
    return (math.sqrt(1.0 + z * z) - z) / (math.sqrt(1.0 + z0 * z0) - z0)


def _input_error(msg: str) -> Exception:
    try:
        from ct2fibre._shared.errors import InputError
    except ImportError:  # pragma: no cover - the package always ships it
        return ValueError(msg)
    return InputError(msg)


def _positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise _input_error(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        raise _input_error(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {value}")
    return value


def system_arrays(system: Any) -> dict[str, np.ndarray]:
    """Extract and check what contact needs from a ``BeamSystem``-like object.

    Needs ``x0`` (N, 3) [m], ``elements`` (E, 2) int and ``radius_m`` (E,) or
    scalar [m]; uses ``element_fibre`` (E,) and ``material.E1_Pa`` when present.

    Returns
    -------
    dict with ``x0``, ``elements`` (int64), ``radius`` (E,), ``fibre`` (E,) int64,
    ``s_lo``/``s_hi`` (E,) arc coordinates of each element's ends along its
    fibre [m], ``drop_end`` (E, 2) bool, ``node_radius`` (N,), ``node_fibre`` (N,),
    ``length`` (E,) current element lengths [m], ``chain`` (E,) int64 connected
    chain (component of the element graph) of each element, ``s_node`` (N,) arc coordinate of
    each node along its chain [m], ``rest_length`` (E,) the system's rest lengths [m] (None
    without ``rest_length_m``).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components, dijkstra

    x0 = np.ascontiguousarray(getattr(system, "x0"), np.float64)
    el = np.ascontiguousarray(getattr(system, "elements"), np.int64)
    if x0.ndim != 2 or x0.shape[1] != 3:
        raise _input_error(f"system.x0 must be (N, 3), got shape {x0.shape}")
    if el.ndim != 2 or el.shape[1] != 2:
        raise _input_error(f"system.elements must be (E, 2), got shape {el.shape}")
    n, e = x0.shape[0], el.shape[0]
    if e and (el.min() < 0 or el.max() >= n):
        raise _input_error("system.elements refer to nodes outside 0..N-1")
    r = np.broadcast_to(np.asarray(getattr(system, "radius_m"), np.float64), (e,)).copy()
    if e and (not np.all(np.isfinite(r)) or r.min() <= 0):
        raise _input_error("system.radius_m must be positive and finite")
    length = np.linalg.norm(x0[el[:, 1]] - x0[el[:, 0]], axis=1)
    rest = getattr(system, "rest_length_m", None)
    w = np.asarray(rest, np.float64) if rest is not None else length
    w = np.maximum(w, 1e-30)
    g = coo_matrix((np.r_[w, w], (np.r_[el[:, 0], el[:, 1]], np.r_[el[:, 1], el[:, 0]])), shape=(n, n)).tocsr()
    n_comp, label = connected_components(g, directed=False)
    fib = getattr(system, "element_fibre", None)
    fibre = np.asarray(label[el[:, 0]] if fib is None else fib, np.int64).copy()
    # arc coordinate from one chain end per component (lowest-index node of degree 1, else lowest node)
    deg = np.bincount(el.ravel(), minlength=n)
    src = np.full(n_comp, -1, np.int64)
    ends = np.flatnonzero(deg == 1)
    for node in ends[::-1]:
        src[label[node]] = node
    for c in np.flatnonzero(src < 0):
        src[c] = np.flatnonzero(label == c)[0]
    s_node = np.asarray(dijkstra(g, directed=False, indices=src, min_only=True), np.float64)
    s_node[~np.isfinite(s_node)] = 0.0
    s_lo = np.minimum(s_node[el[:, 0]], s_node[el[:, 1]])
    s_hi = np.maximum(s_node[el[:, 0]], s_node[el[:, 1]])
    first_el = np.full(n, e, np.int64)
    np.minimum.at(first_el, el[:, 0], np.arange(e))
    np.minimum.at(first_el, el[:, 1], np.arange(e))
    drop_end = first_el[el] < np.arange(e)[:, None]
    # far node of one neighbouring element at each end (-1 if the end is free)
    ent_node = el.ravel()
    ent_el = np.repeat(np.arange(e), 2)
    ent_far = el[:, ::-1].ravel()
    order = np.lexsort((ent_el, ent_node))
    sn = ent_node[order]
    start = np.searchsorted(sn, sn, side="left")
    stop = np.searchsorted(sn, sn, side="right")
    pick = np.where(start != np.arange(2 * e), start, np.minimum(start + 1, stop - 1))
    far = np.where(stop - start >= 2, ent_far[order][pick], -1)
    nbr_node = np.empty(2 * e, np.int64)
    nbr_node[order] = far
    nbr_node = nbr_node.reshape(e, 2)
    node_radius = np.zeros(n)
    np.maximum.at(node_radius, el[:, 0], r)
    np.maximum.at(node_radius, el[:, 1], r)
    node_fibre = np.full(n, -1, np.int64)
    node_fibre[el[:, 0]] = fibre
    node_fibre[el[:, 1]] = fibre
    return dict(x0=x0, elements=el, radius=r, fibre=fibre, chain=np.asarray(label[el[:, 0]], np.int64),
                s_lo=s_lo, s_hi=s_hi,
                drop_end=np.ascontiguousarray(drop_end), nbr_node=nbr_node, node_radius=node_radius,
                node_fibre=node_fibre, length=length, s_node=s_node,
                rest_length=None if rest is None else np.asarray(rest, np.float64))


def default_stiffness(system: Any, radius: np.ndarray, length: np.ndarray, penalty_scale: float) -> float:
    """Penalty stiffness [N/m]: ``0.25 · penalty_scale · E1 · π r² / L`` of the median element.

    For a node of the median element (lumped mass ``ρ π r² L``) the spring's step
    ``sqrt(m / k)`` is then twice the beams' axial step ``L sqrt(ρ / E1)`` whatever the
    mass scaling, and ``sqrt(m / 4 k)`` of the group pairing equals it. The contact's step
    is set by the lightest node, though: a fibre end (half that mass) of the thinnest fibre.
    Measured on the ring-spun yarn (groups): 0.61 of the beams' step at 1 mm (1.26e-4 against
    2.08e-4 s, the lightest node 0.36 of a median element's node), 0.66 at 15 mm (1.02e-4 against
    1.55e-4 s), so there the contact sets the step (docs/solver.md, "Contact: the penalty and
    the step").
    """
    mat = getattr(system, "material", None)
    e1 = None
    for key in ("E1_Pa", "E_Pa", "youngs_modulus_Pa"):
        if mat is not None and getattr(mat, key, None) is not None:
            e1 = float(getattr(mat, key))
            break
    if e1 is None:
        raise _input_error("cannot choose a penalty stiffness: the system has no material.E1_Pa; "
                           "pass stiffness_N_m= explicitly")
    r = float(np.median(radius))
    L = float(np.median(length[length > 0])) if np.any(length > 0) else r
    return 0.25 * penalty_scale * e1 * math.pi * r * r / L


def contact_radii(radius_m: np.ndarray, chain: np.ndarray, mode: str = "fibre") -> np.ndarray:
    """Radii [m] the contact uses per element.

    ``"fibre"``: one radius per connected chain, the smallest of its element radii, so the
    contact potential is continuous where the closest point passes from one element to the
    next, and no gap is smaller than with the element radii (no new initial overclosures).
    ``"element"``: each element's own radius; where neighbouring radii differ the gap
    jumps by the difference at the shared node, and with ``pairing="nodes"`` a contact
    handed over there gains or loses ``kn (|g| Δr + Δr²/2)`` without work (tracked radii
    jump by up to ~15 %: the energy balance of a yarn breaks).

    Parameters
    ----------
    radius_m : (E,) float64
        Element radii [m].
    chain : (E,) int
        Connected chain (fibre) of each element.
    mode : {"fibre", "element"}

    Returns
    -------
    (E,) float64 contact radius of each element [m].
    """
    r = np.asarray(radius_m, np.float64)
    if mode == "element" or r.size == 0:
        return r.copy()
    if mode != "fibre":
        raise _input_error(f'contact_radius must be "fibre" or "element", got {mode!r}')
    _, inv = np.unique(np.asarray(chain), return_inverse=True)
    out = np.empty_like(r)
    order = np.argsort(inv, kind="stable")
    bounds = np.flatnonzero(np.diff(inv[order])) + 1
    for grp in np.split(order, bounds):
        out[grp] = r[grp].min()
    return out


def group_side_weights(length_m: np.ndarray, radius_m: np.ndarray, chain: np.ndarray, n_chain: int,
                       ratio: float = 2.0) -> np.ndarray:
    """Weight of the group minimum seen from chain A against chain B, ``W[A, B]`` (``pairing="groups"``).

    Each chain has a contact size, ``max(median element length, π · median radius)``: the
    extent of one element's surface along and round it. Between chains whose sizes are
    within ``ratio`` of each other the group potential is shared, 1/2 from each side; else
    the finer chain's groups carry it all (1) and the coarser's none (0). A coarse element
    (a thick core, a 4-element fibre) is touched at many places at once by a fine chain
    wrapped round it, and the minimum over all those near-equal contacts would hop between
    them, each hop a jump of force the integrator cannot follow (the capstan-fibre case
    stopped on its energy check); from the fine side each element has one contact with the
    coarse chain. ``W[A, B] + W[B, A] = 1``.

    Parameters
    ----------
    length_m : (E,) element lengths [m]; radius_m : (E,) contact radii [m];
    chain : (E,) int chain of each element; n_chain : number of chains;
    ratio : size ratio beyond which only the finer side counts.

    Returns
    -------
    (n_chain, n_chain) float64.
    """
    size = chain_contact_sizes(length_m, radius_m, chain, n_chain)
    q = size[:, None] / size[None, :]
    return np.where(q * ratio < 1.0, 1.0, np.where(q > ratio, 0.0, 0.5))


def chain_contact_sizes(length_m: np.ndarray, radius_m: np.ndarray, chain: np.ndarray, n_chain: int) -> np.ndarray:
    """Contact size of each chain [m]: ``max(median element length, π · median radius)``, the
    extent of one element's surface along and round it (1 for a chain without elements).

    Parameters
    ----------
    length_m : (E,) element lengths [m]; radius_m : (E,) contact radii [m];
    chain : (E,) int chain of each element; n_chain : number of chains.

    Returns
    -------
    (n_chain,) float64 [m].
    """
    size = np.ones(n_chain)
    for c in np.unique(chain):
        sel = chain == c
        size[c] = max(float(np.median(length_m[sel])), math.pi * float(np.median(radius_m[sel])))
    return size


def _smooth_weight(t: float, ramp_s: float) -> float:
    """1 at t <= 0, smooth step down to 0 at t >= ramp_s (zero slope at both ends)."""
    if ramp_s <= 0.0:
        return 0.0
    u = min(max(t / ramp_s, 0.0), 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)


def _scatter_cuts(n: int) -> np.ndarray:
    """Bounds of the scatter's parts over ``n`` pairs or entries: ``SCATTER_PARTS`` ranges from
    ``SCATTER_PARTS_MIN_PAIRS`` on, else one (a fixed number, not the threads': the same forces)."""
    n_parts = SCATTER_PARTS if n >= SCATTER_PARTS_MIN_PAIRS else 1
    return (np.arange(n_parts + 1, dtype=np.int64) * n) // n_parts


class BeamContact:
    """Beam-to-beam contact with Coulomb friction (a ``ForceProvider``).

    Parameters
    ----------
    friction : float, default 0.3
        Kinetic Coulomb coefficient μ (REFERENCE.md: 0.3; study 0.1 / 0.3 / 0.5).
    friction_static : float, optional
        Static coefficient; default equal to ``friction``.
    skin_m : float, optional
        Verlet skin [m]; default the mean fibre radius. Larger: fewer rebuilds, more pairs.
    adaptive_skin : bool, default True
        Each element searched again gets a skin of its own, sized for ``_SKIN_STEPS`` steps at
        its recent residual speed, between ``skin_m`` and ``_SKIN_MAX_FACTOR`` times it: the few
        fast elements of a dynamic run (a whipping fibre end) no longer set the rebuild rate of
        all (the list is the same kind of Verlet list; only the fast elements list more pairs).
        False: one skin for all (before 2026-12-25).
    penalty_scale : float, default 1.0
        Multiplies the default penalty stiffness (see :func:`default_stiffness`).
    stiffness_N_m : float, optional
        Normal penalty stiffness [N/m]; overrides ``penalty_scale``.
    tangential_ratio : float, default 0.5
        Stick spring ``k_t / k_n``.
    damping_ratio : float, default 0.1
        Contact damping as a fraction of critical for the pair's effective mass (0: none). The
        scenes use 0.3 (``[contact] damping_ratio``): in dense yarns over tens of thousands of
        steps it halved the energy that the penalty's step-to-step chatter creates (docs/solver.md,
        "Contact damping and the energy balance of long runs"). Above 0.3 the stable step
        shortens with it (:func:`damped_step_factor`).
    exclusion_radii : float, default 2.0
        Same-fibre segments closer than ``exclusion_radii · (r_i + r_j)`` along
        the fibre never contact (beside segments sharing a node).
    overclosure : {"report", "keep", "ramp"}, default "report"
        What to do with initial penetrations found at :meth:`prepare`:
        ``"report"`` logs them and pushes them apart from t = 0; ``"keep"``
        takes each as the zero of force (stress-free) for good; ``"ramp"``
        starts stress-free and pushes them out smoothly over ``overclosure_ramp_s``.
    overclosure_ramp_s : float, optional
        Ramp time [s] for ``overclosure="ramp"``.
    contact_radius : {"fibre", "element"}, default "fibre"
        Radius of the contact surface: one per fibre chain (smallest of its element radii;
        continuous contact potential along the fibre, energy-conserving) or each element's
        own radius (the surface steps where tracked radii change; see :func:`contact_radii`).
        The beams' section properties always use the element radii.
    pairing : {"nodes", "groups"}, default "nodes"
        Which candidate pairs act. ``"nodes"``: rules that count a contact at a shared node
        once and keep the deeper of two minima at a concave kink; exact single counting,
        but where minima of kinked, nearly parallel chains swap a contact switches on or off
        at a finite depth and energy appears without work (tracked yarns: energy-balance
        error of several % by 10 % strain). ``"groups"``: per element and partner chain the
        pair of smallest gap, from both sides with weight 1/2 — a continuous contact
        potential (conservative force, energy balance closes), but a contact at an element
        node acts up to 1.5-2 times stiffer than between nodes. Against a much coarser chain
        (a thick core a thin fibre wraps round) only the fine side's groups count
        (:func:`group_side_weights`): one coarse element has many contacts at once, and
        their single minimum would hop between them. Scenes (tracked yarns, bundles) use
        ``"groups"``; the capstan-fibre verification case runs both.
    smoothing_m : float, optional
        With ``pairing="groups"``: width w [m] of the soft minimum of a group's gaps,
        ``M = g_min - w log sum_k exp(-(g_k - g_min) / w)`` (see ``_pair_forces``); the
        group's force is shared by its pairs with weights ``exp(-(g_k - g_min) / w)``
        (normalised; below ``exp(-6)`` of the deepest pair's: none). Default: 1 % of the median
        contact radius (0.05 μm for 5 μm fibres); 0: the hard minimum (one pair per group).
        Near-parallel fibres in line contact have many pairs of nearly equal gap; a hard
        minimum hops between them (on a 3 mm ring-spun yarn about one active pair in
        ten changed its group weight per step), and each hop is a kink of the contact
        potential that the explicit step crosses with an error; the errors do not cancel:
        the energy balance drifted by 1.6 % by 8.5 % strain at the default step, and ∝ dt³.
        The soft minimum is smooth in the gaps and lies below the hard one by at most
        ``w log n`` for n equal gaps: surfaces touch up to that much early (initial contact
        kept stress-free is offset for it). It lets more pairs act, which costs: see
        ``docs/solver.md``.
    parallel : bool, optional
        Run the pair kernel (all three passes) on numba threads: the same forces, bit for bit.
        Default (None): threads for models of at least ``PARALLEL_MIN_ELEMENTS`` elements when
        numba has two threads or more, else serial. 3 mm ring-spun yarn at 20 % strain (57,537
        elements, 516,000 pairs, 2 free cores): pair kernel 26 against 54 ms, whole step 50
        against 88 ms. With another process keeping a core busy the threads lose a little with
        ``OMP_WAIT_POLICY=PASSIVE`` (82 against 77 ms per step; the command-line tools set it)
        and much with OpenMP's spinning default (105 ms).
    parallel_rebuild : bool, optional
        Run the pair-list rebuild on numba threads (the same list, bit for bit), from
        ``PARALLEL_REBUILD_MIN_ELEMENTS`` elements. Default: as ``parallel``. With both cores
        free the kernel is 1.7x faster than serial at 3 mm (59 against 100 ms) and was 1.7x at
        15 mm (300 against 519 ms, an earlier version of the branch); when another process keeps a
        core busy it is 0-20 % slower (``benchmarks/bench_contact.py --tables R``).
    name : str, default "contact"

    Attributes
    ----------
    initial_overclosures : dict
        ``{"count": int, "max_depth_m": float}`` found at :meth:`prepare`.
    stiffness_N_m, tangential_stiffness_N_m : float
    n_rebuilds : int; n_pairs : int (candidate pairs); n_active : int (pairs in contact)
    search_time_s, force_time_s : float
        Wall time spent in the broad phase and in the narrow phase + forces.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> x0 = np.array([[0, 0, 0], [1, 0, 0], [.5, -.5, .9], [.5, .5, .9]]) * 1e-5
    >>> sys = SimpleNamespace(x0=x0, elements=np.array([[0, 1], [2, 3]]), radius_m=5e-6,
    ...                       element_fibre=None, material=SimpleNamespace(E1_Pa=7e9))
    >>> c = BeamContact(friction=0.3)
    >>> c.prepare(sys, np.full(4, 1e-9))
    >>> c.initial_overclosures["count"]
    1
    >>> f = np.zeros((4, 3)); c.add_forces(0.0, 1e-9, x0, np.zeros((4, 3)), f, np.zeros((4, 3)))
    >>> bool(f[2:, 2].sum() > 0 and np.allclose(f.sum(axis=0), 0))
    True
    """

    def __init__(self, friction: float = 0.3, *, friction_static: float | None = None,
                 skin_m: float | None = None, adaptive_skin: bool = True, penalty_scale: float = 1.0,
                 stiffness_N_m: float | None = None, tangential_ratio: float = 0.5,
                 damping_ratio: float = 0.1, exclusion_radii: float = 2.0,
                 overclosure: str = "report", overclosure_ramp_s: float | None = None,
                 contact_radius: str = "fibre", pairing: str = "nodes", smoothing_m: float | None = None,
                 parallel: bool | None = None, parallel_rebuild: bool | None = None,
                 name: str = "contact") -> None:
        self.friction = _positive("friction", friction, allow_zero=True)
        self.friction_static = (self.friction if friction_static is None
                                else _positive("friction_static", friction_static, allow_zero=True))
        if self.friction_static < self.friction:
            raise _input_error(f"friction_static ({self.friction_static}) must be >= friction ({self.friction})")
        self.skin_m = None if skin_m is None else _positive("skin_m", skin_m)
        self.adaptive_skin = bool(adaptive_skin)
        self.penalty_scale = _positive("penalty_scale", penalty_scale)
        self._k_user = None if stiffness_N_m is None else _positive("stiffness_N_m", stiffness_N_m)
        self.tangential_ratio = _positive("tangential_ratio", tangential_ratio)
        self.damping_ratio = _positive("damping_ratio", damping_ratio, allow_zero=True)
        self.smoothing_m = None if smoothing_m is None else _positive("smoothing_m", smoothing_m, allow_zero=True)
        self.exclusion_radii = _positive("exclusion_radii", exclusion_radii, allow_zero=True)
        if overclosure not in _OVERCLOSURE_MODES:
            raise _input_error(f"overclosure must be one of {_OVERCLOSURE_MODES}, got {overclosure!r}")
        if overclosure == "ramp" and overclosure_ramp_s is None:
            raise _input_error('overclosure="ramp" needs overclosure_ramp_s= (seconds)')
        self.overclosure = overclosure
        self.overclosure_ramp_s = (None if overclosure_ramp_s is None
                                   else _positive("overclosure_ramp_s", overclosure_ramp_s))
        if contact_radius not in ("fibre", "element"):
            raise _input_error(f'contact_radius must be "fibre" or "element", got {contact_radius!r}')
        self.contact_radius = contact_radius
        if pairing not in ("nodes", "groups"):
            raise _input_error(f'pairing must be "nodes" or "groups", got {pairing!r}')
        self.pairing = pairing
        self._groups = pairing == "groups"
        self.parallel = None if parallel is None else bool(parallel)
        self.parallel_rebuild = None if parallel_rebuild is None else bool(parallel_rebuild)
        self.name = str(name)
        self._prepared = False

    # ------------------------------------------------------------------ protocol
    def prepare(self, system: Any, node_mass_kg: np.ndarray) -> None:
        """Set up arrays, stiffness and the first pair list; detect initial overclosures."""
        a = system_arrays(system)
        self._el = a["elements"]
        if self.parallel is None:  # threads where they pay: a large model and a second thread
            import numba

            self._par = self._el.shape[0] >= PARALLEL_MIN_ELEMENTS and numba.get_num_threads() > 1
        else:
            self._par = self.parallel
        par_rb = self._par if self.parallel_rebuild is None else self.parallel_rebuild
        self._par_rebuild = par_rb and self._el.shape[0] >= PARALLEL_REBUILD_MIN_ELEMENTS
        self._r = contact_radii(a["radius"], a["chain"], self.contact_radius)
        self._fibre = a["fibre"]
        self._s_lo = a["s_lo"]
        self._s_hi = a["s_hi"]
        self._drop = a["drop_end"]
        self._nbr = a["nbr_node"]
        self._chain = a["chain"]
        self._n_chain = int(self._chain.max()) + 1 if self._chain.size else 1
        self._side_weight = group_side_weights(a["length"], self._r, self._chain, self._n_chain)
        self._node_fibre = a["node_fibre"]
        n = a["x0"].shape[0]
        m = np.ascontiguousarray(node_mass_kg, np.float64)
        if m.shape != (n,) or not np.all(np.isfinite(m)) or np.any(m < 0):
            raise _input_error(f"node_mass_kg must be (N,) = ({n},) non-negative, got shape {m.shape}")
        self._m = m
        self.stiffness_N_m = (self._k_user if self._k_user is not None
                              else default_stiffness(system, a["radius"], a["length"], self.penalty_scale))
        self.tangential_stiffness_N_m = self.tangential_ratio * self.stiffness_N_m
        self._smooth = 0.0 if not self._groups else (
            self.smoothing_m if self.smoothing_m is not None else
            _SMOOTHING_RADII * float(np.median(self._r)) if self._r.size else 0.0)
        self._skin = self.skin_m if self.skin_m is not None else float(np.mean(self._r)) if self._r.size else 1.0
        pos = m[m > 0]
        self._m_min = float(pos.min()) if pos.size else 0.0
        self.n_rebuilds = 0
        self.n_partial_rebuilds = 0
        self.search_time_s = 0.0
        self.force_time_s = 0.0
        self._e_el = 0.0
        self._e_damp = 0.0
        self._e_fric = 0.0
        self._e_off = 0.0
        self._w_prev = 1.0
        self._legacy_nodes = None  # (fd, ft) nodal forces of a checkpoint from before per-pair booking
        self._pairs = np.empty((0, 2), np.int64)
        self._node_disp = np.zeros(n)  # scratch: node displacements since the last pair-list build [m]
        self._disp_el = np.zeros(self._el.shape[0])  # largest node residual per element [m] (skin test)
        self._sigma = 1.0  # smallest singular value of the skin test's affine map
        self._mom = np.zeros((6, 3))  # scratch of the skin test
        self._credit = np.full(self._el.shape[0], 0.5 * self._skin)  # skin credits (_credit_margins) [m]
        self._skin_el = np.full(self._el.shape[0], self._skin)  # each element's skin at its last search [m]
        self._rate = np.zeros(self._el.shape[0])  # recent residual speed per element [m per step]
        self._steps_since = 0  # skin tests since the last build
        self._axial_now = False  # the skin test goes straight to the fitted axial map (till the next build)
        self._margin = np.zeros(self._el.shape[0])  # skin margins now [m]
        self._r_hi = 2.0 * float(self._r.max()) if self._r.size else 0.0
        self._r_lo = 2.0 * float(self._r.min()) if self._r.size else 0.0
        el_len = np.linalg.norm(a["x0"][self._el[:, 1]] - a["x0"][self._el[:, 0]], axis=1)
        self._l_typ = float(np.median(el_len[el_len > 0])) if np.any(el_len > 0) else 1.0
        self._prepare_arrays(a)
        self._alloc(0)
        self._x_ref = a["x0"].copy()
        # a writable copy: the same kernel signatures as the steps' (a read-only x0 would load
        # a second compiled version of each kernel at the first rebuild of the run)
        self._rebuild(np.array(a["x0"], np.float64))
        self._initial_overclosures(a["x0"])
        self._prepared = True

    def _prepare_arrays(self, a: dict) -> None:
        """Hook for subclasses: more arrays from :func:`system_arrays` before the first build."""

    def _initial_overclosures(self, x0: np.ndarray) -> None:
        """Find the initial penetrations at ``x0`` (``initial_overclosures``) and treat them as
        ``overclosure`` says: one force evaluation at rest with the pair rules of the steps."""
        self._disp_el[:] = 0.0
        e_unit = self._unit_evaluation(x0)
        over = self._p_fn > 0  # pairs that act (count, depth)
        under = self._p_gap < 0  # every overclosed pair: stress-free for "keep" and "ramp"
        gap = self._p_gap.copy()
        self._p_fn[:] = 0.0
        self.initial_overclosures = {"count": int(over.sum()),
                                     "max_depth_m": float(-gap[over].min()) if over.any() else 0.0}
        if over.any():
            logger.warning("%d initial contact overclosure(s), deepest %.3g m (%s)",
                           over.sum(), self.initial_overclosures["max_depth_m"],
                           {"report": "pushed apart from t = 0", "keep": "kept stress-free",
                            "ramp": f"ramped out over {self.overclosure_ramp_s} s"}[self.overclosure])
            if self.overclosure != "report":
                self._off[under] = gap[under]
                self._unbias_offsets(x0)
            else:  # stored at t = 0: the integrator books it as initial energy (no spurious energy)
                self._e_el = self.stiffness_N_m * e_unit

    def _unit_evaluation(self, x0: np.ndarray) -> float:
        """Pair forces at rest at ``x0`` with unit stiffness; returns the elastic energy per N/m."""
        return _k._pair_forces(
            x0, np.zeros_like(x0), self._el, self._r, self._m, self._pairs, self._g_start, self._g_ent, self._grp_a,
            self._grp_b, self._g_mark, self._g_sw, self._groups, self._drop, self._nbr, self._ut, self._slip, self._off,
            1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, self._p_fn, self._p_ft, self._p_n, self._p_s, self._p_t, self._p_gap,
            self._p_fd, self._g_ref, self._disp_el, 1.0, self._work, self._slots, self._smooth, self._p_live)[0]

    def _unbias_offsets(self, x0: np.ndarray) -> None:
        """Offsets for stress-free initial contact under the soft group minimum.

        With every overclosed pair at zero gap, a group of n of them has a soft minimum of
        ``-w log n`` (a force); each pair that still acts has its offset lowered by ``w log 2``
        (its term of the group sum halves) until none acts: at most ~log2 of the largest group.
        """
        if self._smooth <= 0.0:
            return
        step = self._smooth * math.log(2.0)
        for _ in range(64):
            self._unit_evaluation(x0)
            act = self._p_fn > 0
            if not act.any():
                break
            self._off[act] -= step
        self._p_fn[:] = 0.0
        self._p_fd[:] = 0.0
        self._p_ft[:] = 0.0

    def add_forces(self, t: float, dt: float, x: np.ndarray, v: np.ndarray, f: np.ndarray,
                   m: np.ndarray) -> None:
        """Add contact forces [N] at time ``t`` [s] to ``f`` (N, 3) in place (no nodal moments)."""
        x = np.ascontiguousarray(x, np.float64)
        v = np.ascontiguousarray(v, np.float64)
        t0 = time.perf_counter()
        e_d = e_f = 0.0
        if self._legacy_nodes is not None:
            e_d -= 0.5 * float(dt) * _k._power(self._legacy_nodes[0], v)
            e_f -= 0.5 * float(dt) * _k._power(self._legacy_nodes[1], v)
            self._legacy_nodes = None
        pd, pf = self._skin_test(x, v, float(dt))
        e_d += pd
        e_f += pf
        t1 = time.perf_counter()
        if self.overclosure == "ramp":
            w = _smooth_weight(float(t), self.overclosure_ramp_s)
        else:
            w = 1.0
        e_el, e_d1, e_f1, e_o = (_k._pair_forces_par if self._par else _k._pair_forces)(
            x, v, self._el, self._r, self._m, self._pairs, self._g_start, self._g_ent, self._grp_a, self._grp_b,
            self._g_mark, self._g_sw, self._groups, self._drop, self._nbr,
            self._ut, self._slip, self._off, w, self._w_prev,
            self.stiffness_N_m, self.tangential_stiffness_N_m, self.damping_ratio,
            self.friction_static, self.friction, float(dt),
            self._p_fn, self._p_ft, self._p_n, self._p_s, self._p_t, self._p_gap, self._p_fd,
            self._g_ref, self._disp_el, self._sigma, self._work, self._slots,
            self._smooth, self._p_live)  # pairs provably apart since the build: skipped
        e_d += e_d1  # this step's first half and the previous step's second half
        e_f += e_f1
        self._w_prev = w
        self._e_el = e_el
        self._e_damp += e_d
        self._e_fric += e_f
        self._e_off += e_o
        out = f if f.dtype == np.float64 and f.flags.c_contiguous else np.zeros(f.shape)
        bufs = self._pooled("scatter", (self._scatter_cuts.size - 2, out.shape[0], 3), np.float64, None)
        self.n_active = (_k._scatter_forces_par if self._par else _k._scatter_forces)(
            self._el, self._pairs, self._p_fn, self._p_ft, self._p_n, self._p_s, self._p_t, out, x, self._p_fd,
            self._groups, self._p_live, self._scatter_cuts, bufs)
        if out is not f:
            f += out
        t2 = time.perf_counter()
        self.search_time_s += t1 - t0
        self.force_time_s += t2 - t1

    def _skin_test(self, x: np.ndarray, v: np.ndarray, dt: float) -> tuple[float, float]:
        """The Verlet skin test at ``x``, and a (partial) rebuild when it fails; returns the last
        step's second half of damping and friction work [J] booked before its pairs go."""
        self._steps_since += 1
        if not self._axial_now:  # (once the translations and the affine map failed, till the next build)
            _, self._sigma = _k._affine_skin_test(x, self._x_ref, self._xc, self._minv, self._skin,
                                                  self._r_hi, self._r_lo, self._el, self._node_disp,
                                                  self._disp_el, self._mom, self._par)
            least = _k._credit_margins(self._credit, self._r, self._disp_el, self._sigma, self._margin, self._par)
            if 2.0 * least > _k._SKIN_TOL * self._skin:
                return 0.0, 0.0
            self._axial_now = True
        # the fitted map: affine plus a piecewise-linear field along the axis (a stretch that
        # is not uniform along the yarn); its margins decide, and pick the elements to search
        self._sigma = _k._axial_map_residuals(x, self._x_ref, self._xc, self._minv, self._axis, self._z0,
                                              self._zh, self._n_slab, self._el, self._node_disp,
                                              self._disp_el, self._mom, self._par)
        least = _k._credit_margins(self._credit, self._r, self._disp_el, self._sigma, self._margin, self._par)
        if 2.0 * least > _k._SKIN_TOL * self._skin:
            return 0.0, 0.0
        pending = self._pending_work(v, dt)
        self._rebuild(x, partial=True)
        return pending

    def _pending_work(self, v: np.ndarray, dt: float) -> tuple[float, float]:
        """Second half of the last step's damping and friction work [J] at velocities ``v``."""
        return _k._pending_work(self._el, self._pairs, v, self._p_fd, self._p_ft, self._p_n,
                                self._p_s, self._p_t, dt)

    def stable_dt(self) -> float:
        """Stable step of the penalty springs, ``sqrt(m_min / (c max(k_n, k_t)))`` [s].

        With ``pairing="groups"`` a contact at a node of both chains is carried by up to
        four pairs of weight 1/2 (up to ``2 k`` on one node), and a node pressed by two
        partner fibres at once (dense yarns) carries twice that: ``c = 4``. With ``"nodes"``
        ``c = 1`` (one contact per node). Measured on the tracked yarn's tension run: with
        ``c = 2`` an element blew up at 25 % strain, with ``c = 4`` it runs to 30 %. With the soft
        group minimum, ``c = 2`` on the 1 mm ring-spun yarn (μ 0.3, mass scaling 1e9) also ran
        away (the solver's kinetic-energy stop) after 1,100 steps at about 25 % strain.
        Contact damping above 0.3 shortens it by :func:`damped_step_factor`.
        """
        k = (4.0 if self._groups else 1.0) * max(self.stiffness_N_m, self.tangential_stiffness_N_m)
        if not (self._m_min > 0 and k > 0):
            return math.inf
        return math.sqrt(self._m_min / k) * damped_step_factor(self.damping_ratio)

    def energies(self) -> dict[str, float]:
        """Contact energies [J]; their sum is the work done against the contact forces."""
        return {"contact_elastic_J": float(self._e_el), "contact_damping_J": float(self._e_damp),
                "friction_dissipated_J": float(self._e_fric), "contact_overclosure_J": -float(self._e_off)}

    def outputs(self) -> dict[str, np.ndarray]:
        """Contact measures of the last step.

        Returns
        -------
        dict of arrays:
            ``normal_force_N``, ``friction_force_N`` (N,) per node (pair forces split
            by the closest-point weights, summed as magnitudes); ``in_contact`` (N,) bool
            (normal force > 0); per fibre (F = max fibre id + 1):
            ``fibre_normal_force_N``, ``fibre_friction_force_N`` (totals),
            ``fibre_nodes_in_contact`` (int), ``fibre_mean_normal_force_N`` and
            ``fibre_mean_friction_force_N`` (total / nodes in contact, 0 where none);
            scalars (0-d): ``contact_count`` (pairs in contact), ``sliding_count`` (of
            those, pairs sliding: friction at the Coulomb cap), ``nodes_in_contact``,
            ``friction_dissipated_J``, ``contact_damping_J``.
        """
        n = self._m.shape[0]
        fn = np.zeros(n)
        ft = np.zeros(n)
        _k._node_magnitudes(self._el, self._pairs, self._p_fn, self._p_ft, self._p_s, self._p_t, n, fn, ft)
        inc = fn > 0
        nf = int(self._fibre.max()) + 1 if self._fibre.size else 0
        ok = self._node_fibre >= 0
        nfib = self._node_fibre[ok]
        tot_n = np.bincount(nfib, weights=fn[ok], minlength=nf)
        tot_t = np.bincount(nfib, weights=ft[ok], minlength=nf)
        cnt = np.bincount(nfib, weights=inc[ok].astype(float), minlength=nf).astype(np.int64)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_n = np.where(cnt > 0, tot_n / np.maximum(cnt, 1), 0.0)
            mean_t = np.where(cnt > 0, tot_t / np.maximum(cnt, 1), 0.0)
        return {"normal_force_N": fn, "friction_force_N": ft, "in_contact": inc,
                "fibre_normal_force_N": tot_n, "fibre_friction_force_N": tot_t,
                "fibre_nodes_in_contact": cnt, "fibre_mean_normal_force_N": mean_n,
                "fibre_mean_friction_force_N": mean_t,
                "contact_count": np.array(int((self._p_fn > 0).sum())),
                "sliding_count": np.array(int(((self._p_fn > 0) & self._slip).sum())),
                "nodes_in_contact": np.array(int(inc.sum())),
                "friction_dissipated_J": np.array(self._e_fric),
                "contact_damping_J": np.array(self._e_damp)}

    def history_row(self) -> dict[str, float]:
        """Scalars for a history record: ``contact_count``, ``sliding_count``, ``nodes_in_contact``,
        ``friction_dissipated_J``, ``contact_damping_J``, ``contact_elastic_J`` (the last step)."""
        act = self._p_fn > 0
        # a node counts when its share of a pair force is > 0 (as in outputs())
        o_n = np.zeros(self._m.shape[0])
        o_t = np.zeros(self._m.shape[0])
        _k._node_magnitudes(self._el, self._pairs, self._p_fn, self._p_ft, self._p_s, self._p_t,
                            self._m.shape[0], o_n, o_t)
        return {"contact_count": float(act.sum()), "sliding_count": float((act & self._slip).sum()),
                "nodes_in_contact": float((o_n > 0).sum()), "friction_dissipated_J": float(self._e_fric),
                "contact_damping_J": float(self._e_damp), "contact_elastic_J": float(self._e_el)}

    def get_state(self) -> dict:
        """Friction history, pair list and energy accumulators (numpy arrays and floats)."""
        return {"pairs": self._pairs.copy(), "ut": self._ut.copy(), "slip": self._slip.copy(),
                "off": self._off.copy(), "x_ref": self._x_ref.copy(), "e_el": self._e_el,
                "e_damp": self._e_damp, "e_fric": self._e_fric, "e_off": self._e_off,
                "w_prev": self._w_prev, "n_rebuilds": self.n_rebuilds,
                "p_fd": self._p_fd.copy(), "p_ft": self._p_ft.copy(), "p_n": self._p_n.copy(),
                "p_s": self._p_s.copy(), "p_t": self._p_t.copy(), "credit": self._credit.copy(),
                "skin_el": self._skin_el.copy(), "rate": self._rate.copy(), "steps_since": self._steps_since,
                "axial_now": self._axial_now, "n_partial_rebuilds": self.n_partial_rebuilds, "pairing": self.pairing}

    def set_state(self, d: dict) -> None:
        """Restore :meth:`get_state` output (after :meth:`prepare` on the same system)."""
        if not self._prepared:
            raise _input_error("call prepare() before set_state()")
        self._check_state_pairing(d, self.pairing)  # (states before 2026-12-22 do not say)
        pairs = np.ascontiguousarray(d["pairs"], np.int64).reshape(-1, 2)
        self._pairs = pairs
        self._alloc(pairs.shape[0])
        self._ut[:] = d["ut"]
        self._slip[:] = d["slip"]
        self._off[:] = d["off"]
        self._restore_list_state(d)
        self._w_prev = float(d["w_prev"])
        if "p_fd" in d:  # the last step's forces: the second half of their work is still to book
            for key in ("p_fd", "p_ft", "p_n", "p_s", "p_t"):
                getattr(self, "_" + key)[:] = d[key]
        elif "fd_nodes" in d:  # checkpoints from before the per-pair booking keep nodal forces
            self._legacy_nodes = (np.array(d["fd_nodes"], np.float64), np.array(d["ft_nodes"], np.float64))
        _k._live_flags(self._ut, self._slip, self._p_fn, self._p_fd, self._p_ft, self._p_live)

    def _check_state_pairing(self, d: dict, unlabelled: str) -> None:
        """Refuse a state from another pairing (``unlabelled``: what a state that does not say is from)."""
        was = str(d.get("pairing", unlabelled))
        if was != self.pairing:
            raise _input_error(f'this state is from a pairing = "{was}" contact, not "{self.pairing}": set '
                               f'[contact] pairing = "{was}" in the scene to resume it (pairing = "auto", the '
                               'default, ran "groups" before 2026-12-22)')

    def _restore_list_state(self, d: dict) -> None:
        """The build positions, their gaps, skin credits, energy accumulators and rebuild counts
        of a state (after ``self._pairs`` and ``self._g_ref`` of its size are set)."""
        self._x_ref = np.ascontiguousarray(d["x_ref"], np.float64).copy()
        self._set_reference()
        _k._pair_gaps(self._x_ref, self._el, self._r, self._pairs, self._g_ref)
        self._e_el = float(d["e_el"])
        self._e_damp = float(d["e_damp"])
        self._e_fric = float(d["e_fric"])
        self._e_off = float(d["e_off"])
        self.n_rebuilds = int(d["n_rebuilds"])
        self.n_partial_rebuilds = int(d.get("n_partial_rebuilds", 0))
        # skin credits (checkpoints from before partial rebuilds: lists from full builds, skin / 2)
        credit = np.asarray(d.get("credit", np.full(self._el.shape[0], 0.5 * self._skin)), np.float64)
        if credit.shape != self._credit.shape:
            raise _input_error(f"state 'credit' has shape {credit.shape}, expected {self._credit.shape}")
        self._credit[:] = credit
        # the elements' own skins and speeds (checkpoints from before adaptive skins: one skin)
        for key, fill in (("skin_el", self._skin), ("rate", 0.0)):
            val = np.asarray(d.get(key, np.full(self._el.shape[0], fill)), np.float64)
            if val.shape != self._credit.shape:
                raise _input_error(f"state {key!r} has shape {val.shape}, expected {self._credit.shape}")
            getattr(self, "_" + key)[:] = val
        self._steps_since = int(d.get("steps_since", 0))
        self._axial_now = bool(d.get("axial_now", False))

    @property
    def uses_threads(self) -> bool:
        """Whether the contact kernels run on numba threads (set by :meth:`prepare`): a
        :class:`~solver.integrate.Simulation` with ``parallel=None`` then runs the beams on them too."""
        return bool(getattr(self, "_par", False))

    # ------------------------------------------------------------------ internals
    @property
    def n_pairs(self) -> int:
        return int(self._pairs.shape[0])

    @property
    def pairs(self) -> np.ndarray:
        """(P, 2) int64 candidate element pairs of the current Verlet list (read-only copy)."""
        return self._pairs.copy()

    def _alloc(self, p: int, history_fill: bool = True) -> None:
        """Pair arrays for ``p`` pairs (pooled), the groups of ``self._pairs``; ``history_fill=False``
        leaves the friction history (``ut``, ``slip``, ``off``) unset for the caller to fill."""
        if self._groups:
            if self._par_rebuild:  # element ranges over threads (the same ids)
                import numba

                nt = numba.get_num_threads()
                parts = (np.arange(nt + 1, dtype=np.int64) * self._el.shape[0]) // nt
                self._grp_a, self._grp_b, self._n_grp = _k._pair_groups_parts(self._pairs, self._chain, parts, True)
            else:
                self._grp_a, self._grp_b, self._n_grp = _k._pair_groups(self._pairs, self._chain, self._n_chain)
            self._g_start, self._g_ent = _k._group_ends(self._grp_a, self._grp_b, self._n_grp)
            self._g_mark = self._pooled("g_mark", (self._n_grp,), np.uint8, 0)
            self._g_sw = np.empty(self._n_grp)  # side weights, one per group (read once per group)
            _k._side_weights(self._pairs, self._chain, self._side_weight, self._grp_a, self._grp_b, self._g_sw)
        else:  # the node rules never read the groups
            self._grp_a = self._grp_b = np.zeros(p, np.int64)
            self._g_start = self._g_ent = np.zeros(1, np.int64)
            self._g_mark = np.zeros(0, np.uint8)
            self._g_sw = np.zeros(0)
            self._n_grp = 0
        # pooled arrays (views, refilled): no fresh pages per rebuild while P fits; the friction
        # history alternates between two pools (the rebuild transfers from the old one)
        self._flip = 1 - getattr(self, "_flip", 0)
        h = str(self._flip)
        self._ut = self._pooled("ut" + h, (p, 3), np.float64, 0.0 if history_fill else None)
        self._slip = self._pooled("slip" + h, (p,), np.bool_, False if history_fill else None)
        self._off = self._pooled("off" + h, (p,), np.float64, 0.0 if history_fill else None)
        self._p_fn = self._pooled("p_fn", (p,), np.float64, 0.0)
        self._p_ft = self._pooled("p_ft", (p, 3), np.float64, 0.0)
        self._p_n = self._pooled("p_n", (p, 3), np.float64, 0.0)
        self._p_s = self._pooled("p_s", (p,), np.float64, 0.0)
        self._p_t = self._pooled("p_t", (p,), np.float64, 0.0)
        self._p_gap = self._pooled("p_gap", (p,), np.float64, np.nan)
        self._p_fd = self._pooled("p_fd", (p,), np.float64, 0.0)
        # the pair kernel's flags (a superset of the pairs holding forces or history is fine: zeros
        # left where forces were reset by hand, as in prepare(), only cost their loads)
        self._p_live = self._pooled("p_live", (p,), np.uint8, 0 if history_fill else None)
        self._g_ref = np.zeros(p)  # gaps at the last build [m] (filled by _rebuild / set_state)
        self._work = self._pooled("work", (2, p), np.float64, None)  # scratch of the pair kernel
        self._slots = self._pooled("slots", (2 * p, 2), np.float64, None)  # (per pair end, for the groups)
        self._scatter_cuts = _scatter_cuts(p)  # pair ranges of the scatter
        self.n_active = 0

    def _pooled(self, name: str, shape: tuple, dtype, fill) -> np.ndarray:
        """A C-contiguous view of ``shape`` into the pooled array ``name`` (grown by 25 % when too
        small), filled with ``fill`` unless None."""
        n = int(np.prod(shape))
        pool = self.__dict__.setdefault("_pool", {})
        base = pool.get(name)
        if base is None or base.size < n:
            base = np.empty(n + n // 4 + 16, dtype)
            pool[name] = base
        a = base[:n].reshape(shape)
        if fill is not None:
            a.fill(fill)
        return a

    def _rebuild(self, x: np.ndarray, partial: bool = False) -> None:
        """New pair list at ``x``: full, or (``partial``, margins of this step's skin test in
        ``self._margin``) only the pairs of the elements whose margin ran low searched again."""
        self._observe_speeds()
        self._steps_since = 0  # (the skin test's state of this build)
        self._axial_now = False
        if partial:
            hot = self._margin < _PARTIAL_MARGIN * self._skin_el  # (margins of the skin test's fitted map)
            if hot.sum() <= _PARTIAL_MAX_SHARE * hot.size:
                self._size_skins(hot)
                self._partial_rebuild(x, hot)
                return
        self._size_skins(None)
        new, g_ref = self._search(_k._build_pairs_gaps, x)
        np.multiply(self._skin_el, 0.5, out=self._credit)
        self._install(new, g_ref, x)

    def _partial_rebuild(self, x: np.ndarray, hot: np.ndarray) -> None:
        """Search again from the ``hot`` elements only; keep the other elements' pairs.

        The elements not searched keep their margins as credits: a pair of two of them missing
        from the list has a gap above the sum of its margins now (:func:`_k._credit_margins`),
        so the list stays a valid Verlet list with the build at ``x``; the searched ones (and
        every oversize element, which the search marks) get half their skin again.
        """
        new_p, new_g = self._search(_k._hot_pairs_gaps, x, hot)  # (marks oversize hot)
        new, g_ref = _k._merge_partial(self._pairs, hot, new_p, new_g, x, self._el, self._r, self._par_rebuild)
        self._partial_credits(hot)
        self._install(new, g_ref, x)

    def _search(self, kernel, x: np.ndarray, *extra) -> tuple[np.ndarray, np.ndarray]:
        """``kernel`` (:func:`_k._build_pairs_gaps`, or :func:`_k._hot_pairs_gaps` with ``extra`` =
        ``(hot,)``) at ``x`` with the elements' current skins: serial, or over the threads when the
        rebuild runs on them (chunks to whichever thread is free; the same list either way)."""
        args = (x, self._el, self._r, self._skin_el, self._fibre, self._s_lo, self._s_hi, self.exclusion_radii,
                *extra)
        if not self._par_rebuild:
            return kernel(*args)
        import numba

        nt = numba.get_num_threads()
        with numba.parallel_chunksize(1):  # (a shared machine)
            return kernel(*args, parallel=True, n_chunks=8 * nt, n_parts=nt)

    def _partial_credits(self, hot: np.ndarray) -> None:
        """The skin credits after a partial search from ``hot`` (with the oversize elements it
        marked): the margins for the others, half their skin for the searched ones."""
        np.minimum(self._margin, 0.5 * self._skin_el, out=self._credit)
        self._credit[hot] = 0.5 * self._skin_el[hot]
        self.n_partial_rebuilds += 1

    def _observe_speeds(self) -> None:
        """Each element's recent residual speed [m per step]: its residual since the last build
        per skin test, or half the speed before, whichever is larger (``adaptive_skin``)."""
        if self.adaptive_skin and self._steps_since > 0:
            np.maximum(self._disp_el / self._steps_since, 0.5 * self._rate, out=self._rate)

    def _size_skins(self, searched: np.ndarray | None) -> None:
        """The skins of the elements about to be searched (``searched`` (E,) bool, None: all):
        ``2 _SKIN_STEPS`` times their recent speed, between the skin and ``_SKIN_MAX_FACTOR``
        times it, so that half of it (the credit) lasts ``_SKIN_STEPS`` steps (``adaptive_skin``).

        Every pair missing from the list stays farther apart than the sum of the two credits: a
        search lists each pair within ``(s_i + s_j) / 2`` of the skins the search reads, and an
        element not searched keeps a credit of at most half its skin."""
        if not self.adaptive_skin:
            return
        want = np.clip(2.0 * _SKIN_STEPS * self._rate, self._skin, _SKIN_MAX_FACTOR * self._skin)
        if searched is None:
            self._skin_el[:] = want
        else:
            self._skin_el[searched] = want[searched]

    def _install(self, new: np.ndarray, g_ref: np.ndarray, x: np.ndarray) -> None:
        """Make ``new`` (gaps ``g_ref`` at ``x``) the pair list, carrying the friction history over."""
        old, ut, slip, off = self._pairs, self._ut, self._slip, self._off
        self._pairs = new
        self._alloc(new.shape[0], history_fill=False)  # (the transfer writes every pair's history)
        _k._transfer_history(old, new, max(self._el.shape[0], 1), ut, slip, off, self._ut, self._slip, self._off,
                             self._p_live)
        self._x_ref[:] = x
        self._set_reference()
        self._g_ref = g_ref  # gaps at the build: skip bounds
        self._disp_el[:] = 0.0
        self._sigma = 1.0
        self.n_rebuilds += 1

    def _set_reference(self) -> None:
        """Centroid and inverse second moment of the build positions (the skin test's affine fit)."""
        xr = self._x_ref
        self._xc = xr.mean(axis=0) if xr.shape[0] else np.zeros(3)
        d = xr - self._xc
        mm = d.T @ d
        self._minv = np.ascontiguousarray(np.linalg.pinv(mm, rcond=1e-10, hermitian=True))
        # the axis of the fitted map's piecewise-linear field: the reference's principal axis,
        # slabs of about _SLAB_ELEMENTS median elements over the whole span
        self._axis = np.ascontiguousarray(np.linalg.eigh(mm)[1][:, -1])
        z = d @ self._axis
        self._z0 = float(z.min()) if z.size else 0.0
        span = float(z.max()) - self._z0 if z.size else 0.0
        self._n_slab = int(min(max(span // (_SLAB_ELEMENTS * self._l_typ), 1), _MAX_SLABS))
        self._zh = span / self._n_slab if span > 0 else 1.0
