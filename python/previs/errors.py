"""The exceptions of previs, all rooted at :class:`PrevisError`.

Every message is one sentence that names what is wrong and where (which array, atom, bond,
component or round), so that a user can fix the input without reading a traceback.
"""

from __future__ import annotations


class PrevisError(Exception):
    """Base of every error previs raises on purpose."""


class ModelError(PrevisError, ValueError):
    """A model cannot be built from the input: wrong shapes, types, values or rules.

    An error the engine found carries its fields as attributes, so that code never reads them
    out of the message. Every such error has ``kind`` (below) and, where it is about them:

    - ``atom``: the one atom concerned (an index into the model; for ``atom_index`` the index
      given, which is out of range);
    - ``atoms``: every atom concerned, as a list (``[atom]``, or the two atoms of a pair);
    - ``bond``: the bond concerned (its row in ``bonds``);
    - ``component``: the component concerned (its index, ``groups``' numbering).

    Those absent are ``None`` (``atoms``: ``[]``). By ``kind``, the other attributes:

    ==================== ========================================================================
    ``length``           ``what`` has ``got`` entries, ``expected`` expected
    ``non_finite``       ``what`` of ``atom`` is ``value`` (NaN or infinite)
    ``non_finite_bond``  ``what`` of ``bond`` is ``value``
    ``atom_index``       row ``row`` of ``what`` names ``atom``, outside ``0..n_atoms``
    ``too_many``         ``got`` of ``what``; the engine holds at most ``most``
    ``self_bond``        ``bond`` joins ``atom`` to itself
    ``duplicate_bond``   ``bond`` joins ``atoms``, which bond ``first`` already joins
    ``negative_desired`` the desired distance of ``bond`` is ``value`` < 0
    ``damping``          the damping of ``atom`` is ``value``, outside [0, 1]
    ``tau``              ``tau`` is ``value``, not a finite number > 0
    ``component_index``  ``what`` names ``component``, outside ``0..n_components``
    ``component_of_atom`` ``atom`` is in ``component``, outside ``0..n_components``
    ``gap``              the self-collision gap of ``component`` is ``gap`` < 1
    ``gap_twice``        the self-collision rule of ``component`` is given twice
    ``coincident``       ``atoms`` (a pair) ``why`` ("bond", "may collide") but start at ``at``
    ``friction``         friction rule ``row`` gives ``component`` and ``other_component`` the
                         coefficient ``value``, not a finite number >= 0
    ``friction_without_collision`` friction rule ``row`` names ``component`` and
                         ``other_component``, whose atoms may not collide
    ``friction_twice``   friction rule ``row`` names ``component`` and ``other_component`` again
    ``unstable``         (:class:`StabilityError`) ``tau`` > ``max_tau``; ``stiffest``: the
                         stiffest mode per round, around ``atom``
    ==================== ========================================================================

    Errors found in Python before the engine sees the input (shapes, types) have ``kind == ""``.

    From :meth:`previs.Scene.build`, the message ends with the atoms and component named by the
    scene ("(that is 'rod' atom 3)"), and ``components`` lists the names of the components
    concerned, the first where a scene file reports the error.
    """

    kind: str = ""
    atom: int | None = None
    atoms: list[int] = []  # never mutated: an error that has atoms sets its own list
    bond: int | None = None
    component: int | None = None
    components: list[str] = []


class StabilityError(ModelError):
    """``tau`` is too large for the stiffness of the bonds (``kind == "unstable"``).

    ``max_tau`` holds the largest stable value found, ``tau`` the one given, ``atom`` the atom
    the stiffest mode is around.
    """

    max_tau: float


class RunawayError(PrevisError, RuntimeError):
    """A round produced a non-finite or exploding state; the world keeps the last good round.

    ``kind`` is ``"runaway"``; ``round`` is the round that failed, ``atoms`` the first few atoms
    concerned (a list), ``n_bad`` how many there were in all, ``reason`` what went wrong
    ("position or velocity became NaN or infinite", or "... grew past 1e12").
    """

    kind: str = "runaway"
    round: int
    atoms: list[int]
    n_bad: int
    reason: str


class HookError(PrevisError, RuntimeError):
    """A hook of a :class:`~previs.Simulation` raised; the run stopped at ``round``.

    ``name`` is the hook's name; the hook's own exception is chained as ``__cause__`` and the
    message ends with the frames of its traceback outside previs (the user's code).
    """

    def __init__(self, message: str, *, name: str = "", round: int = -1) -> None:
        super().__init__(message)
        self.name = name
        self.round = round


class ControllerError(HookError):
    """A controller (a hook that acts on atoms) raised; see :class:`HookError`."""


class SceneError(ModelError):
    """A scene cannot be built: a component, rule or scene-file entry is wrong.

    The message names the component or rule (and, from a file, the file, line and key);
    ``components`` the names of the components it is about, ``key`` the component's key at
    fault (``"radius"``, ``"u"``; None where it is no one key).
    """

    def __init__(self, message: str = "", *, components: list[str] | None = None,
                 key: str | None = None) -> None:  # fmt: skip
        super().__init__(message)
        if components:
            self.components = list(components)
        self.key = key


class SceneFileError(SceneError):
    """A scene file has problems; ``problems`` lists every one as ``(file, line, key, message)``."""

    def __init__(self, problems: list[tuple[str, int | None, str, str]]) -> None:
        self.problems = list(problems)
        lines = [_problem_line(*p) for p in self.problems]
        head = lines[0] if len(lines) == 1 else f"{len(lines)} problems in {self.problems[0][0]}:"
        super().__init__(head if len(lines) == 1 else "\n  ".join([head, *lines]))


def _problem_line(file: str, line: int | None, key: str, message: str) -> str:
    at = f"{file}:{line}" if line else file
    return f"{at}: {key}: {message}" if key else f"{at}: {message}"
