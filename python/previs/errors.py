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

    The message names the component or rule (and, from a file, the file, line and key).
    """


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
