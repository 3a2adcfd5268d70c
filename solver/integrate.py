"""Explicit central-difference integration of a :class:`~solver.BeamSystem` with boundary
conditions, force providers, energy bookkeeping and instability detection.

Units: SI throughout (m, s, kg, N, Pa, J).
"""

from __future__ import annotations

import logging
import math
from typing import Protocol, runtime_checkable

import numpy as np

from ct2fibre._shared.errors import InputError

from . import bc as _bc
from ._kernels import step as _k
from ._kernels.beam import BLOCK, _beam_forces, _element_stress, _gather, _stable_dt, element_constants
from .elements import (element_stable_dt, independent_parts, lumped_inertia, node_element_csr,
                       reference_frames, section_stiffness)
from .system import BeamSystem

__all__ = ["Simulation", "SolverInstability", "ForceProvider"]

logger = logging.getLogger(__name__)


@runtime_checkable
class ForceProvider(Protocol):
    """Protocol of objects passed as ``providers=`` (contact, rigid walls, ...).

    ``add_forces`` is called every step with the positions ``x`` at the current time t
    and the half-step velocities ``v`` (v_{n-1/2} of the leap-frog); it ADDS forces
    ``f`` [N] and nodal moments ``m`` [N m] in place. Everything the provider stores or
    dissipates must be reported by ``energies()`` (J): those entries enter the energy
    balance on the stored/dissipated side. Optional: ``uses_threads`` (bool, read after
    ``prepare``), True where the provider runs its kernels on numba threads; the beams then
    run on them too (``Simulation(parallel=None)``).
    """

    name: str

    def prepare(self, system: BeamSystem, node_mass_kg: np.ndarray) -> None: ...

    def add_forces(self, t: float, dt: float, x: np.ndarray, v: np.ndarray, f: np.ndarray,
                   m: np.ndarray) -> None: ...

    def stable_dt(self) -> float: ...

    def energies(self) -> dict[str, float]: ...

    def outputs(self) -> dict[str, np.ndarray]: ...

    def get_state(self) -> dict: ...

    def set_state(self, d: dict) -> None: ...


class SolverInstability(RuntimeError):
    """The explicit integration became unstable or untrustworthy and was stopped.

    Attributes
    ----------
    diagnosis : str
        The likely cause, in words (also the message).
    suggested_dt_s : float or None
        A time step that should be stable, when the cause is the time step.
    t : float
        Simulated time at detection [s].
    n_steps : int
        Steps taken at detection.
    """

    def __init__(self, diagnosis: str, *, suggested_dt_s: float | None, t: float, n_steps: int):
        super().__init__(diagnosis)
        self.diagnosis = diagnosis
        self.suggested_dt_s = suggested_dt_s
        self.t = t
        self.n_steps = n_steps


_TINY = 1e-300
#: :meth:`Simulation.high_frequency_share` above which a run warns once (step-to-step chatter)
HF_SHARE_WARN = 0.5
#: energy guard (:class:`Simulation` ``energy_guard``): the share of the run (in time, at least
#: 20 checks) over which the growth of the energy created is measured for the projection ...
GUARD_WINDOW = 0.05
#: ... the share of ``energy_tolerance`` the projected error at the end may reach ...
GUARD_LEVEL = 0.6
#: ... the factor on ``dt_safety`` of each reduction, and the lowest ``dt_safety`` it goes to,
#: as a share of its first value (at most ``1 / GUARD_FLOOR`` times the steps)
GUARD_FACTOR = 0.85
GUARD_FLOOR = 0.5
#: element count from which the kernels run in parallel threads (numba prange) by default,
#: for systems of independent fibres (no shared node, no reference point, no force provider):
#: those run over the threads for whole blocks of steps (one barrier per ``check_every``
#: steps). benchmarks/bench_solver.py on 2 idle cores (load 1.1): parallel/serial wall 1.69 at
#: 1e3, 1.95 at 1e4, 1.90 at 1e5, 2.12 at 1e6 elements. Coupled systems need three thread
#: barriers per step; with serial contact the beams stay serial (3 mm ring-spun yarn, 57,537
#: elements: 24 ms CPU per step of beams in parallel against 3.5 ms serial), but where a
#: provider runs its kernels on the threads (``uses_threads``: the contact from its own
#: threshold) the beams join them: ring-spun yarn at 8 % strain, wall per step serial/threaded
#: beams (two or three interleaved rounds) 2.1-2.7 / 1.9-3.0 ms at 0.25 mm, 9.4-14.9 / 10.1-13.0 ms
#: at 1 mm, 24.6-32.5 / 22.0-27.4 ms at 3 mm; 15 mm at 1 %: 128-168 / 106-136 ms. Whole runs to
#: 30 %: 3 mm 1.64-1.65 / 1.50-1.54 min wall; 15 mm 53.06 min, as with serial beams (docs/solver.md).
PARALLEL_MIN_ELEMENTS = 2_000


class Simulation:
    """An explicit dynamic (or quasi-static) run of a beam system.

    Parameters
    ----------
    system : BeamSystem
    bcs : list of FixedNodes / ReferencePoint / NodalLoad
        Node sets must not overlap between FixedNodes and ReferencePoints.
    providers : list of ForceProvider
        Extra forces (contact, walls); called every step.
    mass_scaling : float or None
        Uniform density factor (>= 1 normally; None = 1).
    target_dt_s : float, optional
        Per-element mass scaling (on top of ``mass_scaling``) so that every element's stable
        step reaches this value; the added mass is reported (``energies()["added_mass_pct"]``).
    damping_per_s : float
        Mass-proportional damping coefficient c [1/s] (force ``-c m v``; not applied to nodes
        driven by boundary conditions).
    quasi_static : bool
        Quasi-static mode: when ``damping_per_s`` is 0 the damping is tuned every check to
        the lowest mode (c = 2 omega_0, omega_0 from the Rayleigh quotient of the current
        displacement field: dynamic relaxation; it acts on the velocity relative to a low-pass
        filtered velocity, so a steady driven motion feels no drag), and a kinetic/internal energy ratio above
        ``max_kinetic_ratio`` stops the run (mass scaling too high for the quasi-static claim).
    dt_safety : float
        Safety factor on the element-by-element stable step (0 < s <= 1).
    rotary_inertia_scaling : float
        Factor on the lumped (isotropic, polar) rotary inertia (>= 1 raises the stable step of
        the shear–rotation mode; reported; the physical bending rotary inertia is 0.5).
    energy_tolerance : float
        Relative energy-balance error that stops the run.
    energy_guard : bool
        Once the end time is known (``end_time_s``, or :meth:`run`'s ``t_end_s``), project the
        energy-balance error to the end of the run at every check, from the growth of the energy
        created and of the balance's denominator over the last ``GUARD_WINDOW`` of the run. If the
        projection passes ``GUARD_LEVEL`` times the tolerance, lower ``dt_safety`` (by
        ``GUARD_FACTOR`` at least, or as far as a creation rate going as dt^2 needs, down to
        ``GUARD_FLOOR`` times its first value) and judge again over a new window. The energy a
        dense contact's chatter creates falls with the step: 1 mm ring-spun yarn at 20 mm/min,
        ``dt_safety`` 0.8 against 0.56, as dt^4 up to 5 % strain and as dt^1.6 from 15 to 20 %.
        Each reduction is logged; ``dt_safety_reductions`` and
        ``projected_energy_balance_error`` report them. Without the guard a projection above the
        tolerance is logged once (the run would stop on the energy check before its end).
    end_time_s : float, optional
        End time of the run [s], for the energy projection (set by :meth:`run` when None).
    check_every : int
        Steps between checks (stable step, energy balance, NaN).
    parallel : bool, optional
        Run the kernels on numba threads; default: from ``PARALLEL_MIN_ELEMENTS`` elements, for
        independent fibres (no reference point, no force provider) or where a force provider runs
        its own kernels on the threads (``uses_threads``, e.g. contact of a large model);
        otherwise serial.
    dt_s : float, optional
        Force this time step (no stable-step control; the checks still watch the run).
    max_kinetic_ratio : float, optional
        Kinetic/internal energy ratio limit of the quasi-static claim (default 0.1 when
        ``quasi_static``).
    max_out_of_balance : float, optional
        Limit of the time average (weighted by the largest reaction) of :meth:`out_of_balance`
        (net force of all reactions and loads relative to the largest one: the share of inertia
        and damping in the reactions). Above it (judged once the lowest mode, from the Rayleigh quotient, had one period) the run stops
        with the quasi-static diagnosis and a suggested mass scaling. Default None: not a stop
        criterion (the instantaneous value is in the history as ``out_of_balance``, the average
        in ``energies()["mean_out_of_balance"]``; a warning is logged once above 0.05 in
        ``quasi_static`` mode).

    Notes
    -----
    Times: ``t`` is the time of the state ``x``; energies and reactions refer to the last
    force evaluation (one step earlier), which is exact bookkeeping for the leap-frog.
    """

    def __init__(self, system: BeamSystem, bcs=(), providers=(), *, mass_scaling=1.0, target_dt_s=None,
                 damping_per_s=0.0, quasi_static=False, dt_safety=0.8, rotary_inertia_scaling=1.0,
                 energy_tolerance=0.05, check_every=100, dt_s=None, max_kinetic_ratio=None, parallel=None,
                 max_out_of_balance=None, energy_guard=False, end_time_s=None):
        if not isinstance(system, BeamSystem):
            raise InputError(f"system must be a solver.BeamSystem, got {type(system).__name__}")
        self.system = system
        self.bcs = list(bcs)
        self.providers = list(providers)
        ms = 1.0 if mass_scaling is None else _pos(mass_scaling, "mass_scaling")
        self.dt_safety = _pos(dt_safety, "dt_safety")
        if self.dt_safety > 1.0:
            raise InputError(f"dt_safety must be in (0, 1], got {dt_safety}")
        self.rotary_inertia_scaling = _pos(rotary_inertia_scaling, "rotary_inertia_scaling")
        self.damping_per_s = float(damping_per_s)
        if not math.isfinite(self.damping_per_s) or self.damping_per_s < 0:
            raise InputError(f"damping_per_s must be >= 0, got {damping_per_s}")
        self.quasi_static = bool(quasi_static)
        self.energy_tolerance = _pos(energy_tolerance, "energy_tolerance")
        self.energy_guard = bool(energy_guard)
        self.end_time_s = None if end_time_s is None else _pos(end_time_s, "end_time_s")
        self._dt_safety0 = self.dt_safety
        #: times the energy guard lowered ``dt_safety``
        self.dt_safety_reductions = 0
        #: last projection of the energy-balance error to ``end_time_s`` (NaN: not made yet)
        self.projected_energy_balance_error = math.nan
        self._eg_samples: list[tuple[float, float, float]] = []  # (t, energy created, denominator)
        self._eg_warned = False
        if int(check_every) < 1:
            raise InputError(f"check_every must be >= 1, got {check_every}")
        self.check_every = int(check_every)
        self.forced_dt = None if dt_s is None else _pos(dt_s, "dt_s")
        self.max_kinetic_ratio = (0.1 if quasi_static else None) if max_kinetic_ratio is None else _pos(
            max_kinetic_ratio, "max_kinetic_ratio")
        self.max_out_of_balance = None if max_out_of_balance is None else _pos(max_out_of_balance,
                                                                                 "max_out_of_balance")
        #: False once a run stopped on an instability (the state and history up to it stay valid)
        self.complete = True
        #: the diagnosis of the stop, or None
        self.stop_reason = None
        for p in self.providers:
            for meth in ("prepare", "add_forces", "stable_dt", "energies"):
                if not callable(getattr(p, meth, None)):
                    raise InputError(f"provider {p!r} lacks the ForceProvider method {meth}()")

        s = system
        E = s.n_elements
        self._par = bool(parallel) if parallel is not None else False  # default decided below
        # element mass scaling
        self._ms_e = np.full(E, ms)
        dt1 = element_stable_dt(s, 1.0, self.rotary_inertia_scaling)
        if target_dt_s is not None:
            target = _pos(target_dt_s, "target_dt_s")
            need = (target / (self.dt_safety * dt1)) ** 2
            self._ms_e = np.maximum(self._ms_e, need)
        self.target_dt_s = target_dt_s
        self.mass_kg, self.rotary_inertia_kgm2 = lumped_inertia(s, self._ms_e, self.rotary_inertia_scaling)
        # reciprocals for the node update (inf where a node has no element, as dt / 0 before)
        self._inv_mass = np.divide(1.0, self.mass_kg, out=np.full(s.n_nodes, np.inf), where=self.mass_kg > 0)
        self._inv_jrot = np.divide(1.0, self.rotary_inertia_kgm2, out=np.full(s.n_nodes, np.inf),
                                   where=self.rotary_inertia_kgm2 > 0)
        self.added_mass_pct = float(100.0 * (self.mass_kg.sum() - s.node_mass_kg.sum()) / s.node_mass_kg.sum())

        # geometry/stiffness arrays
        self._el = np.ascontiguousarray(s.elements)
        self._L0 = np.ascontiguousarray(s.rest_length_m)
        self._lam0 = reference_frames(s.x0, s.elements)
        self._cg, self._ck = section_stiffness(s)
        self._C = element_constants(self._lam0, self._cg, self._ck, self._L0)  # blocked SoA for the kernels
        self._G = np.zeros(11 * BLOCK)  # scratch of the serial element kernel
        self._O = np.zeros(16 * BLOCK)
        self._ptr, self._idx = node_element_csr(s.n_nodes, s.elements)
        N = s.n_nodes
        self._x = s.x0.copy()
        self._v = np.zeros((N, 3))
        self._q = np.zeros((N, 4))
        self._q[:, 0] = 1.0
        self._w = np.zeros((N, 3))
        self._vprev = np.zeros((N, 3))
        self._v_last = np.zeros((N, 3))  # velocities before the last step of an advance
        self._v_last_step = -1
        self._wprev = np.zeros((N, 3))
        self._vref = np.zeros((N, 3))  # low-pass filtered velocities of the quasi-static damping
        self._wref = np.zeros((N, 3))
        self._f = np.zeros((N, 3))
        self._m = np.zeros((N, 3))
        self._fe = np.zeros((E, 2, 3))
        self._me = np.zeros((E, 2, 3))
        self._nloc = np.zeros((E, 3))
        self._mloc = np.zeros((E, 3))
        self._ue = np.zeros(E)
        self._acc = np.zeros(5)
        self._setup_bcs()
        for p in self.providers:
            p.prepare(s, self.mass_kg)
        self._python_steps = bool(self.providers) or self._has_python_amp
        self._prov_keys = None  # providers' energy keys (filled on the first check)
        independent = not self._python_steps and not self._rps
        if parallel is None:  # threads only where they were measured to pay: independent fibres,
            # or a coupled model whose providers run their kernels on the threads anyway
            threaded = any(getattr(p, "uses_threads", False) for p in self.providers)
            self._par = E >= PARALLEL_MIN_ELEMENTS and (independent or threaded)
        self._parts = self._setup_parts() if self._par and independent else None
        if parallel is None and independent and self._parts is None:
            self._par = False
        # prescribed motion (a moving reference point): the quasi-static damping then acts on the
        # velocity relative to its low-pass filtered value; with loads only it is plain mass damping
        self._driven = any(not b.fixed for b in self._rps)
        self.t = 0.0
        self.n_steps = 0
        self._W0 = 0.0
        self._started = False
        self._dt_elem = dt1 * np.sqrt(self._ms_e)
        self.dt = self._control_dt()
        self._dtv_next = self.dt
        self._qs_damping = 0.0
        self._qs_tau = 0.0
        self._ke_ratio_strikes = 0
        self._oob_num = 0.0
        self._oob_den = 0.0
        self._oob_t = 0.0
        self._oob_checks = 0
        self._w0_min = math.inf
        self._oob_warned = False
        #: largest running :meth:`high_frequency_share` (averaged over about ten checks) seen from the tenth check
        self.max_high_frequency_share = 0.0
        self._hf_warned = False
        self._hf_acc = np.zeros(2)  # running alternating and total kinetic parts (_track_high_frequency)
        self._hf_n = 0
        self._last_oob = 0.0
        self._peak_denominator = 0.0
        # energy below which the balance is not judged: all elements at a strain of 1e-7
        self._energy_floor = 0.5 * float(np.sum(self._cg[:, 2] * self._L0)) * 1e-14
        logger.info("Simulation: %d nodes, %d elements, dt %.3g s, added mass %.3g %%",
                    N, E, self.dt, self.added_mass_pct)

    # ------------------------------------------------------------------ setup
    def _setup_bcs(self):
        s = self.system
        N = s.n_nodes
        fix = np.zeros(N, np.int8)
        owner = np.full(N, -1, np.int64)
        amp_kind, amp_T, amp_tr, self._amp_fns = [], [], [], []

        def add_amp(p):
            k, T, tr, fn = p
            amp_kind.append(k)
            amp_T.append(T)
            amp_tr.append(tr)
            self._amp_fns.append(fn)
            return len(amp_kind) - 1

        rps, loads = [], []
        self._bc_kind = {}
        for ib, b in enumerate(self.bcs):
            if isinstance(b, (_bc.FixedNodes, _bc.ReferencePoint)):
                if b.nodes.max() >= N:
                    raise InputError(f"{b!r} refers to node {int(b.nodes.max())} but the system has {N} nodes")
                clash = owner[b.nodes] >= 0
                if np.any(clash):
                    other = self.bcs[int(owner[b.nodes][clash][0])]
                    raise InputError(f"{b!r} and {other!r} share node {int(b.nodes[clash][0])}; "
                                     "node sets of fixed nodes and reference points must not overlap")
                owner[b.nodes] = ib
                if isinstance(b, _bc.FixedNodes):
                    code = {"all": _k.FIX_T | _k.FIX_R, "translation": _k.FIX_T, "rotation": _k.FIX_R}[b.dofs]
                    fix[b.nodes] |= code
                    self._bc_kind[id(b)] = ("fixed", None)
                else:
                    fix[b.nodes] |= _k.FIX_RP
                    self._bc_kind[id(b)] = ("rp", len(rps))
                    rps.append(b)
            elif isinstance(b, _bc.NodalLoad):
                if b.nodes.max() >= N or b.nodes.min() < 0:
                    raise InputError(f"{b!r} refers to nodes outside 0..{N - 1}")
                self._bc_kind[id(b)] = ("load", len(loads))
                loads.append(b)
            else:
                raise InputError(f"unknown boundary condition {b!r}: use FixedNodes, ReferencePoint or NodalLoad")
        add_amp((0, 1.0, 1.0, None))
        self._fix = fix
        # loads
        ld_node, ld_F, ld_M, ld_amp = [], [], [], []
        self._load_amp_idx = []
        for b in loads:
            j = add_amp(b.amp)
            self._load_amp_idx.append(j)
            ld_node.append(b.nodes)
            ld_F.append(b.force_N)
            ld_M.append(b.moment_Nm)
            ld_amp.append(np.full(b.nodes.size, j))
        self._ld_node = np.concatenate(ld_node) if loads else np.zeros(0, np.int64)
        self._ld_F = np.concatenate(ld_F) if loads else np.zeros((0, 3))
        self._ld_M = np.concatenate(ld_M) if loads else np.zeros((0, 3))
        self._ld_amp = np.concatenate(ld_amp).astype(np.int64) if loads else np.zeros(0, np.int64)
        self._loads = loads
        # reference points
        K = len(rps)
        self._rps = rps
        self._rp_ptr = np.zeros(K + 1, np.int64)
        self._rp_nodes = np.concatenate([b.nodes for b in rps]) if rps else np.zeros(0, np.int64)
        np.cumsum([b.nodes.size for b in rps], out=self._rp_ptr[1:]) if rps else None
        self._rp_c0 = np.zeros((K, 3))
        self._rp_r0 = np.zeros((len(self._rp_nodes), 3))
        self._rp_vec = np.zeros((K, 3))
        self._rp_amp = np.zeros(K, np.int64)
        self._rp_free = np.zeros(K, np.bool_)
        for k, b in enumerate(rps):
            nodes = b.nodes
            mw = self.mass_kg[nodes]
            c0 = (s.x0[nodes] * mw[:, None]).sum(0) / mw.sum()
            self._rp_c0[k] = c0
            self._rp_r0[self._rp_ptr[k]:self._rp_ptr[k + 1]] = s.x0[nodes] - c0
            self._rp_vec[k] = b.vector_m
            self._rp_amp[k] = 0 if b.fixed else add_amp(b.amp)
            self._rp_free[k] = b.rotation == "free"
        self._rp_c = self._rp_c0.copy()
        self._rp_V = np.zeros((K, 3))
        self._rp_q = np.zeros((K, 4))
        self._rp_q[:, 0] = 1.0
        self._rp_W = np.zeros((K, 3))
        self._rp_react = np.zeros((K, 6))
        self._rp_pyoff = np.zeros((K, 3))
        self._amp_kind = np.array(amp_kind, np.int64)
        self._amp_T = np.array(amp_T, np.float64)
        self._amp_tr = np.array(amp_tr, np.float64)
        self._amp_val = np.zeros(len(amp_kind))
        self._has_python_amp = any(fn is not None for fn in self._amp_fns)

    def _setup_parts(self):
        """Independent parts (fibres sharing no node) for the parallel kernels: each thread runs
        its parts for a whole block of steps, one thread barrier per block (None if < 2 parts)."""
        import numba

        part_e, part_n = independent_parts(self._el, self.system.n_nodes, 4 * numba.get_num_threads())
        if len(part_e) < 3:
            return None
        order = np.argsort(self._ld_node, kind="stable")  # loads sorted by node, ranges per part
        ld = (self._ld_node[order], self._ld_F[order], self._ld_M[order], self._ld_amp[order])
        part_ld = np.searchsorted(ld[0], part_n).astype(np.int64)
        return part_e, part_n, part_ld, ld

    # ------------------------------------------------------------------ time step
    def stable_dt(self) -> float:
        """Current stable step without safety factor: min over elements and providers [s]."""
        dt = float(self._dt_elem.min())
        for p in self.providers:
            dt = min(dt, float(p.stable_dt()))
        return dt

    def _control_dt(self) -> float:
        if self.forced_dt is not None:
            return self.forced_dt
        return self.dt_safety * self.stable_dt()

    # ------------------------------------------------------------------ state views
    @property
    def x(self) -> np.ndarray:
        """(N, 3) current node positions [m] (view)."""
        return self._x

    @property
    def v(self) -> np.ndarray:
        """(N, 3) node velocities [m/s] at the last half step (view)."""
        return self._v

    @property
    def rotations(self) -> np.ndarray:
        """(N, 4) nodal rotations as unit quaternions (w, x, y, z) from the reference (view)."""
        return self._q

    @property
    def omega(self) -> np.ndarray:
        """(N, 3) spatial angular velocities [rad/s] (view)."""
        return self._w

    # ------------------------------------------------------------------ stepping
    def _start(self):
        if self._started:
            return
        self._started = True
        ke0 = 0.5 * float(np.sum(self.mass_kg[:, None] * self._v**2) +
                          np.sum(self.rotary_inertia_kgm2[:, None] * self._w**2))
        self._compute_forces_only()
        self._W0 = ke0 + float(self._ue.sum()) + sum(
            sum(p.energies().values()) for p in self.providers)

    def _kernel_args_forces(self):
        return (self._x, self._q, self._el, self._C, self._fe, self._me,
                self._nloc, self._mloc, self._ue, self._ptr, self._idx, self._f, self._m, self._G, self._O,
                self._ld_node, self._ld_F, self._ld_M, self._ld_amp, self._amp_kind, self._amp_T, self._amp_tr,
                self._amp_val)

    def _compute_forces_only(self):
        self._update_python_amps(self.t, self.dt)
        (_k._compute_forces_par if self._par else _k._compute_forces_ser)(self.t, *self._kernel_args_forces())

    def _update_python_amps(self, t, dt):
        if not self._has_python_amp:
            return
        for k, b in enumerate(self._rps):
            if self._amp_fns[self._rp_amp[k]] is not None:
                self._rp_pyoff[k] = b.target_offset(t + dt)
        for il, b in enumerate(self._loads):
            if b.amp[3] is not None:
                self._amp_val[self._load_amp_idx[il]] = b.value(t)

    def _one_python_step(self, dtv):
        t, dt = self.t, self.dt
        self._update_python_amps(t, dt)
        (_k._compute_forces_par if self._par else _k._compute_forces_ser)(t, *self._kernel_args_forces())
        for p in self.providers:
            p.add_forces(t, dt, self._x, self._v, self._f, self._m)
        self._acc[1] = 0.0
        _k._save_load_velocities(self._ld_node, self._v, self._w, self._vprev, self._wprev)
        adv = _k._advance_nodes_par if self._par else _k._advance_nodes
        adv(dtv, dt, self._damping(), self._damp_alpha(), self._vref, self._wref, self._x, self._v, self._q, self._w, self._f, self._m,
            self.mass_kg, self.rotary_inertia_kgm2, self._inv_mass, self._inv_jrot, self._fix, self._acc)
        _k._advance_rps(t, dtv, dt, self._x, self._v, self._q, self._w, self._f, self._m, self.mass_kg,
                        self.rotary_inertia_kgm2, self._rp_ptr, self._rp_nodes, self._rp_r0, self._rp_c0,
                        self._rp_vec, self._rp_amp, self._rp_free, self._rp_c, self._rp_V, self._rp_q, self._rp_W,
                        self._rp_react, self._rp_pyoff, self._amp_kind, self._amp_T, self._amp_tr, self._acc)
        _k._load_work(t, dtv, self._v, self._w, self._vprev, self._wprev, self._ld_node, self._ld_F, self._ld_M,
                      self._ld_amp, self._amp_kind, self._amp_T, self._amp_tr, self._amp_val, self._acc)
        self.t = t + dt
        self.n_steps += 1

    def _damp_alpha(self) -> float:
        """Filter gain dt / tau of the reference velocity (0: plain mass damping)."""
        if self.quasi_static and self.damping_per_s == 0.0 and self._qs_tau > 0 and self._driven:
            return min(1.0, self.dt / self._qs_tau)
        return 0.0

    def _damping(self) -> float:
        return self.damping_per_s if self.damping_per_s > 0 or not self.quasi_static else self._qs_damping

    def _advance(self, n: int, t_stop: float = math.inf) -> int:
        """Advance up to n steps, stopping at the first step with t >= t_stop, without checks.

        The step is never shortened to land on t_stop: a changing step spoils the leap-frog's
        energy conservation (records and the end of a run fall up to one step after the
        requested time). Returns the steps taken.
        """
        done = 0
        while done < n - 1 and self.t < t_stop:
            done += self._advance_block(n - 1 - done, t_stop)
        if done < n and self.t < t_stop:  # the velocities before the last step (high_frequency_share)
            np.copyto(self._v_last, self._v)
            self._v_last_step = self.n_steps
            done += self._advance_block(1, t_stop)
        return done

    def _set_dt(self, new_dt):
        self._dtv_next = 0.5 * (self.dt + new_dt)
        self.dt = new_dt

    def _advance_block(self, n, t_stop):
        if self._python_steps:
            k = 0
            while k < n and self.t < t_stop:
                self._one_python_step(self._dtv_next)
                self._dtv_next = self.dt
                k += 1
            return k
        if self._parts is not None:
            part_e, part_n, part_ld, ld = self._parts
            ndone = _k._run_steps_parts(
                n, self.t, self.dt, self._dtv_next, self._damping(), self._damp_alpha(), self._vref, self._wref,
                self._x, self._v, self._q, self._w, self.mass_kg, self.rotary_inertia_kgm2, self._inv_mass,
                self._inv_jrot, self._fix, self._vprev, self._wprev, self._f, self._m, self._el, self._C, self._nloc, self._mloc, self._ue, *ld,
                self._amp_kind, self._amp_T, self._amp_tr, self._amp_val, part_e, part_n, part_ld, self._acc, t_stop)
            self.t += ndone * self.dt
            self.n_steps += ndone
            if ndone:
                self._dtv_next = self.dt
            return ndone
        run = _k._run_steps_par if self._par else _k._run_steps_ser
        ndone = run(
            n, self.t, self.dt, self._dtv_next, self._damping(), self._damp_alpha(), self._vref, self._wref, self._x, self._v, self._q, self._w,
            self.mass_kg, self.rotary_inertia_kgm2, self._inv_mass, self._inv_jrot, self._fix, self._vprev, self._wprev,
            self._f, self._m, self._el, self._C, self._fe, self._me, self._nloc, self._mloc,
            self._ue, self._ptr, self._idx, self._G, self._O, self._ld_node, self._ld_F, self._ld_M, self._ld_amp, self._amp_kind,
            self._amp_T, self._amp_tr, self._amp_val, self._rp_ptr, self._rp_nodes, self._rp_r0, self._rp_c0,
            self._rp_vec, self._rp_amp, self._rp_free, self._rp_c, self._rp_V, self._rp_q, self._rp_W,
            self._rp_react, self._rp_pyoff, self._acc, t_stop)
        self.t += ndone * self.dt
        self.n_steps += ndone
        if ndone:
            self._dtv_next = self.dt
        return ndone

    def step(self, n: int = 1) -> None:
        """Advance n steps (checks every ``check_every`` steps and after the last one)."""
        if int(n) < 0:
            raise InputError(f"step count must be >= 0, got {n}")
        self._start()
        left = int(n)
        while left > 0:
            k = self._advance(min(left, self.check_every))
            left -= k
            self._check()

    HISTORY_GROUPS = ("energy", "reactions", "displacements", "balance")

    def run(self, t_end_s: float, *, record_every_s=None, n_records=None, callback=None, history=None) -> dict:
        """Run until ``t_end_s`` [s], checking every ``check_every`` steps.

        Parameters
        ----------
        t_end_s : float
            End time (absolute simulated time).
        record_every_s, n_records : float / int, optional
            Record the history (and call ``callback``) at these intervals; default one record at
            the end. The first record is at the current time.
        callback : callable, optional
            ``callback(sim)`` at each record time.
        history : iterable of str, optional
            What to record (compute only what is asked for): any of ``"energy"`` (kinetic,
            internal, damping, external work, energy-balance error), ``"reactions"`` (force and
            moment of each FixedNodes / ReferencePoint), ``"displacements"`` (of each reference
            point), ``"balance"`` (out-of-balance ratio). Default: all; ``()``: only ``time_s``.

        Returns
        -------
        dict of ndarray
            History: ``time_s``, ``kinetic_J``, ``internal_J``, ``damping_J``, ``external_work_J``,
            ``energy_balance_error``, and per ReferencePoint/FixedNodes i ``bc{i}_force_N`` (n, 3),
            ``bc{i}_moment_Nm`` (n, 3), ``bc{i}_displacement_m`` (n, 3) for reference points.

        Raises
        ------
        SolverInstability
            With the history so far in ``exc.history``.
        """
        groups = set(self.HISTORY_GROUPS if history is None else history)
        bad = groups - set(self.HISTORY_GROUPS)
        if bad:
            raise InputError(f"unknown history group(s) {sorted(bad)}; use {list(self.HISTORY_GROUPS)}")
        self._hist_groups = groups
        t_end = float(t_end_s)
        if not math.isfinite(t_end) or t_end < self.t:
            raise InputError(f"t_end_s must be >= the current time {self.t}, got {t_end_s}")
        if self.end_time_s is None and t_end > 0:
            self.end_time_s = t_end
        self._start()
        if record_every_s is not None and n_records is not None:
            raise InputError("give record_every_s or n_records, not both")
        t0 = self.t
        if n_records is not None:
            if int(n_records) < 1:
                raise InputError(f"n_records must be >= 1, got {n_records}")
            times = list(np.linspace(t0, t_end, int(n_records) + 1)[1:]) if n_records > 1 else [t_end]
            times = [t0] + times if n_records > 1 else times
        elif record_every_s is not None:
            step_rec = _pos(record_every_s, "record_every_s")
            times = list(np.arange(t0, t_end, step_rec)) + [t_end]
        else:
            times = [t_end]
        hist: dict[str, list] = {}
        try:
            for tr in times:
                while self.t < tr - 1e-12 * max(1.0, abs(tr)):
                    self._advance(self.check_every, tr)
                    self._check()
                self._record(hist)
                if callback is not None:
                    callback(self)
            if (self.max_out_of_balance is not None and self._oob_checks >= 1
                    and self._last_oob > self.max_out_of_balance):
                self._raise(f"time-averaged out-of-balance force {self._last_oob:.3g} of the reactions above "
                            f"{self.max_out_of_balance:.3g} at the end of the run", quasi_static_claim=True)
        except SolverInstability as exc:
            exc.history = {k: np.array(v) for k, v in hist.items()}
            exc.complete = False
            raise
        return {k: np.array(v) for k, v in hist.items()}

    def _record(self, hist):
        groups = getattr(self, "_hist_groups", set(self.HISTORY_GROUPS))
        row = {"time_s": self.t}
        if "energy" in groups:
            e = self.energies()
            for k in ("kinetic_J", "internal_J", "damping_J", "external_work_J", "energy_balance_error"):
                row[k] = e[k]
        if "balance" in groups:
            row["out_of_balance"] = self.out_of_balance()
        for ib, b in enumerate(self.bcs):
            kind = self._bc_kind[id(b)][0]
            if kind == "load":
                continue
            if "reactions" in groups:
                F, M = self.reaction(b)
                row[f"bc{ib}_force_N"] = F
                row[f"bc{ib}_moment_Nm"] = M
            if kind == "rp" and "displacements" in groups:
                row[f"bc{ib}_displacement_m"] = self.rp_displacement(b)
        for k, v in row.items():
            hist.setdefault(k, []).append(v)

    # ------------------------------------------------------------------ checks
    def _check(self):
        x_ok = np.isfinite(self._acc[4]) and np.isfinite(self._x).all() and np.isfinite(self._v).all()
        if not x_ok:
            self._raise("non-finite positions or velocities (NaN/inf)")
        e = self.energies()
        denom = max(abs(e["external_work_J"]) + abs(self._W0), e["kinetic_J"] + e["internal_J"], _TINY)
        self._peak_denominator = max(self._peak_denominator, denom)
        judged = denom > self._energy_floor and self.n_steps >= 2 * self.check_every
        if judged and e["energy_balance_error"] > self.energy_tolerance:
            self._raise(f"energy balance error {e['energy_balance_error']:.3g} above tolerance "
                        f"{self.energy_tolerance:.3g}")
        if judged:
            self._guard_energy(e, denom)
            share = self._track_high_frequency()
            if share == share and self._hf_n >= 10:  # (NaN: not known; judged from the tenth check)
                self.max_high_frequency_share = max(self.max_high_frequency_share, share)
            if share > HF_SHARE_WARN and self._hf_n >= 10 and not self._hf_warned:
                self._hf_warned = True
                logger.warning("%.0f %% of the kinetic energy alternates from step to step at t = %.4g s after %d "
                               "steps: modes vibrate at close to two steps per period (contact chatter in dense "
                               "contact?); the energy balance error is %.3g. Lower dt_safety, or raise the "
                               "contact damping ([contact] damping_ratio; above 0.3 the contact's stable step "
                               "shortens with it)", 100.0 * share, self.t, self.n_steps,
                               e["energy_balance_error"])
        # energy supplied: work of reference points and loads, initial energy, and what providers
        # put in (their stores and sinks are >= 0; a negative entry, such as a moving wall's or
        # shear frame's "_motion_J" = minus its work on the fibres, is energy supplied)
        supplied = abs(e["external_work_J"]) + abs(self._W0) + sum(
            -e[k] for k in self._provider_keys() if e[k] < 0.0)
        if judged and e["kinetic_J"] > 2.0 * max(supplied, e["internal_J"]) + self._energy_floor:
            self._raise(f"kinetic energy {e['kinetic_J']:.3g} J runs away (more than twice the energy supplied, "
                        f"{supplied:.3g} J)")
        # quasi-static criteria are judged once the lowest mode had one period to settle (before,
        # any smooth start has KE/U ~ (1 / omega_0 t)^2 and inertia in the reactions)
        w0 = self._lowest_omega()
        if w0 > 0:
            self._w0_min = min(self._w0_min, w0)  # the Rayleigh quotient bounds omega_min from above
        settled = self.n_steps >= 3 * self.check_every and self.t * self._w0_min > 2.0 * math.pi
        if (self.max_kinetic_ratio is not None and judged and settled
                and e["internal_J"] > 1e3 * self._energy_floor):
            if e["kinetic_internal_ratio"] > self.max_kinetic_ratio:
                self._ke_ratio_strikes += 1
                if self._ke_ratio_strikes >= 3:
                    self._raise(f"kinetic/internal energy ratio {e['kinetic_internal_ratio']:.3g} above "
                                f"{self.max_kinetic_ratio:.3g}", quasi_static_claim=True)
            else:
                self._ke_ratio_strikes = 0
        net, big = self._net_and_largest_force()
        dt_chk = self.t - self._oob_t
        self._oob_t = self.t
        self._oob_num += net * dt_chk
        self._oob_den += big * dt_chk
        self._oob_checks += 1
        oob = self._oob_num / self._oob_den if self._oob_den > 0 else 0.0
        self._last_oob = oob
        now = net / big if big > 0 else 0.0
        if (self.max_out_of_balance is not None and settled and oob > self.max_out_of_balance
                and now > self.max_out_of_balance):
            self._raise(f"time-averaged out-of-balance force {oob:.3g} of the reactions above "
                        f"{self.max_out_of_balance:.3g}", quasi_static_claim=True)
        elif (self.quasi_static and self._driven and not self._oob_warned and settled and oob > 0.05
              and now > 0.05):
            self._oob_warned = True
            logger.warning("quasi-static run: inertia and damping make %.3g of the reactions at t = %.4g s "
                           "(mass scaling too high or loading too fast for a quasi-static claim?)", oob, self.t)
        # stable step with the current axial forces
        self._dt_elem = self._element_dt_now()
        new_dt = self._control_dt()
        if self.forced_dt is None and abs(new_dt - self.dt) > 1e-3 * self.dt:
            self._set_dt(new_dt)
        if self.quasi_static and self.damping_per_s == 0.0:
            self._tune_damping(w0)

    def _guard_energy(self, e: dict, denom: float) -> None:
        """Project the energy-balance error to ``end_time_s``; lower ``dt_safety`` if it gets too high."""
        t_end = self.end_time_s
        if t_end is None or self.forced_dt is not None or not t_end > self.t:
            return
        created = e["energy_balance_error"] * denom
        self._eg_samples.append((self.t, created, denom))
        window = max(GUARD_WINDOW * t_end, 20 * self.check_every * self.dt)
        t_old, c_old, d_old = self._eg_samples[0]
        if self.t - t_old < window or self.t < 2.0 * window:
            return  # (judged from a tenth of the run: the start's contacts settle first)
        while len(self._eg_samples) > 2 and self.t - self._eg_samples[1][0] >= window:
            self._eg_samples.pop(0)  # keep one sample at least a window back
        t_old, c_old, d_old = self._eg_samples[0]
        rem = t_end - self.t
        rate_c = max(0.0, (created - c_old) / (self.t - t_old))
        rate_d = max(0.0, (denom - d_old) / (self.t - t_old))
        proj = (created + rate_c * rem) / (denom + rate_d * rem)
        self.projected_energy_balance_error = proj
        if proj <= GUARD_LEVEL * self.energy_tolerance:
            return
        lowest = GUARD_FLOOR * self._dt_safety0
        growing = rate_c * rem > 0.2 * (created + rate_c * rem)  # (a smaller step cannot undo what was created)
        if self.energy_guard and growing and self.dt_safety > lowest * (1.0 + 1e-9):
            old = self.dt_safety
            # the rate of creation that would end at the level, and the step for it if the rate goes
            # as dt^2 (1 mm ring-spun yarn at 20 mm/min, dt_safety 0.8 against 0.56: as dt^4 up to 5 %
            # strain, as dt^1.6 between 15 and 20 %); at least GUARD_FACTOR, down to the floor
            allowed = (GUARD_LEVEL * self.energy_tolerance * (denom + rate_d * rem) - created) / rem
            factor = math.sqrt(allowed / rate_c) if allowed > 0.0 and rate_c > 0.0 else 0.0
            self.dt_safety = max(lowest, min(GUARD_FACTOR, factor) * old)
            self.dt_safety_reductions += 1
            self._set_dt(self._control_dt())
            self._eg_samples = [(self.t, created, denom)]  # judge the new step over a new window
            logger.warning("energy guard: the energy-balance error (%.3g now) is projected to reach %.3g at the end "
                           "(t = %.4g s), above %.2g of the tolerance %.3g: dt_safety %.3g -> %.3g (dt %.3g s) at t = "
                           "%.4g s after %d steps", e["energy_balance_error"], proj, t_end, GUARD_LEVEL,
                           self.energy_tolerance, old, self.dt_safety, self.dt, self.t, self.n_steps)
        elif not self._eg_warned and proj > self.energy_tolerance:
            self._eg_warned = True
            logger.warning("the energy-balance error (%.3g now, at t = %.4g s) is projected to reach %.3g by the end of "
                           "the run (t = %.4g s), above the tolerance %.3g: the run would stop early. %s",
                           e["energy_balance_error"], self.t, proj, t_end, self.energy_tolerance,
                           ("dt_safety is at the guard's floor; lower it further or raise [contact] damping_ratio"
                            if growing else "The error was made earlier in the run and grows little now")
                           if self.energy_guard else "Lower dt_safety or enable energy_guard")

    def high_frequency_share(self) -> float:
        """Share of the nodes' translational kinetic energy that alternates from step to step.

        With ``v-`` and ``v+`` the velocities before and after the last step of the free nodes
        (not fixed, not driven by a reference point), the kinetic energy splits into the mean part
        ``½ m |(v+ + v-)/2|²`` and the alternating part ``½ m |(v+ − v-)/2|²``. A leap-frog mode of
        numerical frequency ω̃ puts the share ``sin²(ω̃ dt / 2)`` of its kinetic energy into the
        alternating part: about 0 for smooth motion, above ``HF_SHARE_WARN`` (0.5) when modes of
        fewer than four steps per period carry most of the motion. Dense yarns in long runs get
        there (chatter of the penalty springs, which creates energy step by step; 51 % on the 1 mm
        ring-spun yarn at 20 mm/min from 15 % strain). NaN when the last step's velocities are not
        known.
        """
        parts = self._hf_parts()
        if parts is None:
            return math.nan
        alt, tot = parts
        return alt / tot if tot > 0 else 0.0

    def _hf_parts(self):
        """(alternating, total) kinetic parts ×4 of :meth:`high_frequency_share`, None if unknown."""
        if self._v_last_step != self.n_steps - 1:
            return None
        free = self._fix == 0
        if self._rp_nodes.size:
            free[self._rp_nodes] = False
        m = self.mass_kg[free]
        dv = self._v[free] - self._v_last[free]
        sv = self._v[free] + self._v_last[free]
        alt = float(np.einsum("i,ij,ij->", m, dv, dv))
        return alt, alt + float(np.einsum("i,ij,ij->", m, sv, sv))

    def _track_high_frequency(self) -> float:
        """Running share (parts averaged over about the last ten checks: the instantaneous share of
        a free vibration reaches 1 at its turning points, whatever its frequency); NaN if unknown."""
        parts = self._hf_parts()
        if parts is None:
            return math.nan
        a = 0.1 if self._hf_n else 1.0
        self._hf_acc[0] += a * (parts[0] - self._hf_acc[0])
        self._hf_acc[1] += a * (parts[1] - self._hf_acc[1])
        self._hf_n += 1
        return self._hf_acc[0] / self._hf_acc[1] if self._hf_acc[1] > 0 else 0.0

    def _element_dt_now(self) -> np.ndarray:
        """Element stable steps (E,) [s] with the current axial forces (same as element_stable_dt)."""
        args = getattr(self, "_sdt_args", None)
        if args is None:
            s, mat = self.system, self.system.material
            args = (np.ascontiguousarray(s.rest_length_m), np.ascontiguousarray(s.area_m2),
                    np.ascontiguousarray(s.second_moment_m4), mat.density_kg_m3, mat.E1_Pa, mat.G12_Pa,
                    mat.shear_correction, np.ascontiguousarray(self._ms_e, np.float64),
                    float(self.rotary_inertia_scaling))
            self._sdt_args = args
        out = np.empty(self.system.n_elements)
        _stable_dt(*args, np.ascontiguousarray(self._nloc[:, 2]), out)
        return out

    def _lowest_omega(self) -> float:
        """Lowest angular frequency [rad/s] from the Rayleigh quotient of the displacements and nodal rotations (0 if unknown)."""
        u = self._x - self.system.x0
        mu = float(np.einsum("i,ij,ij->", self.mass_kg, u, u))
        qv = self._q[:, 1:]
        s = np.sqrt(np.einsum("ij,ij->i", qv, qv))
        th = 2.0 * np.arctan2(s, np.abs(self._q[:, 0]))  # rotation angle of each node
        mu += float(np.sum(self.rotary_inertia_kgm2 * th**2))
        U = float(self._ue.sum())
        return math.sqrt(2.0 * U / mu) if mu > 0 and U > 0 else 0.0

    def _tune_damping(self, w0=None):
        """Critical damping of the lowest mode estimated by the Rayleigh quotient of u = x - x0.

        With prescribed motion (a moving reference point) the damping acts on the velocity
        relative to a low-pass filtered velocity (time constant 2 / omega_0), so that vibrations
        at and above the lowest mode are damped but a steady driven motion is not dragged (no
        viscous share in the reactions); with loads only it is plain mass damping (fastest
        settling).
        """
        if w0 is None:  # else the caller's estimate for the current state
            w0 = self._lowest_omega()
        if w0 > 0:
            self._qs_damping = min(2.0 * w0, 0.5 / self.dt)
            self._qs_tau = 2.0 / w0

    def diagnose(self, problem: str = "", *, quasi_static_claim: bool = False) -> tuple[str, float | None]:
        """Name the likely cause of an instability and a time step that should be stable."""
        dt_el = element_stable_dt(self.system, self._ms_e, self.rotary_inertia_scaling, self._nloc[:, 2])
        k = int(np.argmin(dt_el))
        dt_el_min = float(dt_el[k])
        prov = [(p, float(p.stable_dt())) for p in self.providers]
        suggested = self.dt_safety * min([dt_el_min] + [d for _, d in prov])
        L = float(self.system.rest_length_m[k])
        r = float(self.system.radius_m[k])
        lead = f"{problem} at t = {self.t:.4g} s after {self.n_steps} steps: " if problem else ""
        if self.dt > dt_el_min:
            return (f"{lead}time step too large for element {k} (L0 = {L:.3g} m, r = {r:.3g} m): dt = "
                    f"{self.dt:.3g} s exceeds its stable step {dt_el_min:.3g} s; suggested dt <= {suggested:.3g} s",
                    suggested)
        for p, d in prov:
            if self.dt > d:
                return (f"{lead}penalty too stiff in provider {getattr(p, 'name', p)!r}: its stable step {d:.3g} s "
                        f"is below dt = {self.dt:.3g} s; lower its stiffness or use dt <= {suggested:.3g} s",
                        suggested)
        if quasi_static_claim or self.quasi_static:
            ms = float(self._ms_e.max())
            w0 = self._lowest_omega()
            c = self._damping()
            if w0 > 0 and c < 0.1 * 2.0 * w0:
                return (f"{lead}damping too low for a quasi-static claim: damping_per_s = {c:.3g} 1/s is far "
                        f"below critical damping of the lowest mode (~{2 * w0:.3g} 1/s); use damping_per_s=0 "
                        f"with quasi_static=True (tuned automatically) or raise it (dt stays {self.dt:.3g} s)",
                        None)
            # the inertial share of the reactions scales with 1/c ~ sqrt(mass scaling)
            lim = self.max_out_of_balance if self.max_out_of_balance is not None else 0.05
            hint = ""
            ms_ok = ms * (0.5 * lim / self._last_oob) ** 2 if self._last_oob > 0 else ms
            if self._last_oob > lim and ms_ok >= 1.0:
                hint = f"; mass scaling <= {ms_ok:.3g} should keep it below {lim:.3g}"
            elif self._last_oob > lim:
                hint = "; even without mass scaling the loading is too fast: load more slowly"
            return (f"{lead}mass scaling too high for a quasi-static claim (max element mass scaling {ms:.3g}, "
                    f"added mass {self.added_mass_pct:.3g} %, out-of-balance {self._last_oob:.3g}): inertia "
                    f"dominates; lower mass_scaling/target_dt_s or load more slowly{hint} (dt stays "
                    f"{self.dt:.3g} s)", None)
        return (f"{lead}cause unclear: dt = {self.dt:.3g} s is within the element limit {dt_el_min:.3g} s "
                f"(element {k}); a provider or a boundary condition may inject energy; try dt <= "
                f"{0.5 * suggested:.3g} s", 0.5 * suggested)

    def _raise(self, problem, quasi_static_claim=False):
        msg, sug = self.diagnose(problem, quasi_static_claim=quasi_static_claim)
        logger.warning("solver stopped: %s", msg)
        self.complete = False
        self.stop_reason = msg
        raise SolverInstability(msg, suggested_dt_s=sug, t=self.t, n_steps=self.n_steps)

    def _provider_keys(self) -> list[str]:
        if self._prov_keys is None:
            self._prov_keys = [k for p in self.providers for k in p.energies()]
        return self._prov_keys

    # ------------------------------------------------------------------ outputs
    def energies(self) -> dict[str, float]:
        """Energy bookkeeping [J] at the last force evaluation, and the balance error.

        Keys: ``kinetic_J``, ``internal_J``, ``damping_J``, ``external_work_J`` (work of reference
        points and nodal loads), each provider's entries, ``initial_J``, ``energy_balance_error``
        (relative: ``|W_ext + W0 - (K + U + D + sum providers)| / max(|W_ext|, K + U, tiny)``),
        ``kinetic_internal_ratio``, ``added_mass_pct``.
        """
        acc = self._acc
        ke = float(acc[4]) if self.n_steps else 0.5 * float(
            np.sum(self.mass_kg[:, None] * self._v**2) + np.sum(self.rotary_inertia_kgm2[:, None] * self._w**2))
        U = float(self._ue.sum())
        W = float(acc[0] - acc[1])
        D = float(acc[2] - acc[3])
        out = {"kinetic_J": ke, "internal_J": U, "damping_J": D, "external_work_J": W}
        prov_sum = 0.0
        for p in self.providers:
            for k, val in p.energies().items():
                out[k] = float(val)
                prov_sum += float(val)
        lhs = W + self._W0
        rhs = ke + U + D + prov_sum
        denom = max(abs(W) + abs(self._W0), ke + U, _TINY)
        out["initial_J"] = self._W0
        out["energy_balance_error"] = abs(lhs - rhs) / denom if (abs(lhs) + abs(rhs)) > 0 else 0.0
        out["kinetic_internal_ratio"] = ke / U if U > 0 else (0.0 if ke == 0 else math.inf)
        out["added_mass_pct"] = self.added_mass_pct
        out["mean_out_of_balance"] = self._last_oob
        return out

    def reaction(self, bc) -> tuple[np.ndarray, np.ndarray]:
        """Force [N] and moment [N m] that a ReferencePoint / FixedNodes exerts on the structure.

        The moment is about the reference point's current position (for FixedNodes: about
        the centroid of its nodes). Values refer to the last force evaluation.
        """
        kind = self._bc_kind.get(id(bc))
        if kind is None:
            raise InputError(f"{bc!r} is not a boundary condition of this simulation")
        if kind[0] == "rp":
            r = self._rp_react[kind[1]]
            return r[:3].copy(), r[3:].copy()
        if kind[0] == "fixed":
            nodes = bc.nodes
            F = np.zeros(3)
            M = np.zeros(3)
            c = self._x[nodes].mean(0)
            if bc.dofs in ("all", "translation"):
                F = -self._f[nodes].sum(0)
                M = -_cross_rows(self._x[nodes] - c, self._f[nodes]).sum(0)
            if bc.dofs in ("all", "rotation"):
                M = M - self._m[nodes].sum(0)
            return F, M
        raise InputError(f"{bc!r} is a load; it has no reaction")

    def out_of_balance(self) -> float:
        """Net force of all reactions and nodal loads over the largest single one (0 when static).

        In static equilibrium the reactions and loads sum to zero; the remainder is the inertia
        and damping force of the structure, so this is the share of the reactions that is not
        quasi-static (forces of providers on rigid walls are not counted). 0 without reactions
        or loads.
        """
        net, big = self._net_and_largest_force()
        return net / big if big > 0 else 0.0

    def _net_and_largest_force(self) -> tuple[float, float]:
        net = np.zeros(3)
        big = 0.0
        for b in self.bcs:
            kind, k = self._bc_kind[id(b)]
            if kind == "load":
                F = b.value(self.t) * b.force_N.sum(0)
            elif kind == "rp":
                F = self._rp_react[k, :3]
            elif b.dofs == "rotation":
                continue  # no force reaction
            else:  # the force part of reaction() without its moment
                F = -self._f[b.nodes].sum(0)
            net += F
            big = max(big, math.sqrt(float(F @ F)))
        ea_max = getattr(self, "_ea_max", None)
        if ea_max is None:
            ea_max = self._ea_max = float(self._cg[:, 2].max())
        if big <= 1e-12 * ea_max:  # no force to speak of (strain 1e-12)
            return 0.0, 0.0
        return math.sqrt(float(net @ net)), big

    def rp_displacement(self, bc) -> np.ndarray:
        """Current displacement of a ReferencePoint from its reference position, (3,) [m]."""
        kind = self._bc_kind.get(id(bc))
        if kind is None or kind[0] != "rp":
            raise InputError(f"{bc!r} is not a ReferencePoint of this simulation")
        return self._rp_c[kind[1]] - self._rp_c0[kind[1]]

    def rp_rotation(self, bc) -> np.ndarray:
        """Current rotation of a ReferencePoint as a unit quaternion (w, x, y, z)."""
        kind = self._bc_kind.get(id(bc))
        if kind is None or kind[0] != "rp":
            raise InputError(f"{bc!r} is not a ReferencePoint of this simulation")
        return self._rp_q[kind[1]].copy()

    def element_results(self) -> dict[str, np.ndarray]:
        """Per-element resultants at the last force evaluation, (E,) each.

        ``axial_force_N`` (tension > 0), ``shear_force_N`` (magnitude), ``bending_moment_Nm``
        (magnitude), ``torque_Nm`` (signed), ``max_principal_stress_Pa`` at the fibre surface
        (sigma = N/A + |M| r/I with tau = |T| r/J: sigma1 = sigma/2 + sqrt((sigma/2)^2 + tau^2)).
        """
        s1 = np.empty(self.system.n_elements)
        _element_stress(self._nloc, self._mloc, np.ascontiguousarray(self.system.radius_m), s1)
        return {
            "axial_force_N": self._nloc[:, 2].copy(),
            "shear_force_N": np.hypot(self._nloc[:, 0], self._nloc[:, 1]),
            "bending_moment_Nm": np.hypot(self._mloc[:, 0], self._mloc[:, 1]),
            "torque_Nm": self._mloc[:, 2].copy(),
            "max_principal_stress_Pa": s1,
        }

    def internal_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Elastic nodal forces and moments (N, 3) each at the current positions (a fresh evaluation)."""
        f = np.zeros_like(self._f)
        m = np.zeros_like(self._m)
        fe = np.zeros_like(self._fe)
        me = np.zeros_like(self._me)
        _beam_forces(self._x, self._q, self._el, self._C, fe, me, self._nloc.copy(), self._mloc.copy(),
                     self._ue.copy())
        _gather(self._ptr, self._idx, fe, me, f, m)
        return f, m

    def directors(self) -> np.ndarray:
        """(E, 3, 3) current element frames (midpoint rotation applied to the reference frame).

        Columns: d1, d2 (section axes) and d3 (the rotated reference tangent; differs from the
        chord direction by the shear strain).
        """
        q = self._q
        a, b = self._el[:, 0], self._el[:, 1]
        qa, qb = q[a], q[b]
        qr = _qmul(_qconj(qa), qb)
        qr[qr[:, 0] < 0] *= -1
        qh = qr.copy()
        qh[:, 0] += 1.0
        qh /= np.linalg.norm(qh, axis=1)[:, None]
        R = _qmat(_qmul(qa, qh))
        return np.einsum("eij,ejk->eik", R, self._lam0)

    # ------------------------------------------------------------------ checkpoint
    _STATE_KEYS = ("_x", "_v", "_q", "_w", "_vref", "_wref", "_acc", "_rp_c", "_rp_V", "_rp_q", "_rp_W", "_rp_react", "_ue",
                   "_nloc", "_mloc", "_f", "_m")

    def get_state(self) -> dict:
        """State for checkpoint/resume: dict of numpy arrays and scalars (copies)."""
        d = {k.lstrip("_"): getattr(self, k).copy() for k in self._STATE_KEYS}
        d.update(t=self.t, dt=self.dt, dtv_next=self._dtv_next, n_steps=self.n_steps, W0=self._W0,
                 qs_damping=self._qs_damping, qs_tau=self._qs_tau, started=self._started,
                 oob=np.array([self._oob_num, self._oob_den, self._oob_t, self._oob_checks, self._w0_min,
                               self._last_oob]),
                 hf=np.array([self.max_high_frequency_share, self._hf_acc[0], self._hf_acc[1], self._hf_n]),
                 guard=np.array([self.dt_safety, self.dt_safety_reductions, self.projected_energy_balance_error,
                                 float(self._eg_warned)]))
        d["providers"] = {getattr(p, "name", str(i)): p.get_state() for i, p in enumerate(self.providers)
                          if callable(getattr(p, "get_state", None))}
        return d

    def set_state(self, d: dict) -> None:
        """Restore a state from :meth:`get_state` (same system, BCs and providers)."""
        try:
            for k in self._STATE_KEYS:
                if k in ("_vref", "_wref") and k.lstrip("_") not in d:  # states saved before these existed
                    getattr(self, k)[...] = 0.0
                    continue
                arr = np.asarray(d[k.lstrip("_")])
                tgt = getattr(self, k)
                if arr.shape != tgt.shape:
                    raise InputError(f"state {k.lstrip('_')!r} has shape {arr.shape}, expected {tgt.shape}")
                tgt[...] = arr
            self.t = float(d["t"])
            self.dt = float(d["dt"])
            self._dtv_next = float(d["dtv_next"])
            self.n_steps = int(d["n_steps"])
            self._W0 = float(d["W0"])
            self._qs_damping = float(d["qs_damping"])
            self._qs_tau = float(d.get("qs_tau", 0.0))
            if "oob" in d:
                o = np.asarray(d["oob"], np.float64)
                self._oob_num, self._oob_den, self._oob_t = float(o[0]), float(o[1]), float(o[2])
                self._oob_checks, self._w0_min, self._last_oob = int(o[3]), float(o[4]), float(o[5])
            self._started = bool(d["started"])
            if "hf" in d:
                hf = np.asarray(d["hf"], np.float64)
                self.max_high_frequency_share, self._hf_n = float(hf[0]), int(hf[3])
                self._hf_acc[:] = hf[1:3]
            if "guard" in d:  # (the projection's window starts again)
                g = np.asarray(d["guard"], np.float64)
                self.dt_safety, self.dt_safety_reductions = float(g[0]), int(g[1])
                self.projected_energy_balance_error, self._eg_warned = float(g[2]), bool(g[3])
        except KeyError as exc:
            raise InputError(f"state lacks key {exc}") from None
        provs = d.get("providers", {})
        for i, p in enumerate(self.providers):
            key = getattr(p, "name", str(i))
            if key in provs and callable(getattr(p, "set_state", None)):
                p.set_state(provs[key])


def _pos(v, name):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {v!r}") from None
    if not math.isfinite(f) or f <= 0:
        raise InputError(f"{name} must be a positive number, got {v!r}")
    return f


def _cross_rows(a, b):
    """Row-wise cross product of (n, 3) arrays (np.cross without its per-call overhead)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _qconj(q):
    out = q.copy()
    out[:, 1:] *= -1
    return out


def _qmul(p, q):
    pw, pv = p[:, :1], p[:, 1:]
    qw, qv = q[:, :1], q[:, 1:]
    w = pw * qw - np.sum(pv * qv, axis=1, keepdims=True)
    v = pw * qv + qw * pv + np.cross(pv, qv)
    return np.concatenate([w, v], axis=1)


def _qmat(q):
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)
