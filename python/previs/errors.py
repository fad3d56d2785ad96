"""The exceptions of previs, all rooted at :class:`PrevisError`.

Every message is one sentence that names what is wrong and where (which array, atom, bond,
component or round), so that a user can fix the input without reading a traceback.
"""

from __future__ import annotations


class PrevisError(Exception):
    """Base of every error previs raises on purpose."""


class ModelError(PrevisError, ValueError):
    """A model cannot be built from the input: wrong shapes, types, values or rules."""


class StabilityError(ModelError):
    """``tau`` is too large for the stiffness of the bonds.

    ``max_tau`` holds the largest stable value found.
    """

    max_tau: float


class RunawayError(PrevisError, RuntimeError):
    """A round produced a non-finite or exploding state; the world keeps the last good round.

    ``round`` is the round that failed, ``atoms`` the first few atoms concerned.
    """

    round: int
    atoms: list[int]
