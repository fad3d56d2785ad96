"""previs: previsualization in robotics by the atomic approach (Rönkkö).

A model is made of identical unit-ball atoms joined by bonds; the user says which atoms may collide,
and interaction dynamics emerge. :class:`Model` describes it, :class:`World` runs it.
"""

from .errors import ModelError, PrevisError, RunawayError, StabilityError
from .model import Model, World

__all__ = ["Model", "World", "PrevisError", "ModelError", "StabilityError", "RunawayError"]
__version__ = "0.1.0"
