"""previs: previsualization in robotics by the atomic approach (Rönkkö).

A model is made of identical unit-ball atoms joined by bonds; the user says which atoms may collide,
and interaction dynamics emerge. :class:`Model` describes it, :class:`World` runs it.
"""

from .errors import (
    ControllerError,
    HookError,
    ModelError,
    PrevisError,
    RunawayError,
    SceneError,
    SceneFileError,
    StabilityError,
)
from .model import Model, World
from .scene import Component, Scene
from .simulation import Simulation

# isort: split
from . import control  # noqa: F401  (previs.control: controllers, sensors, drivers, grasping)

__all__ = [
    "Model",
    "World",
    "Simulation",
    "Scene",
    "Component",
    "PrevisError",
    "ModelError",
    "StabilityError",
    "RunawayError",
    "SceneError",
    "SceneFileError",
    "HookError",
    "ControllerError",
]
__version__ = "0.5.0"
