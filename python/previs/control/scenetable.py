"""The ``[[controller]]`` table of scene files: software components named ``module:object``.

::

    [[controller]]
    object = "previs.control.robots:GoalSteering"   # module:object, importable
    params = { goal = [58.0, 14.0] }                 # keyword arguments for it (optional)
    atoms = ["wheel_l", "wheel_r"]                   # components it may push (optional)
    every = 10                                       # it runs every 10 rounds (default 1)
    name = "steer"                                   # in error messages (default: the object's)
    senses = { com = ["CentreOfMass", "chassis"] }   # reading -> [sensor, its arguments...]

``object``: ``module`` is looked up first in the scene file's folder (``module.py`` or a package
``module/`` beside the scene: :func:`module_in_folder`), then on Python's import path. A class is
called with ``params`` to make the controller; a function is called with ``params`` if there are
any (a factory), else used itself as the controller. A controller with an
``attach(sim, every)`` method attaches itself (it may add several hooks: a gripper and its
finger drivers); otherwise it is added by :meth:`previs.Simulation.add_controller`, with
``senses`` from the file or, if the file gives none, from its own ``senses()`` method. Sensor
names are those of :mod:`previs.control.sensors`.

:mod:`previs.scenefile` reads and writes the table with :func:`load_table` and :func:`dump_table`;
a scene keeps the specs in ``extras["controller"]``. :meth:`ControllerSpec.attach` puts one on a
simulation (``Scene.simulation()`` calls it for each), :func:`attach` all of a list.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import trust as _trust
from ..errors import ModelError
from . import sensors as _sensors

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = ["ControllerSpec", "attach", "load_table", "dump_table", "module_in_folder", "import_object"]

KEYS = ("object", "params", "atoms", "every", "name", "senses")
SENSORS = {
    k: getattr(_sensors, k) for k in _sensors.__all__ if k[0].isupper() and k not in ("Frame", "Sensor")
}


@dataclass
class ControllerSpec:
    """One ``[[controller]]`` entry, checked and with its object imported.

    ``folder``: the scene file's folder, where ``object``'s module is looked up first (None for a
    scene read from text)."""

    object: str
    params: dict[str, Any] = field(default_factory=dict)
    atoms: list[str] | None = None
    every: int = 1
    name: str = ""
    senses: dict[str, list] | None = None
    # False when read from a scene whose trust did not cover the object (``previs check``'s
    # audit): it was not imported, and making it raises previs.trust.TrustError.
    trusted: bool = field(default=True, repr=False, compare=False)
    folder: str | None = field(default=None, compare=False, repr=False)

    def target(self) -> Any:
        """The object, imported (from its scene's folder first); the trust decision was taken
        when the scene was read."""
        if not self.trusted:
            raise _trust.TrustError(_trust.Trust.of(None).message(self.object))
        return import_object(self.object, self.folder)

    def attach(self, sim: Simulation) -> Any:
        """Make the controller and attach it to ``sim``; returns the controller object."""
        t = self.target()
        if isinstance(t, type) or self.params:
            try:
                obj = t(**self.params)
            except TypeError as e:
                raise ModelError(
                    f"controller {self.object!r}: cannot make it with params {self.params}: {e}"
                ) from None
        else:
            obj = t
        if hasattr(obj, "attach"):
            obj.attach(sim, every=self.every)
        else:
            senses: dict[str, Any] | None = None
            if self.senses is not None:
                senses = {k: SENSORS[v[0]](*v[1:]) for k, v in self.senses.items()}
            elif callable(getattr(obj, "senses", None)):
                senses = obj.senses()
            sim.add_controller(obj, self.atoms, every=self.every, senses=senses, name=self.name)
        return obj


def _parse(ref: str) -> tuple[str, str]:
    mod, sep, obj = ref.partition(":")
    if not sep or not mod or not obj:
        raise ModelError(f"object must be 'module:object', got {ref!r}")
    return mod, obj


# Top-level module names this module loaded from a scene's folder: one of them may be replaced by
# the module of the same name beside another scene; a module imported otherwise is never replaced.
_FROM_FOLDER: dict[str, str] = {}


def module_in_folder(module: str, folder: str | Path | None) -> Path | None:
    """The file a scene in ``folder`` gets for ``module`` (dotted) from its own folder: the top
    name as ``folder/top.py`` or a package ``folder/top/``; None where the folder has neither (the
    module then comes from Python's import path). Runs no code, so a caller can decide whether to
    trust the file before :func:`import_object` runs it."""
    if folder is None:
        return None
    top = module.partition(".")[0]
    spec = importlib.machinery.PathFinder.find_spec(top, [str(folder)])
    if spec is None or not spec.origin or not Path(spec.origin).is_file():
        return None
    return Path(spec.origin).resolve()


def _load_from_folder(module: str, file: Path) -> None:
    """Put the top package or module of ``module`` from ``file`` in ``sys.modules``."""
    top = module.partition(".")[0]
    have = sys.modules.get(top)
    if have is not None:
        if Path(getattr(have, "__file__", None) or "").resolve() == file:
            return
        if top not in _FROM_FOLDER:
            raise ModelError(
                f"module {top!r} beside the scene ({file}) has the name of the module already "
                f"imported from {getattr(have, '__file__', None) or 'Python itself'}; rename it"
            )
        for name in [m for m in sys.modules if m == top or m.startswith(top + ".")]:
            del sys.modules[name]  # the module of that name beside another scene
    spec = importlib.util.spec_from_file_location(
        top, file, submodule_search_locations=[str(file.parent)] if file.name == "__init__.py" else None
    )
    assert spec is not None and spec.loader is not None
    m = importlib.util.module_from_spec(spec)
    sys.modules[top] = m
    try:
        spec.loader.exec_module(m)
    except Exception as e:
        del sys.modules[top]
        raise ModelError(f"cannot import module {module!r} from {file}: {type(e).__name__}: {e}") from None
    _FROM_FOLDER[top] = str(file)


def import_object(ref: str, folder: str | Path | None = None) -> Any:
    """The object ``ref`` = ``"module:object"`` names (``object`` may be dotted), its module looked
    up in ``folder`` first (:func:`module_in_folder`), then on Python's import path."""
    mod, sep, obj = ref.partition(":")
    if not sep or not mod or not obj:
        raise ModelError(f"object must be 'module:object', got {ref!r}")
    file = module_in_folder(mod, folder)
    if file is not None:
        _load_from_folder(mod, file)
    try:
        m = importlib.import_module(mod)
    except ImportError as e:
        where = f" (nor beside the scene, in {folder})" if folder is not None and file is None else ""
        raise ModelError(f"cannot import module {mod!r}{where}: {e}") from None
    out: Any = m
    for part in obj.split("."):
        if not hasattr(out, part):
            raise ModelError(f"module {mod!r} has no {obj!r}")
        out = getattr(out, part)
    return out


def load_table(value: Any, problem, folder: str | Path | None = None) -> list[ControllerSpec]:
    """``[[controller]]`` -> specs; every problem is reported at its key (``problem(path, msg)``).
    ``folder``: the scene file's folder, where each ``object``'s module is looked up first."""
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        problem((), "controller must be an array of tables ([[controller]])")
        return []
    out = []
    for i, t in enumerate(value):
        bad = False
        for k in t:
            if k not in KEYS:
                problem((i, k), f"unknown key {k!r} in [[controller]] (keys: {', '.join(KEYS)})")
                bad = True
        obj = t.get("object")
        if not isinstance(obj, str):
            problem((i, "object"), "[[controller]] needs object = 'module:object'")
            continue
        trusted = True
        try:
            _parse(obj)
            trusted = _trust.require(obj)  # False: an audit (previs check) records it, unimported
            if trusted:
                import_object(obj, folder)
        except ModelError as e:
            problem((i, "object"), str(e))
            bad = True
        params = t.get("params", {})
        if not isinstance(params, dict):
            problem((i, "params"), "params must be a table of keyword arguments")
            bad = True
        atoms = t.get("atoms")
        if isinstance(atoms, str):
            atoms = [atoms]
        if atoms is not None and not (isinstance(atoms, list) and all(isinstance(a, str) for a in atoms)):
            problem((i, "atoms"), "atoms must be a component name or a list of them")
            bad = True
        every = t.get("every", 1)
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            problem((i, "every"), f"every must be an integer >= 1, got {every!r}")
            bad = True
        name = t.get("name", "")
        if not isinstance(name, str):
            problem((i, "name"), "name must be a string")
            bad = True
        senses = t.get("senses")
        if senses is not None:
            if not isinstance(senses, dict):
                problem((i, "senses"), "senses must be a table: reading = [sensor, arguments...]")
                bad = True
            else:
                for k, v in senses.items():
                    if not (isinstance(v, list) and v and v[0] in SENSORS):
                        problem(
                            (i, "senses", k),
                            f"must be [sensor, arguments...], sensor one of {', '.join(SENSORS)}",
                        )
                        bad = True
        if not bad:
            where = None if folder is None else str(folder)
            out.append(
                ControllerSpec(obj, dict(params), atoms, every, name, senses, trusted=trusted, folder=where)
            )
    return out


def dump_table(specs: list[ControllerSpec]) -> list[dict]:
    out = []
    for s in specs:
        d: dict[str, Any] = {"object": s.object}
        if s.params:
            d["params"] = s.params
        if s.atoms is not None:
            d["atoms"] = s.atoms
        if s.every != 1:
            d["every"] = s.every
        if s.name:
            d["name"] = s.name
        if s.senses:
            d["senses"] = s.senses
        out.append(d)
    return out


def attach(sim: Simulation, specs: list[ControllerSpec] | None) -> list[Any]:
    """Make and attach each controller of ``specs`` (a scene's ``extras["controller"]``) to
    ``sim``; returns the controller objects, in order."""
    return [s.attach(sim) for s in specs or []]
