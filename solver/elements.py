"""Beam element properties: reference frames, section stiffness, lumped inertia, stable step.

The element is a geometrically exact (Simo–Reissner / Cosserat) two-node beam with nodal
rotations and a one-point (midpoint) rule; see :mod:`solver._kernels.beam` for the strain
measures. Axial and bending stiffness use E1, torsion and transverse shear use G12 (with
the shear correction factor of :class:`~solver.Material`).
"""

from __future__ import annotations

import math

import numpy as np

from ._kernels.beam import _stable_dt
from .system import BeamSystem

__all__ = ["reference_frames", "section_stiffness", "lumped_inertia", "element_stable_dt"]


def reference_frames(x0: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Orthonormal reference frames of the elements, (E, 3, 3): column 2 is the unit tangent.

    Column 0 is the component of the global axis least aligned with the tangent, made
    orthogonal to it; column 1 = column 2 x column 0 ... chosen so that det = +1.
    """
    d = x0[elements[:, 1]] - x0[elements[:, 0]]
    t = d / np.linalg.norm(d, axis=1)[:, None]
    ref = np.zeros_like(t)
    ref[np.arange(len(t)), np.argmin(np.abs(t), axis=1)] = 1.0
    e1 = ref - np.einsum("ij,ij->i", ref, t)[:, None] * t
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(t, e1)
    return np.ascontiguousarray(np.stack([e1, e2, t], axis=2))


def section_stiffness(system: BeamSystem) -> tuple[np.ndarray, np.ndarray]:
    """Shear/axial ``(kGA, kGA, EA)`` [N] and bending/torsion ``(EI, EI, GJ)`` [N m^2], each (E, 3)."""
    mat = system.material
    A = system.area_m2
    I = system.second_moment_m4
    cg = np.stack([mat.shear_correction * mat.G12_Pa * A] * 2 + [mat.E1_Pa * A], axis=1)
    ck = np.stack([mat.E1_Pa * I] * 2 + [mat.G12_Pa * 2 * I], axis=1)
    return np.ascontiguousarray(cg), np.ascontiguousarray(ck)


def lumped_inertia(system: BeamSystem, element_mass_scale: np.ndarray, rotary_scale: float):
    """Nodal mass [kg] and isotropic rotary inertia [kg m^2], (N,) each, after scaling.

    Each element gives half its mass ``ms rho A L0`` to each node and half its polar
    rotary inertia ``rs ms rho J L0`` (J = 2I) as an isotropic nodal inertia. The
    isotropic (polar) value doubles the physical bending rotary inertia, which raises
    the shear–rotation frequency and is reported as part of ``rotary_inertia_scaling``.
    """
    rho = system.material.density_kg_m3
    me = element_mass_scale * rho * system.area_m2 * system.rest_length_m
    je = rotary_scale * element_mass_scale * rho * 2 * system.second_moment_m4 * system.rest_length_m
    mass = np.zeros(system.n_nodes)
    jrot = np.zeros(system.n_nodes)
    for end in (0, 1):
        np.add.at(mass, system.elements[:, end], 0.5 * me)
        np.add.at(jrot, system.elements[:, end], 0.5 * je)
    return mass, jrot


def element_stable_dt(system: BeamSystem, element_mass_scale, rotary_scale: float, axial_force_N=None):
    """Element-by-element stable time step (E,) [s] without safety factor (see ``_stable_dt``)."""
    mat = system.material
    out = np.empty(system.n_elements)
    ms = np.broadcast_to(np.asarray(element_mass_scale, np.float64), (system.n_elements,)).copy()
    nax = np.zeros(system.n_elements) if axial_force_N is None else np.ascontiguousarray(axial_force_N, np.float64)
    _stable_dt(np.ascontiguousarray(system.rest_length_m), np.ascontiguousarray(system.area_m2),
               np.ascontiguousarray(system.second_moment_m4), mat.density_kg_m3, mat.E1_Pa, mat.G12_Pa,
               mat.shear_correction, ms, float(rotary_scale), nax, out)
    return out


def node_element_csr(n_nodes: int, elements: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR table node -> (element * 2 + end)."""
    flat = elements.reshape(-1)
    order = np.argsort(flat, kind="stable")
    ptr = np.zeros(n_nodes + 1, np.int64)
    np.cumsum(np.bincount(flat, minlength=n_nodes), out=ptr[1:])
    return ptr, order.astype(np.int64)


def section_constants(radius_m: np.ndarray) -> dict[str, np.ndarray]:
    """Area A, second moment I and polar moment J of circular sections (E,) each."""
    return {"A_m2": math.pi * radius_m**2, "I_m4": 0.25 * math.pi * radius_m**4, "J_m4": 0.5 * math.pi * radius_m**4}


def independent_parts(elements: np.ndarray, n_nodes: int, n_parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Split the elements into at most ``n_parts`` contiguous ranges that share no node.

    A cut before element e is allowed when every node of the elements before it is below
    every node of the elements from e on (fibres stored one after the other, as chains).
    Cuts are placed at the allowed positions nearest to equal element counts.

    Returns
    -------
    part_e, part_n : (P + 1,) int64
        Element and node boundaries: part k owns elements part_e[k]..part_e[k+1]-1 and nodes
        part_n[k]..part_n[k+1]-1 (nodes of no element go to the part below them). P = 1 when
        no cut is allowed.
    """
    E = len(elements)
    lo = elements.min(axis=1)
    hi = elements.max(axis=1)
    if E < 2:
        return np.array([0, E], np.int64), np.array([0, n_nodes], np.int64)
    pre_hi = np.maximum.accumulate(hi)[:-1]  # max node of elements < e, for e = 1..E-1
    suf_lo = np.minimum.accumulate(lo[::-1])[::-1][1:]  # min node of elements >= e
    cuts = np.flatnonzero(pre_hi < suf_lo) + 1
    chosen = []
    if cuts.size:
        for k in range(1, n_parts):
            i = int(np.searchsorted(cuts, k * E / n_parts))
            best = min((c for c in cuts[max(0, i - 1):i + 1]), key=lambda c: abs(c - k * E / n_parts))
            if (not chosen or best > chosen[-1]) and 0 < best < E:
                chosen.append(int(best))
    part_e = np.array([0] + chosen + [E], np.int64)
    part_n = np.array([0] + [int(lo[c:].min()) for c in chosen] + [n_nodes], np.int64)
    return part_e, part_n
