"""The trust rule: a scene file is data; the code it names runs only when the user trusts it.

A scene names code in ``module:object`` references (``[[controller]] object = ...``). previs's own
components (modules ``previs`` and ``previs.*``) always run. Any other reference runs only when
the user trusts it, by one of:

- ``--trust`` on the command (``trust=True`` in Python): everything the scene names;
- the allow-list in the user's config, ``~/.config/previs/trust.toml`` (``$XDG_CONFIG_HOME``
  moves it; ``$PREVIS_TRUST_FILE`` names another file)::

      modules = ["mylab", "mylab.robots"]    # these modules and the modules inside them
      folders = ["~/lab/scenes"]             # scene files in these folders (and below)

A scene embedded in a trajectory has no folder: only ``--trust`` and ``modules`` apply to it.
Nothing is imported before the decision, so a module's import-time code does not run either.

:class:`Trust` is the decision, :func:`using` makes one the current one while a scene is read
(the scene-file reader calls it), :func:`require` is what the one place that resolves objects
(:mod:`previs.control.scenetable`) asks before importing.
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from .errors import SceneError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["Trust", "TrustError", "add_option", "config_path", "is_own", "require", "using"]

OPT_IN = "pass --trust (trust=True in Python) or list its module in {config}"


class TrustError(SceneError):
    """A scene names code that the user has not trusted; nothing of it was imported."""


def config_path() -> Path:
    """The allow-list file: ``$PREVIS_TRUST_FILE``, else ``$XDG_CONFIG_HOME/previs/trust.toml``
    (``~/.config`` when unset)."""
    if os.environ.get("PREVIS_TRUST_FILE"):
        return Path(os.environ["PREVIS_TRUST_FILE"]).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base) / "previs" / "trust.toml"


def module_of(ref: str) -> str:
    return ref.partition(":")[0].strip()


def _within(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def is_own(ref: str) -> bool:
    """Whether ``ref`` names one of previs's own components (module ``previs`` or inside it)."""
    return _within(module_of(ref), ("previs",))


@dataclass(frozen=True)
class Trust:
    """Which ``module:object`` references of a scene may be imported and run.

    ``everything``: all of them (``--trust``); ``modules``: these modules and those inside them;
    ``folders``: references in scene files inside these folders. ``audit=True`` imports nothing
    untrusted and raises nothing: the references are only recorded in ``refused`` (what
    ``previs check`` lists)."""

    everything: bool = False
    modules: tuple[str, ...] = ()
    folders: tuple[Path, ...] = ()
    source: str = ""  # where the allow-list came from, for messages
    audit: bool = False
    refused: list[str] = field(default_factory=list, compare=False)

    @classmethod
    def from_config(cls, path: Path | None = None, *, everything: bool = False, audit: bool = False) -> Trust:
        """The user's allow-list (:func:`config_path`); a missing file trusts nothing but previs."""
        p = config_path() if path is None else Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            return cls(everything=everything, source=str(p), audit=audit)
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(f"cannot read the trust list {p}: {e}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"the trust list {p} is not valid TOML: {e}") from None
        unknown = sorted(set(data) - {"modules", "folders"})
        if unknown:
            raise SceneError(f"the trust list {p} has unknown key {unknown[0]!r} (keys: modules, folders)")
        mods, dirs = data.get("modules", []), data.get("folders", [])
        for key, v in (("modules", mods), ("folders", dirs)):
            if not (isinstance(v, list) and all(isinstance(x, str) and x.strip() for x in v)):
                raise SceneError(f"the trust list {p}: {key} must be a list of non-empty strings")
        folders = tuple(_resolve(p.parent / Path(d).expanduser()) for d in dirs)
        return cls(everything, tuple(m.strip() for m in mods), folders, str(p), audit)

    @classmethod
    def of(cls, trust: bool | Trust | None, *, audit: bool = False) -> Trust:
        """``trust`` as given to :func:`previs.scenefile.load`: ``None`` the user's config,
        ``True`` everything, ``False`` previs's own components only, or a :class:`Trust`."""
        if isinstance(trust, Trust):
            return trust
        if trust is None or trust is True:
            return cls.from_config(everything=trust is True, audit=audit)
        if trust is False:
            return cls(audit=audit, source=str(config_path()))
        raise TypeError(f"trust must be None, True, False or a previs.trust.Trust, got {trust!r}")

    def allows(self, ref: str, scene_file: str | Path | None = None) -> bool:
        if self.everything or is_own(ref) or _within(module_of(ref), self.modules):
            return True
        if scene_file is None or not self.folders:
            return False
        f = _resolve(Path(scene_file))
        return any(f.is_relative_to(d) for d in self.folders)

    def message(self, ref: str) -> str:
        return (
            f"scene object {ref!r} is not part of previs and is not trusted, so previs did not "
            f"import or run it; to run it, {OPT_IN.format(config=self.source or config_path())}"
        )


TrustArg = bool | Trust | None  # what scenefile.load(trust=...) takes: see Trust.of


def _resolve(p: Path) -> Path:
    try:
        return p.resolve()
    except OSError:  # pragma: no cover - a broken path resolves to itself
        return p.absolute()


# The decision in force while a scene is read, and the file it is read from (None: from text).
_CURRENT: contextvars.ContextVar[tuple[Trust, str | None] | None] = contextvars.ContextVar(
    "previs_trust", default=None
)


@contextlib.contextmanager
def using(trust: bool | Trust | None, scene_file: str | Path | None = None) -> Iterator[Trust]:
    """Make ``trust`` (as :meth:`Trust.of` takes it) the current decision while a scene is read.

    ``None`` inside another :func:`using` keeps that one's decision (the command line's
    ``--trust``, ``previs check``'s audit) and only changes the scene file."""
    cur = _CURRENT.get()
    t = cur[0] if trust is None and cur is not None else Trust.of(trust)
    token = _CURRENT.set((t, None if scene_file is None else str(scene_file)))
    try:
        yield t
    finally:
        _CURRENT.reset(token)


def require(ref: str) -> bool:
    """Asked before ``ref`` is imported. True: import it. False (only in an audit): do not, it was
    recorded in ``refused``. Raises :class:`TrustError` when it is not trusted.

    Outside :func:`using` (a scene made in Python, by the user's own code) the user's config
    decides, as when a scene file is read without a ``trust`` argument."""
    cur = _CURRENT.get()
    t, file = cur if cur is not None else (Trust.of(None), None)
    if t.allows(ref, file):
        return True
    if t.audit:
        t.refused.append(ref)
        return False
    raise TrustError(t.message(ref))


def add_option(p: argparse.ArgumentParser, default=argparse.SUPPRESS) -> None:
    """The commands' ``--trust``, before or after the subcommand (SUPPRESS keeps the value given
    before it); :func:`previs.cli.main` makes it the decision for every scene the command reads."""
    p.add_argument(
        "--trust",
        action="store_true",
        default=default,
        help="run code the scene names outside previs ([[controller]] object = 'module:object'); "
        "without it only previs's own components and the trust list's run (docs/security.md)",
    )
