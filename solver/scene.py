"""TOML scene files: load, validate, override.

A scene names everything one run needs (``DESIGN.md`` section *Scenes*)::

    [geometry]
    fibres = "fibres.csv"          # fibre CSV; or [geometry.phantom], [geometry.sve], [geometry.helix]
    fibre_radius_um = 5            # used where the CSV has no radius_um
    element_length_um = 15
    [material]                     # PET defaults from REFERENCE.md (name = "carbon" for seed 002)
    [contact]                      # absent: no contact search at all
    friction = 0.3
    [load]
    kind = "yarn-tension"          # or "friction-study", "sve-shear", "fibre-tension", "bundle-tension"
    end_rotation = "restricted"    # or "free"
    strain = 0.3
    rate_mm_per_min = 100
    mass_scaling = 1e9
    [output]
    history = ["force", "energy"]
    fibres = ["max_principal_stress", "friction", "normal_force", "migration"]
    frames = 10

:func:`load_scene` reads the file with :mod:`tomllib` into the frozen
:class:`Scene` dataclass; every section checks its keys, types, units and
ranges in ``__post_init__`` and an unknown or bad key raises
:class:`~ct2fibre.InputError` naming the key and the allowed values.
:func:`scene_from_dict` does the same for an in-memory mapping, and
:meth:`Scene.with_overrides` returns a copy with dotted keys replaced
(``{"contact.friction": 0.1}``), which sweeps use.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ct2fibre._shared.errors import InputError, file_error

__all__ = [
    "Scene",
    "GeometryConfig",
    "PhantomConfig",
    "SVEConfig",
    "HelixConfig",
    "MaterialConfig",
    "ContactConfig",
    "LoadConfig",
    "OutputConfig",
    "SolverConfig",
    "load_scene",
    "scene_from_dict",
    "scene_to_toml",
    "LOAD_KINDS",
    "NODE_CHAIN_LOADS",
    "HISTORY_OUTPUTS",
    "FIBRE_OUTPUTS",
]

#: Load kinds a scene may name (``[load] kind``).
LOAD_KINDS = ("yarn-tension", "friction-study", "sve-shear", "fibre-tension", "bundle-tension")
#: ``[output] history`` entries: columns groups of ``history.csv``.
HISTORY_OUTPUTS = ("force", "energy", "moment", "diameter", "contact")
#: ``[output] fibres`` entries: per-fibre tables written at each record.
FIBRE_OUTPUTS = ("max_principal_stress", "friction", "normal_force", "migration")
END_ROTATIONS = ("restricted", "free")
MATERIAL_NAMES = ("PET", "carbon")

#: Load kinds whose ``[contact] pairing = "auto"`` runs the node-chain contact
#: (:meth:`ContactConfig.pairing_for`).
NODE_CHAIN_LOADS = ("yarn-tension", "friction-study", "bundle-tension")


# --------------------------------------------------------------------------- checks
def _where(section: str, key: str) -> str:
    return f"[{section}] {key}" if section else key


def _num(section: str, key: str, value: Any, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, unit: str = "", allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{_where(section, key)} must be a number{' in ' + unit if unit else ''}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{_where(section, key)} must be finite, got {value!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        rel = ">" if lo_open else "≥"
        raise InputError(f"{_where(section, key)} must be {rel} {lo:g}{' ' + unit if unit else ''}, got {value!r}")
    if hi is not None and v > hi:
        raise InputError(f"{_where(section, key)} must be ≤ {hi:g}{' ' + unit if unit else ''}, got {value!r}")
    return v


def _int(section: str, key: str, value: Any, *, lo: int | None = None, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"{_where(section, key)} must be an integer, got {value!r}")
    if lo is not None and value < lo:
        raise InputError(f"{_where(section, key)} must be ≥ {lo}, got {value!r}")
    return int(value)


def _choice(section: str, key: str, value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise InputError(
            f"{_where(section, key)} = {value!r} is not allowed; use one of: {', '.join(map(repr, allowed))}"
        )
    return value


def _choices(section: str, key: str, value: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise InputError(f"{_where(section, key)} must be a list of strings from {list(allowed)}, got {value!r}")
    for v in value:
        _choice(section, key, v, allowed)
    return tuple(dict.fromkeys(value))


def _known(section: str, d: dict, allowed: tuple[str, ...]) -> None:
    if not isinstance(d, dict):
        raise InputError(f"[{section}] must be a table, got {d!r}")
    bad = [k for k in d if k not in allowed]
    if bad:
        raise InputError(
            f"[{section}] has unknown key(s) {', '.join(map(repr, bad))}; allowed keys: {', '.join(allowed)}"
        )


def _fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class PhantomConfig:
    """``[geometry.phantom]``: fibres of a synthetic yarn from :func:`ct2fibre.phantom.make_phantom`.

    Parameters
    ----------
    preset : str
        Phantom preset name (e.g. ``"ring-spun"``).
    seed : int
        Random seed of the phantom.
    length_um : float, optional
        Crop the phantom's fibres to this length along the yarn axis (μm), from its bottom.
    params : dict, optional
        ``[geometry.phantom.params]``: any :class:`ct2fibre.phantom.PhantomParams` field to
        override in the preset, e.g. ``n_slices = 120`` (a shorter yarn) or ``n_fibres = 7``.
    """

    preset: str = "ring-spun"
    seed: int = 0
    length_um: float | None = None
    params: dict | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.preset, str) or not self.preset:
            raise InputError(f"[geometry.phantom] preset must be a preset name string, got {self.preset!r}")
        _int("geometry.phantom", "seed", self.seed, lo=0)
        _num("geometry.phantom", "length_um", self.length_um, lo=0, lo_open=True, unit="μm", allow_none=True)
        if self.params is not None:
            if not isinstance(self.params, dict):
                raise InputError(f"[geometry.phantom] params must be a table of phantom parameters, "
                                 f"got {self.params!r}")
            try:
                from ct2fibre.phantom import PhantomParams
            except ImportError:  # pragma: no cover - the phantom package ships with ct2fibre
                return
            known = {f.name for f in dataclasses.fields(PhantomParams)}
            bad = sorted(set(self.params) - known)
            if bad:
                raise InputError(f"[geometry.phantom.params] unknown phantom parameter(s) {', '.join(bad)}; "
                                 f"known: {', '.join(sorted(known))}")


@dataclass(frozen=True)
class SVEConfig:
    """``[geometry.sve]``: a statistical volume element of curved fibres (seed 002).

    Parameters
    ----------
    side_length_radii : float
        SVE side length a in mean fibre radii (seed: 15, 30, 50; standard 50).
    kappa : float
        Length-to-width ratio κ (length along the fibres = κ·a; seed: 1 or 2, standard 2).
    fibre_volume_content : float
        Fibre volume content in (0, 0.9) (seed: 0.55).
    diameter_mean_um, diameter_sd_um : float
        Normal distribution of fibre diameters (seed: 7.41 ± 0.315 μm).
    seed : int
        Random seed of the first replicate; replicate k uses ``seed + k``.
    replicates : int
        How many SVEs a sweep averages (seed: 5).
    """

    side_length_radii: float = 50.0
    kappa: float = 2.0
    fibre_volume_content: float = 0.55
    diameter_mean_um: float = 7.41
    diameter_sd_um: float = 0.315
    seed: int = 0
    replicates: int = 5

    def __post_init__(self) -> None:
        s = "geometry.sve"
        _num(s, "side_length_radii", self.side_length_radii, lo=2, unit="mean radii")
        _num(s, "kappa", self.kappa, lo=0, lo_open=True)
        _num(s, "fibre_volume_content", self.fibre_volume_content, lo=0, lo_open=True, hi=0.9)
        _num(s, "diameter_mean_um", self.diameter_mean_um, lo=0, lo_open=True, unit="μm")
        _num(s, "diameter_sd_um", self.diameter_sd_um, lo=0, unit="μm")
        _int(s, "seed", self.seed, lo=0)
        _int(s, "replicates", self.replicates, lo=1)


@dataclass(frozen=True)
class HelixConfig:
    """``[geometry.helix]``: an ideal helical bundle (or one straight fibre) built analytically.

    Fibres lie on rings around the yarn axis (z): ring k (k ≥ 1) holds ``6·k`` fibres at radius
    ``k · ring_spacing_um``, a centre fibre sits on the axis; every fibre of one ring has the same
    helix angle θ with tan θ = 2π·r·twist. ``n_fibres = 1`` gives a single straight fibre.

    Parameters
    ----------
    n_fibres : int
        Number of fibres (filled ring by ring from the centre).
    length_um : float
        Bundle length along z (μm).
    twist_turns_per_cm : float
        Twist of the helices (turns per cm; the study's yarn: 7.04). 0 gives straight fibres.
    ring_spacing_um : float, optional
        Radial distance between rings (μm); default two fibre radii (touching neighbours).
    staple_cut : bool
        Cut every fibre inside the outermost ring once (at a position staggered around the ring,
        between 30 % and 70 % of the length, leaving a gap of one element): each piece reaches
        only one end face, so it carries load to the other end only through friction with its
        neighbours, pressed on by the continuous outer ring (a staple yarn in miniature).
    """

    n_fibres: int = 7
    length_um: float = 1000.0
    twist_turns_per_cm: float = 7.04
    ring_spacing_um: float | None = None
    staple_cut: bool = False

    def __post_init__(self) -> None:
        s = "geometry.helix"
        _int(s, "n_fibres", self.n_fibres, lo=1)
        _num(s, "length_um", self.length_um, lo=0, lo_open=True, unit="μm")
        _num(s, "twist_turns_per_cm", self.twist_turns_per_cm, lo=0, unit="turns/cm")
        _num(s, "ring_spacing_um", self.ring_spacing_um, lo=0, lo_open=True, unit="μm", allow_none=True)
        if not isinstance(self.staple_cut, bool):
            raise InputError(f"[geometry.helix] staple_cut must be true or false, got {self.staple_cut!r}")


@dataclass(frozen=True)
class GeometryConfig:
    """``[geometry]``: where the fibres come from and how they are discretised.

    Exactly one source: ``fibres`` (fibre CSV, tracked or truth; relative paths are relative to
    the scene file), ``model`` (a ``model.npz`` beam model), ``[geometry.phantom]``,
    ``[geometry.sve]`` or ``[geometry.helix]``.
    """

    fibres: str | None = None
    model: str | None = None
    fibre_radius_um: float = 5.0
    element_length_um: float = 15.0
    phantom: PhantomConfig | None = None
    sve: SVEConfig | None = None
    helix: HelixConfig | None = None

    def __post_init__(self) -> None:
        s = "geometry"
        _num(s, "fibre_radius_um", self.fibre_radius_um, lo=0, lo_open=True, unit="μm")
        _num(s, "element_length_um", self.element_length_um, lo=0, lo_open=True, unit="μm")
        for key in ("fibres", "model"):
            v = getattr(self, key)
            if v is not None and (not isinstance(v, str) or not v):
                raise InputError(f"[geometry] {key} must be a file path string, got {v!r}")
        sources = [k for k in ("fibres", "model", "phantom", "sve", "helix") if getattr(self, k) is not None]
        if len(sources) != 1:
            raise InputError(
                "[geometry] needs exactly one fibre source: fibres = \"file.csv\", model = \"model.npz\", "
                f"[geometry.phantom], [geometry.sve] or [geometry.helix]; got {sources or 'none'}"
            )

    @property
    def source(self) -> str:
        """The source kind: ``"fibres"``, ``"model"``, ``"phantom"``, ``"sve"`` or ``"helix"``."""
        return next(k for k in ("fibres", "model", "phantom", "sve", "helix") if getattr(self, k) is not None)


@dataclass(frozen=True)
class MaterialConfig:
    """``[material]``: fibre material; defaults are PET from REFERENCE.md.

    ``name = "carbon"`` starts from seed 002's carbon fibre; any of the other keys overrides
    one property (SI units: Pa, kg/m³).
    """

    name: str = "PET"
    density_kg_m3: float | None = None
    E1_Pa: float | None = None
    E2_Pa: float | None = None
    nu12: float | None = None
    nu23: float | None = None
    G12_Pa: float | None = None
    G23_Pa: float | None = None
    strength_Pa: float | None = None

    def __post_init__(self) -> None:
        _choice("material", "name", self.name, MATERIAL_NAMES)
        for key in ("density_kg_m3", "E1_Pa", "E2_Pa", "G12_Pa", "G23_Pa", "strength_Pa"):
            _num("material", key, getattr(self, key), lo=0, lo_open=True, allow_none=True)
        for key in ("nu12", "nu23"):
            _num("material", key, getattr(self, key), lo=-1, hi=0.5, allow_none=True)

    def overrides(self) -> dict[str, float]:
        """The properties set explicitly in the scene (SI)."""
        return {k: getattr(self, k) for k in _fields(MaterialConfig) if k != "name" and getattr(self, k) is not None}

    @property
    def strength(self) -> float:
        """Tensile strength used as breakage reference (Pa)."""
        if self.strength_Pa is not None:
            return float(self.strength_Pa)
        return 658e6 if self.name == "PET" else 4.137e9


@dataclass(frozen=True)
class ContactConfig:
    """``[contact]``: beam-to-beam contact. Absent section: no contact search at all.

    Parameters
    ----------
    friction : float
        Coulomb friction coefficient μ ≥ 0; 0 means frictionless (no tangential history kept).
    penalty_scale : float
        Multiplier on the contact provider's default penalty stiffness. Softer means a longer
        stable step and deeper penetration: 1 mm ring-spun yarn at 20 mm/min to 30 %, 0.6 took
        22 % fewer steps than 1 for a force 0.3-0.7 % lower (docs/solver.md, "the penalty and the
        step"; ``benchmarks/bench_yarn_penalty.py``).
    overclosure : {"keep", "report", "ramp"}
        Initial penetrations: ``"keep"`` takes them as the stress-free state (the study resolves
        overclosures strain-free), ``"report"`` pushes them apart from t = 0, ``"ramp"`` pushes
        them out over the first 5 % of the run.
    skin_um : float, optional
        Verlet skin of the contact search (μm): pairs closer than the radii plus the skin are
        listed, and the list is rebuilt once the motion since the last build could close the
        skin (a bound on the relative motion, see :class:`solver.BeamContact`). Default (none):
        the mean fibre radius. Larger: fewer rebuilds, more listed pairs.
    adaptive_skin : bool
        Default true: each element searched again gets a skin of its own, sized for 40 steps at
        its recent speed relative to the yarn's fitted motion, between ``skin_um`` and 8 times it
        (``adaptive_skin`` of :class:`solver.BeamContact`). In a dynamic run a few fast fibre
        pieces (0.1 % of the elements, 10-100 times the median speed) used up the skin of all
        every 5-6 steps; with their own skins the ring-spun yarn rebuilds 2.2-2.7 times less
        often, and its 15 mm run to 30 % took 30.5 against 44.4 min (docs/solver.md, "Skins of
        their own for the fast elements"). False: one skin for all (every run before 2026-12-25).
    pairing : {"auto", "groups", "nodes", "node-chain"}
        How fibres meet (:meth:`pairing_for`). ``"node-chain"``: each node against the nearest
        point of each partner fibre (:class:`solver.NodeChainContact`; one evaluation per node
        and partner instead of per segment pair, and each node's own stable step; not with
        ``overclosure = "ramp"``); ``"groups"``: segment pairs with a soft minimum per element
        and partner fibre (:class:`solver.BeamContact`, a continuous contact potential for
        kinked tracked fibres, which finds crossings at any angle); ``"nodes"``: segment pairs
        with node rules. ``"auto"`` (default): ``"node-chain"`` for the tension loads (fibres
        within a few degrees of their neighbours), else ``"groups"``. 1 mm ring-spun yarn,
        20 mm/min to 30 %: forces within 0.4 % of the group pairing's at 10, 20 and 30 %, 1.85x
        less CPU time (docs/solver.md, "Contact: node against partner chain").
    sides : {"auto", "one", "both"}
        With ``"node-chain"``: between two fibres of similar size, the nodes of one of them (the
        finer: in a yarn the thinner; on a tie the lower fibre id) against the other with weight 1 (``"one"``), or the
        nodes of each against the other with 1/2 (``"both"``: twice the entries; every node-chain
        run before 2026-12-25). ``"auto"`` (default): one side where the fibres lie nearly
        parallel to their partners (the nodes' sampling error at the pairs' angles, 99th
        percentile, at most 2 % of the radii: a tracked or phantom yarn), else both (a helical
        bundle whose ring crosses its core at 12-18°, or fibres not touching at the start); a
        checkpoint resumes with the sides it ran.
        3 mm ring-spun yarn, 100 mm/min to 30 %: one side 1.11 against 2.14 min wall (2.06
        against 3.83 min CPU), force at 30 % 36.592 against 36.596 N (docs/solver.md, "One side
        of each pair of fibres"). The group pairing is ``"both"`` only.
    smoothing_um : float, optional
        With ``"groups"``: width (μm) of the soft minimum over the segment pairs of one element
        and one partner fibre, which shares a line contact smoothly among its near-equal pairs
        (``smoothing_m`` of :class:`solver.BeamContact`). Default (none): 1 % of the median fibre
        radius; 0: the hard minimum (the energy balance of dense, dynamic yarns then drifts).
    damping_ratio : float
        Contact damping as a fraction of critical (normal and stick springs; ``damping_ratio`` of
        :class:`solver.BeamContact`), in [0, 1]. Default 0.3: it halves the energy that the
        penalty springs' step-to-step chatter in dense yarns puts into the normal contact. 1 mm
        ring-spun yarn, μ 0.3, 20 mm/min to 30 % (8,900 steps; the beam strains before the chord
        stretch): energy-balance error 2.05 % with 0.1, 0.92 % with 0.3, force at 30 % 18.96 N
        both. Above 0.3 the contact's stable step shortens with the damping
        (:func:`solver.contact.damped_step_factor`: 0.76 at 0.6, 0.56 at 1); at the 0.3 step 0.6
        over-damped the explicit step (chatter, the leap-frog kinetic energy turned negative).
    threads : {"auto", "serial", "rebuild", "parallel"}
        Numba threads for contact: ``"auto"`` (default) as ``"parallel"`` for models of at least
        ``solver.contact.PARALLEL_MIN_ELEMENTS`` (2,000) elements when numba has two threads or
        more, else serial; ``"serial"``: none; ``"rebuild"``: the pair-list rebuild only (the same
        list); ``"parallel"``: the rebuild and the pair forces (the same forces and trajectory,
        bit for bit). 3 mm ring-spun yarn at 20 % strain: 50 ms per step with both cores free
        against 88 ms serial; with another process keeping a core busy 82 against 77 ms
        (``OMP_WAIT_POLICY=PASSIVE``, which the command-line tools set unless it is set; 105 ms
        with OpenMP's spinning default). ``BeamContact(parallel=..., parallel_rebuild=...)``;
        independent of ``[solver] threads`` (the beams). Sweeps give each worker its share of
        the cores.
    """

    friction: float = 0.3
    penalty_scale: float = 1.0
    overclosure: str = "keep"
    skin_um: float | None = None
    pairing: str = "auto"
    smoothing_um: float | None = None
    threads: str = "auto"
    damping_ratio: float = 0.3
    sides: str = "auto"
    adaptive_skin: bool = True

    def __post_init__(self) -> None:
        _num("contact", "skin_um", self.skin_um, lo=0, lo_open=True, unit="μm", allow_none=True)
        if not isinstance(self.adaptive_skin, bool):
            raise InputError(f"{_where('contact', 'adaptive_skin')} must be true or false, got {self.adaptive_skin!r}")
        _num("contact", "damping_ratio", self.damping_ratio, lo=0, hi=1, unit="(fraction of critical)")
        _num("contact", "smoothing_um", self.smoothing_um, lo=0, unit="μm", allow_none=True)
        _num("contact", "friction", self.friction, lo=0, hi=2)
        _num("contact", "penalty_scale", self.penalty_scale, lo=0, lo_open=True)
        _choice("contact", "overclosure", self.overclosure, ("keep", "report", "ramp"))
        _choice("contact", "pairing", self.pairing, ("auto", "groups", "nodes", "node-chain"))
        _choice("contact", "threads", self.threads, ("auto", "serial", "rebuild", "parallel"))
        _choice("contact", "sides", self.sides, ("auto", "one", "both"))
        if self.sides == "one" and self.pairing in ("groups", "nodes"):
            raise InputError(f'{_where("contact", "sides")} = "one" applies to pairing = "node-chain" only '
                             f'(pairing = "{self.pairing}" sees each pair of fibres from both sides); remove it')
        if self.pairing == "node-chain" and self.overclosure == "ramp":
            raise InputError(f'{_where("contact", "overclosure")} = "ramp" is not offered with pairing = '
                             '"node-chain"; use "keep" or "report", or pairing = "groups"')
        if self.pairing == "node-chain" and self.smoothing_um is not None:
            raise InputError(f'{_where("contact", "smoothing_um")} applies to pairing = "groups" only '
                             '(the node-chain contact has no minimum over pairs to smooth); remove it')

    def pairing_for(self, load_kind: str) -> str:
        """The pairing a scene of ``[load] kind`` = ``load_kind`` runs: :attr:`pairing`, or for
        ``"auto"`` ``"node-chain"`` with the tension loads (:data:`NODE_CHAIN_LOADS`: fibres
        nearly parallel to their neighbours, where the nodes find every contact in time) unless
        ``overclosure = "ramp"`` or ``smoothing_um`` asks for the group pairing, else
        ``"groups"`` (the shear volume's fibres cross at any angle)."""
        if self.pairing != "auto":
            return self.pairing
        if load_kind in NODE_CHAIN_LOADS and self.overclosure != "ramp" and self.smoothing_um is None:
            return "node-chain"
        return "groups"


@dataclass(frozen=True)
class LoadConfig:
    """``[load]``: what is done to the fibres.

    Parameters
    ----------
    kind : str
        One of :data:`LOAD_KINDS`.
    end_rotation : {"restricted", "free"}
        Rotation of the end reference points (tension kinds).
    strain : float
        Final nominal strain of the tension kinds (0.3 = 30 %).
    rate_mm_per_min : float
        Cross-head rate of the tension kinds (study: 100 mm/min).
    mass_scaling : float or None
        Factor on all nodal masses (study: 1e9); ``none`` is not TOML, so use 1 for no scaling.
    damping_per_s : float
        Mass-proportional damping coefficient (1/s).
    frictions : list of float
        μ values of a friction study (default 0.1, 0.3, 0.5).
    end_rotations : list of str
        End rotations a friction study runs (default only ``end_rotation``).
    shear_angle_deg : float
        Final shear angle β of ``sve-shear`` (degrees).
    velocity_pct_diag_per_ms : float
        Shear velocity of ``sve-shear`` in % of the SVE diagonal per ms (seed: 1 or 10).
    initial_stress_MPa : float
        Initial tensile fibre stress of ``sve-shear`` (seed: 0 or 40 MPa).
    """

    kind: str = "yarn-tension"
    end_rotation: str = "restricted"
    strain: float = 0.3
    rate_mm_per_min: float = 100.0
    mass_scaling: float = 1e9
    damping_per_s: float = 0.0
    frictions: tuple[float, ...] = (0.1, 0.3, 0.5)
    end_rotations: tuple[str, ...] | None = None
    shear_angle_deg: float = 30.0
    velocity_pct_diag_per_ms: float = 1.0
    initial_stress_MPa: float = 40.0

    def __post_init__(self) -> None:
        s = "load"
        _choice(s, "kind", self.kind, LOAD_KINDS)
        _choice(s, "end_rotation", self.end_rotation, END_ROTATIONS)
        _num(s, "strain", self.strain, lo=0, lo_open=True, hi=2.0)
        _num(s, "rate_mm_per_min", self.rate_mm_per_min, lo=0, lo_open=True, unit="mm/min")
        _num(s, "mass_scaling", self.mass_scaling, lo=1, unit="(factor ≥ 1; 1 = no scaling)")
        _num(s, "damping_per_s", self.damping_per_s, lo=0, unit="1/s")
        fr = self.frictions
        if isinstance(fr, (int, float)) or not isinstance(fr, (list, tuple)) or not fr:
            raise InputError(f"[load] frictions must be a non-empty list of friction coefficients, got {fr!r}")
        for v in fr:
            _num(s, "frictions", v, lo=0, hi=2)
        object.__setattr__(self, "frictions", tuple(float(v) for v in fr))
        if self.end_rotations is not None:
            object.__setattr__(self, "end_rotations", _choices(s, "end_rotations", self.end_rotations, END_ROTATIONS))
        _num(s, "shear_angle_deg", self.shear_angle_deg, lo=0, lo_open=True, hi=60, unit="degrees")
        _num(s, "velocity_pct_diag_per_ms", self.velocity_pct_diag_per_ms, lo=0, lo_open=True,
             unit="% of the diagonal per ms")
        _num(s, "initial_stress_MPa", self.initial_stress_MPa, lo=0, unit="MPa")

    @property
    def rate_m_per_s(self) -> float:
        """Cross-head rate in m/s."""
        return self.rate_mm_per_min * 1e-3 / 60.0


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: what the run writes; nothing not named here is computed.

    Parameters
    ----------
    history : list of str
        Column groups of ``history.csv`` from :data:`HISTORY_OUTPUTS`; ``time_s,strain,force_N``
        are always written (results-folder contract).
    fibres : list of str
        Per-fibre tables from :data:`FIBRE_OUTPUTS` (``fibres.csv``, one row per fibre and record).
    frames : int
        Number of VTK frames (``frames/frame_0000.vtp`` …), 0 for none; the first is the initial state.
    records : int
        Number of history rows after the initial one.
    checkpoint_minutes : float
        Wall-time between checkpoints (0 = at every record).
    diameter_bins : int
        Number of slices along the yarn axis for the yarn-diameter profile.
    renders : bool
        pyvista renders of the fibres coloured by stress in the report.
    migration_step_um : float
        Dynamic migration (``fibres = ["migration"]``): the deformed fibres are resampled every
        this many μm along the yarn axis, like the per-slice points of a scan (default 1 μm).
    migration_pixel_um : float
        Pixel size of the slices the fibre sections are painted into to measure the yarn centre
        and radius as ``ct2fibre centreline`` does (default 1 μm, a scan's voxel).
    migration_smooth_um : float
        Gaussian smoothing of that yarn profile along z (σ in μm; 0 = off, the centreline's default).
    """

    history: tuple[str, ...] = ("force", "energy")
    fibres: tuple[str, ...] = ()
    frames: int = 10
    records: int = 100
    checkpoint_minutes: float = 10.0
    diameter_bins: int = 20
    renders: bool = True
    migration_step_um: float = 1.0
    migration_pixel_um: float = 1.0
    migration_smooth_um: float = 0.0

    def __post_init__(self) -> None:
        s = "output"
        _num(s, "migration_step_um", self.migration_step_um, lo=0, lo_open=True, unit="μm")
        _num(s, "migration_pixel_um", self.migration_pixel_um, lo=0, lo_open=True, unit="μm")
        _num(s, "migration_smooth_um", self.migration_smooth_um, lo=0, unit="μm")
        object.__setattr__(self, "history", _choices(s, "history", self.history, HISTORY_OUTPUTS))
        object.__setattr__(self, "fibres", _choices(s, "fibres", self.fibres, FIBRE_OUTPUTS))
        _int(s, "frames", self.frames, lo=0)
        _int(s, "records", self.records, lo=1)
        _num(s, "checkpoint_minutes", self.checkpoint_minutes, lo=0, unit="minutes")
        _int(s, "diameter_bins", self.diameter_bins, lo=1)
        if not isinstance(self.renders, bool):
            raise InputError(f"[output] renders must be true or false, got {self.renders!r}")


@dataclass(frozen=True)
class SolverConfig:
    """``[solver]``: integrator options passed to :class:`solver.Simulation` (all optional).

    ``threads``: ``"auto"`` (numba threads for independent fibres from
    ``solver.integrate.PARALLEL_MIN_ELEMENTS`` elements, serial for coupled systems: there
    they were measured not to pay), ``"serial"`` or ``"parallel"``; on a shared machine ``"serial"`` avoids thread
    contention. ``rotary_inertia_scaling`` (≥ 1, default 1) multiplies the nodal rotary inertia
    (:class:`solver.Simulation`): it raises the stable step when the shear–rotation or bending
    mode, not the axial one, limits it; the run's summary reports it. ``energy_guard`` (default
    true): when the energy-balance error is projected to pass 0.6 of ``energy_tolerance`` by the
    end of the run, ``dt_safety`` is lowered step by step (to half its value at most) so that long
    runs of dense contact finish within the tolerance instead of stopping near their end
    (:class:`solver.Simulation` ``energy_guard``); the summary reports the reductions.
    """

    dt_safety: float = 0.8
    target_dt_s: float | None = None
    energy_tolerance: float = 0.05
    check_every: int = 100
    quasi_static: bool = False
    threads: str = "auto"
    rotary_inertia_scaling: float = 1.0
    energy_guard: bool = True

    def __post_init__(self) -> None:
        s = "solver"
        if not isinstance(self.energy_guard, bool):
            raise InputError(f"[solver] energy_guard must be true or false, got {self.energy_guard!r}")
        _num(s, "rotary_inertia_scaling", self.rotary_inertia_scaling, lo=1, unit="(factor ≥ 1)")
        _choice(s, "threads", self.threads, ("auto", "serial", "parallel"))
        _num(s, "dt_safety", self.dt_safety, lo=0, lo_open=True, hi=1)
        _num(s, "target_dt_s", self.target_dt_s, lo=0, lo_open=True, unit="s", allow_none=True)
        _num(s, "energy_tolerance", self.energy_tolerance, lo=0, lo_open=True)
        _int(s, "check_every", self.check_every, lo=1)
        if not isinstance(self.quasi_static, bool):
            raise InputError(f"[solver] quasi_static must be true or false, got {self.quasi_static!r}")


@dataclass(frozen=True)
class Scene:
    """A validated scene (see the module docstring for the TOML layout).

    Parameters
    ----------
    geometry, material, contact, load, output, solver
        The sections; ``contact`` is None when the scene has no ``[contact]`` table.
    sweep : dict of str to tuple
        ``[sweep]`` grid: dotted key (``"contact.friction"``) to the values to run; the run is the
        Cartesian product, each point an independent task.
    name : str
        Label used in reports.
    base_dir : str
        Folder relative paths in the scene are resolved against (the scene file's folder).
    """

    geometry: GeometryConfig
    material: MaterialConfig = field(default_factory=MaterialConfig)
    contact: ContactConfig | None = None
    load: LoadConfig = field(default_factory=LoadConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    sweep: dict[str, tuple] = field(default_factory=dict)
    name: str = "scene"
    base_dir: str = "."

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise InputError(f"name must be a string, got {self.name!r}")
        if self.load.kind == "sve-shear" and self.geometry.source != "sve":
            raise InputError("[load] kind = 'sve-shear' needs [geometry.sve]")
        if self.geometry.source == "sve" and self.load.kind != "sve-shear":
            raise InputError(f"[geometry.sve] works only with [load] kind = 'sve-shear', got {self.load.kind!r}")
        if self.load.kind == "friction-study" and self.contact is None:
            raise InputError("[load] kind = 'friction-study' needs a [contact] table (friction is what it varies)")
        needs_contact = {"friction", "normal_force"} & set(self.output.fibres)
        if needs_contact and self.contact is None:
            raise InputError(
                f"[output] fibres = {sorted(needs_contact)} needs a [contact] table; remove them or add [contact]"
            )
        if "contact" in self.output.history and self.contact is None:
            raise InputError("[output] history 'contact' needs a [contact] table")
        for key, values in self.sweep.items():
            _check_sweep_key(key)
            if isinstance(values, (str, bytes)) or not isinstance(values, (list, tuple)) or not values:
                raise InputError(f"[sweep] {key!r} must be a non-empty list of values, got {values!r}")
        object.__setattr__(self, "sweep", {k: tuple(v) for k, v in self.sweep.items()})

    def resolve(self, path: str) -> Path:
        """Resolve a path from the scene against :attr:`base_dir`."""
        p = Path(os.path.expanduser(path))
        return p if p.is_absolute() else Path(self.base_dir) / p

    def to_dict(self) -> dict:
        """The scene as a plain mapping (the TOML layout; ``None`` values left out)."""
        return _scene_dict(self)

    def with_overrides(self, overrides: dict[str, Any]) -> Scene:
        """Copy with dotted keys replaced, re-validated (``{"contact.friction": 0.1, "load.end_rotation": "free"}``).

        ``"contact.friction"`` on a scene without contact adds a ``[contact]`` table.
        """
        d = self.to_dict()
        for key, value in overrides.items():
            _check_sweep_key(key)
            parts = key.split(".")
            node = d
            for p in parts[:-1]:
                node = node.setdefault(p, {})
                if not isinstance(node, dict):
                    raise InputError(f"override {key!r}: {p!r} is not a table")
            node[parts[-1]] = value
        d.pop("sweep", None)
        return scene_from_dict(d, base_dir=self.base_dir)


def _check_sweep_key(key: str) -> None:
    parts = key.split(".") if isinstance(key, str) else []
    tops = {"geometry": GeometryConfig, "material": MaterialConfig, "contact": ContactConfig,
            "load": LoadConfig, "output": OutputConfig, "solver": SolverConfig}
    subs = {"phantom": PhantomConfig, "sve": SVEConfig, "helix": HelixConfig}
    ok = len(parts) >= 2 and parts[0] in tops
    if ok and len(parts) == 2:
        ok = parts[1] in _fields(tops[parts[0]])
    elif ok and len(parts) == 3:
        ok = parts[0] == "geometry" and parts[1] in subs and parts[2] in _fields(subs[parts[1]])
    elif ok:
        ok = False
    if not ok:
        raise InputError(
            f"sweep/override key {key!r} is not a scene key; use 'section.key' such as 'contact.friction', "
            "'load.end_rotation', 'geometry.sve.seed'"
        )


def _scene_dict(scene: Scene) -> dict:
    def clean(obj) -> dict:
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            if dataclasses.is_dataclass(v):
                out[f.name] = clean(v)
            elif isinstance(v, tuple):
                out[f.name] = list(v)
            else:
                out[f.name] = v
        return out

    d: dict[str, Any] = {"name": scene.name}
    for sec in ("geometry", "material", "contact", "load", "output", "solver"):
        v = getattr(scene, sec)
        if v is not None:
            d[sec] = clean(v)
    if scene.sweep:
        d["sweep"] = {k: list(v) for k, v in scene.sweep.items()}
    return d


_TOP_KEYS = ("name", "geometry", "material", "contact", "load", "output", "solver", "sweep")


def scene_from_dict(d: dict, *, base_dir: str | os.PathLike = ".") -> Scene:
    """Build a validated :class:`Scene` from a mapping in the TOML layout.

    Raises
    ------
    InputError
        A section or key is unknown, a value has the wrong type, unit range or choice; the
        message names the key and the allowed values.
    """
    if not isinstance(d, dict):
        raise InputError(f"a scene must be a table of sections, got {type(d).__name__}")
    d = copy.deepcopy(d)
    bad = [k for k in d if k not in _TOP_KEYS]
    if bad:
        raise InputError(f"unknown section(s) {', '.join(map(repr, bad))}; allowed: {', '.join(_TOP_KEYS)}")
    if "geometry" not in d:
        raise InputError("the scene needs a [geometry] table (fibres = \"file.csv\" or [geometry.phantom], ...)")

    def build(cls, section: str, data: Any, subs: dict | None = None):
        if not isinstance(data, dict):
            raise InputError(f"[{section}] must be a table, got {data!r}")
        _known(section, data, _fields(cls))
        kw = dict(data)
        for key, sub_cls in (subs or {}).items():
            if key in kw:
                kw[key] = build(sub_cls, f"{section}.{key}", kw[key])
        try:
            return cls(**kw)
        except TypeError as exc:  # pragma: no cover - guarded by _known
            raise InputError(f"[{section}] {exc}") from None

    geometry = build(GeometryConfig, "geometry", d["geometry"],
                     {"phantom": PhantomConfig, "sve": SVEConfig, "helix": HelixConfig})
    material = build(MaterialConfig, "material", d.get("material", {}))
    contact = build(ContactConfig, "contact", d["contact"]) if "contact" in d else None
    load = build(LoadConfig, "load", d.get("load", {}))
    output = build(OutputConfig, "output", d.get("output", {}))
    solver = build(SolverConfig, "solver", d.get("solver", {}))
    sweep = d.get("sweep", {})
    if not isinstance(sweep, dict):
        raise InputError(f"[sweep] must be a table of 'section.key' = [values], got {sweep!r}")
    return Scene(geometry=geometry, material=material, contact=contact, load=load, output=output,
                 solver=solver, sweep=sweep, name=d.get("name", "scene"), base_dir=str(base_dir))


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene TOML file.

    Parameters
    ----------
    path : str or PathLike
        The ``scene.toml``; relative file paths inside it are relative to its folder.

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        Missing file, TOML syntax error (with line), or any invalid key (named in the message).
    """
    path = Path(path)
    if not path.exists():
        raise file_error(path, "scene file not found")
    if path.is_dir():
        raise file_error(path, "is a folder, expected a scene .toml file")
    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise file_error(path, f"not valid TOML: {exc}") from None
    d.setdefault("name", path.stem)
    try:
        return scene_from_dict(d, base_dir=path.parent.resolve())
    except InputError as exc:
        raise file_error(path, str(exc)) from None


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def scene_to_toml(scene: Scene) -> str:
    """Serialise a scene to TOML text that :func:`load_scene` reads back to an equal scene.

    Relative paths are made absolute (against :attr:`Scene.base_dir`), so the copy of the scene
    a run keeps in its results folder still finds its input files.
    """
    d = scene.to_dict()
    g = d["geometry"]
    for key in ("fibres", "model"):
        if key in g:
            g[key] = str(scene.resolve(g[key]).resolve())
    lines = [f"name = {_toml_value(d.pop('name'))}"]

    def table(name: str, body: dict) -> None:
        subs = {k: v for k, v in body.items() if isinstance(v, dict)}
        lines.append(f"\n[{name}]")
        for k, v in body.items():
            if not isinstance(v, dict):
                key = f'"{k}"' if "." in k else k
                lines.append(f"{key} = {_toml_value(v)}")
        for k, v in subs.items():
            table(f"{name}.{k}", v)

    for sec, body in d.items():
        table(sec, body)
    return "\n".join(lines) + "\n"
