"""solver: a compact explicit finite-element solver for fibres as beams (SI units inside).

Modules: ``scene`` (TOML scenes), ``elements`` (beam kernels), ``contact``,
``integrate`` (central difference), ``bc`` (boundary conditions, reference
points), ``output`` (history, frames), ``verify`` (closed-form cases).

Examples
--------
>>> import numpy as np
>>> from solver import Material, BeamSystem, FixedNodes, ReferencePoint, SmoothRamp, Simulation
>>> z = np.linspace(0, 1e-4, 11)
>>> sys_ = BeamSystem.from_arrays(np.c_[0 * z, 0 * z, z], np.c_[np.arange(10), np.arange(1, 11)],
...                               5e-6, Material.pet())
>>> sim = Simulation(sys_, bcs=[FixedNodes([0]), ReferencePoint([10], displacement=SmoothRamp(
...     vector_m=(0, 0, 1e-7), duration_s=1e-6))], quasi_static=True)
"""

from .bc import FixedNodes, NodalLoad, ReferencePoint, SmoothRamp
from .contact import BeamContact
from .node_contact import NodeChainContact
from .integrate import ForceProvider, Simulation, SolverInstability
from .material import Material
from .system import BeamSystem
from .scenes import RunResult, run_scene
from .walls import RigidCylinder, RigidPlane

__all__ = [
    "Material", "BeamSystem", "ReferencePoint", "FixedNodes", "NodalLoad", "SmoothRamp", "Simulation",
    "SolverInstability", "ForceProvider", "BeamContact", "NodeChainContact", "RigidPlane", "RigidCylinder", "run_scene", "RunResult",
]
