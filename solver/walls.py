"""Rigid surfaces (planes, cylinders; fixed or moving) as solver force providers.

Each surface is a ``ForceProvider`` (see :mod:`solver.integrate`): node-to-surface
penalty contact with damping and Coulomb friction (elastic stick spring per node,
capped at ``μ N``), frictionless with ``friction=0``. The force the fibres exert
on the surface is :attr:`RigidSurface.reaction_force_N` (for shear-box and grip
outputs).

Energies (sum = work done by the fibres against the surface forces):
``<name>_elastic_J`` (stored now), ``<name>_damping_J``, ``<name>_friction_J``
(cumulative dissipation) and ``<name>_motion_J`` (minus the work the surface's
own motion has put into the fibres).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import logging

import numpy as np

from ._kernels import contact_walls as _kw
from .contact import _input_error, _positive, default_stiffness, system_arrays

__all__ = ["RigidPlane", "RigidCylinder", "RigidSurface"]

logger = logging.getLogger(__name__)


def _vec3(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v, np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise _input_error(f"{name} must be a finite 3-vector, got {v!r}")
    return a


def _unit(name: str, v: Any) -> np.ndarray:
    a = _vec3(name, v)
    n = np.linalg.norm(a)
    if n == 0:
        raise _input_error(f"{name} must be non-zero")
    return a / n


class RigidSurface:
    """Common machinery of :class:`RigidPlane` and :class:`RigidCylinder` (not used directly)."""

    _kind: int

    def __init__(self, point: Sequence[float], direction: Sequence[float], *, radius_m: float = 0.0,
                 velocity: Sequence[float] = (0.0, 0.0, 0.0),
                 motion: Callable[[float], Sequence[float]] | None = None, friction: float = 0.0,
                 nodes: Sequence[int] | None = None, stiffness_N_m: float | None = None,
                 penalty_scale: float = 1.0, tangential_ratio: float = 0.5, damping_ratio: float = 0.1,
                 name: str = "wall") -> None:
        self.point = _vec3("point", point)
        self.direction = _unit("normal / axis_dir", direction)
        self.radius_m = float(radius_m)
        self.velocity = _vec3("velocity", velocity)
        if motion is not None and not callable(motion):
            raise _input_error("motion must be a callable u(t) -> (3,) displacement [m]")
        if motion is not None and np.any(self.velocity != 0):
            raise _input_error("give either velocity= or motion=, not both")
        self.motion = motion
        self.friction = _positive("friction", friction, allow_zero=True)
        self._nodes_user = None if nodes is None else np.unique(np.asarray(nodes, np.int64))
        self._k_user = None if stiffness_N_m is None else _positive("stiffness_N_m", stiffness_N_m)
        self.penalty_scale = _positive("penalty_scale", penalty_scale)
        self.tangential_ratio = _positive("tangential_ratio", tangential_ratio)
        self.damping_ratio = _positive("damping_ratio", damping_ratio, allow_zero=True)
        self.name = str(name)
        self.reaction_force_N = np.zeros(3)

    def position(self, t: float) -> np.ndarray:
        """Reference point of the surface at time ``t`` [s] (m)."""
        if self.motion is not None:
            return self.point + _vec3("motion(t)", self.motion(float(t)))
        return self.point + self.velocity * float(t)

    def prepare(self, system: Any, node_mass_kg: np.ndarray) -> None:
        a = system_arrays(system)
        n = a["x0"].shape[0]
        nodes = np.arange(n, dtype=np.int64) if self._nodes_user is None else self._nodes_user
        if nodes.size and (nodes.min() < 0 or nodes.max() >= n):
            raise _input_error(f"{self.name}: nodes must be in 0..{n - 1}")
        m = np.ascontiguousarray(node_mass_kg, np.float64)
        if m.shape != (n,):
            raise _input_error(f"node_mass_kg must be (N,) = ({n},), got shape {m.shape}")
        self._nodes = nodes
        self._nr = np.ascontiguousarray(a["node_radius"][nodes])
        self._m = np.ascontiguousarray(m[nodes])
        self.stiffness_N_m = (self._k_user if self._k_user is not None
                              else default_stiffness(system, a["radius"], a["length"], self.penalty_scale))
        self.tangential_stiffness_N_m = self.tangential_ratio * self.stiffness_N_m
        pos = self._m[self._m > 0]
        self._m_min = float(pos.min()) if pos.size else 0.0
        k = nodes.size
        self._ut = np.zeros((k, 3))
        self._slip = np.zeros(k, np.bool_)
        self._fn = np.zeros(k)
        self._ft = np.zeros((k, 3))
        self._fd = np.zeros((k, 3))  # normal damping force per node of the last step [N]
        self._e = np.zeros(4)  # elastic (now), damping, friction, motion input (cumulative)
        self._n_nodes = n
        # initial overclosure: stored at t = 0 (the integrator books it as initial energy); the
        # evaluation at rest leaves no history behind
        x0 = np.array(a["x0"], np.float64)
        fn0 = np.zeros(k)
        self._e[0] = _kw._wall_forces(
            x0, np.zeros_like(x0), nodes, self._nr, self._m, self._kind, self.position(0.0), self.direction,
            self.radius_m, np.zeros(3), self.stiffness_N_m, self.tangential_stiffness_N_m, self.damping_ratio,
            self.friction, 0.0, np.zeros((k, 3)), np.zeros(k, np.bool_), np.zeros_like(x0), fn0,
            np.zeros((k, 3)), np.zeros((k, 3)))[0]
        depth = fn0 / self.stiffness_N_m
        deep = depth > 1e-6 * self._nr  # beyond round-off of the positions
        self.initial_overclosures = {"count": int(deep.sum()), "max_depth_m": float(depth.max()) if k else 0.0}
        if deep.any():
            logger.warning("%s: %d node(s) initially overclosed, deepest %.3g m: %.3g J stored at t = 0",
                           self.name, deep.sum(), depth.max(), self._e[0])

    def add_forces(self, t: float, dt: float, x: np.ndarray, v: np.ndarray, f: np.ndarray,
                   m: np.ndarray) -> None:
        x = np.ascontiguousarray(x, np.float64)
        v = np.ascontiguousarray(v, np.float64)
        p = self.position(t)
        if self.motion is not None:
            vel = (p - self.position(t - dt)) / dt if dt > 0 else np.zeros(3)
        else:
            vel = self.velocity
        tgt = f if (f.dtype == np.float64 and f.flags.c_contiguous) else np.zeros(f.shape)
        vel = np.ascontiguousarray(vel, np.float64)
        # second half of the previous step's motion work, at this step's surface velocity
        w_prev = -0.5 * float(dt) * float(self.reaction_force_N @ vel)
        e_el, e_d, e_f, w_in, fx, fy, fz = _kw._wall_forces(
            x, v, self._nodes, self._nr, self._m, self._kind, p, self.direction, self.radius_m,
            vel, self.stiffness_N_m, self.tangential_stiffness_N_m,
            self.damping_ratio, self.friction, float(dt), self._ut, self._slip, tgt, self._fn, self._ft, self._fd)
        if tgt is not f:
            f += tgt
        self._e[0] = e_el
        self._e[1] += e_d
        self._e[2] += e_f
        self._e[3] += w_in + w_prev
        self.reaction_force_N = -np.array([fx, fy, fz])

    def stable_dt(self) -> float:
        k = max(self.stiffness_N_m, self.tangential_stiffness_N_m)
        return math.sqrt(self._m_min / k) if self._m_min > 0 else math.inf

    def energies(self) -> dict[str, float]:
        e = self._e
        return {f"{self.name}_elastic_J": float(e[0]), f"{self.name}_damping_J": float(e[1]),
                f"{self.name}_friction_J": float(e[2]), f"{self.name}_motion_J": -float(e[3])}

    def outputs(self) -> dict[str, np.ndarray]:
        """Per node (N,) ``normal_force_N``, ``friction_force_N`` (magnitudes), ``in_contact``;
        ``reaction_force_N`` (3,) on the surface."""
        fn = np.zeros(self._n_nodes)
        ft = np.zeros(self._n_nodes)
        fn[self._nodes] = self._fn
        ft[self._nodes] = np.linalg.norm(self._ft, axis=1)
        return {"normal_force_N": fn, "friction_force_N": ft, "in_contact": fn > 0,
                "reaction_force_N": self.reaction_force_N.copy()}

    def get_state(self) -> dict:
        return {"ut": self._ut.copy(), "slip": self._slip.copy(), "e": self._e.copy(),
                "fn": self._fn.copy(), "ft": self._ft.copy(), "fd": self._fd.copy(),
                "reaction_force_N": self.reaction_force_N.copy()}

    def set_state(self, d: dict) -> None:
        self._ut[:] = d["ut"]
        self._slip[:] = d["slip"]
        self._e[:] = d["e"]
        if "fd" in d:  # checkpoints written before the centred damping and friction work lack them
            self._fn[:] = d["fn"]
            self._ft[:] = d["ft"]
            self._fd[:] = d["fd"]
            self.reaction_force_N = np.asarray(d["reaction_force_N"], np.float64).copy()


class RigidPlane(RigidSurface):
    """A rigid plane; fibres stay on the side ``normal`` points to.

    Parameters
    ----------
    point : (3,) a point of the plane at t = 0 [m].
    normal : (3,) outward normal (normalised here).
    velocity : (3,) constant velocity of the plane [m/s]; or ``motion=u(t)`` displacement [m].
    friction : Coulomb coefficient (0: frictionless).
    nodes : node indices that may touch it (default all).
    stiffness_N_m, penalty_scale, tangential_ratio, damping_ratio : as in
        :class:`solver.contact.BeamContact`.
    name : str, default "plane" (prefix of the energy keys).

    Attributes
    ----------
    initial_overclosures : dict
        ``{"count": int, "max_depth_m": float}`` of nodes inside the surface at :meth:`prepare`
        (their elastic energy is stored at t = 0 and booked as initial energy).

    Examples
    --------
    >>> w = RigidPlane((0, 0, 0), (0, 0, 1), friction=0.2, name="floor")
    >>> sorted(w.energies_keys())
    ['floor_damping_J', 'floor_elastic_J', 'floor_friction_J', 'floor_motion_J']
    """

    _kind = _kw.PLANE

    def __init__(self, point, normal, *, velocity=(0.0, 0.0, 0.0), motion=None, friction=0.0, nodes=None,
                 stiffness_N_m=None, penalty_scale=1.0, tangential_ratio=0.5, damping_ratio=0.1,
                 name="plane") -> None:
        super().__init__(point, normal, velocity=velocity, motion=motion, friction=friction, nodes=nodes,
                         stiffness_N_m=stiffness_N_m, penalty_scale=penalty_scale,
                         tangential_ratio=tangential_ratio, damping_ratio=damping_ratio, name=name)

    def energies_keys(self) -> list[str]:
        return [f"{self.name}_{k}_J" for k in ("elastic", "damping", "friction", "motion")]


class RigidCylinder(RigidSurface):
    """A rigid circular cylinder (infinite along its axis); fibres stay outside (or inside).

    Parameters
    ----------
    axis_point : (3,) a point of the axis at t = 0 [m].
    axis_dir : (3,) axis direction.
    radius : float, cylinder radius [m].
    inside : bool, default False — fibres kept inside a tube instead of outside a rod.
    velocity, motion, friction, nodes, stiffness_N_m, penalty_scale, tangential_ratio,
    damping_ratio : as in :class:`RigidPlane`.
    name : str, default "cylinder".
    """

    def __init__(self, axis_point, axis_dir, radius, *, inside=False, velocity=(0.0, 0.0, 0.0), motion=None,
                 friction=0.0, nodes=None, stiffness_N_m=None, penalty_scale=1.0, tangential_ratio=0.5,
                 damping_ratio=0.1, name="cylinder") -> None:
        radius = _positive("radius", radius)
        self._kind = _kw.CYLINDER_INSIDE if inside else _kw.CYLINDER_OUTSIDE
        super().__init__(axis_point, axis_dir, radius_m=radius, velocity=velocity, motion=motion,
                         friction=friction, nodes=nodes, stiffness_N_m=stiffness_N_m,
                         penalty_scale=penalty_scale, tangential_ratio=tangential_ratio,
                         damping_ratio=damping_ratio, name=name)
