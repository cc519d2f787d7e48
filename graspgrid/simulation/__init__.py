"""Grasp simulation in MuJoCo: label feasible grasps the way the paper did with FleX.

* :mod:`.spec` — :class:`SimulationSpec`, every number that decides a label (stored with results).
* :mod:`.decomposition` — CoACD convex decomposition, cached by mesh hash and settings.
* :mod:`.model` — the gripper-and-object MuJoCo model, built from the core's GripperDescription.
* :mod:`.rollout` — batched multi-threaded rollouts, the divergence choke point, labels.
"""

from graspgrid.simulation.decomposition import Decomposition, decompose
from graspgrid.simulation.model import GraspModel, build_model
from graspgrid.simulation.rollout import GraspSimulator, SimulationResult, check_trajectory, simulate_grasps
from graspgrid.simulation.spec import DecompositionSpec, SimulationSpec

__all__ = [
    "Decomposition",
    "DecompositionSpec",
    "GraspModel",
    "GraspSimulator",
    "SimulationResult",
    "SimulationSpec",
    "build_model",
    "check_trajectory",
    "decompose",
    "simulate_grasps",
]
