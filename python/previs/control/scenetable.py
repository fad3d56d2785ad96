"""The ``[[controller]]`` table of scene files: software components named ``module:object``.

::

    [[controller]]
    object = "previs.control.robots:GoalSteering"   # module:object, importable
    params = { goal = [58.0, 14.0] }                 # keyword arguments for it (optional)
    atoms = ["wheel_l", "wheel_r"]                   # components it may push (optional)
    every = 10                                       # it runs every 10 rounds (default 1)
    name = "steer"                                   # in error messages (default: the object's)
    senses = { com = ["CentreOfMass", "chassis"] }   # reading -> [sensor, its arguments...]

``object``: a class is called with ``params`` to make the controller; a function is called with
``params`` if there are any (a factory), else used itself as the controller. A controller with an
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
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .. import trust as _trust
from ..errors import ModelError
from . import sensors as _sensors

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = ["ControllerSpec", "attach", "load_table", "dump_table"]

KEYS = ("object", "params", "atoms", "every", "name", "senses")
SENSORS = {
    k: getattr(_sensors, k) for k in _sensors.__all__ if k[0].isupper() and k not in ("Frame", "Sensor")
}


@dataclass
class ControllerSpec:
    """One ``[[controller]]`` entry, checked and with its object imported."""

    object: str
    params: dict[str, Any] = field(default_factory=dict)
    atoms: list[str] | None = None
    every: int = 1
    name: str = ""
    senses: dict[str, list] | None = None
    # False when read from a scene whose trust did not cover the object (``previs check``'s
    # audit): it was not imported, and making it raises previs.trust.TrustError.
    trusted: bool = field(default=True, repr=False, compare=False)

    def target(self) -> Any:
        """The object, imported; the trust decision was taken when the scene was read."""
        if not self.trusted:
            raise _trust.TrustError(_trust.Trust.of(None).message(self.object))
        return _import(self.object)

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


def _import(ref: str) -> Any:
    """The object ``ref`` names. Only for a reference the trust rule allowed (previs.trust): by
    :func:`load_table` as the scene was read, or made in the user's own code."""
    mod, obj = _parse(ref)
    try:
        m = importlib.import_module(mod)
    except ImportError as e:
        raise ModelError(f"cannot import module {mod!r}: {e}") from None
    out: Any = m
    for part in obj.split("."):
        if not hasattr(out, part):
            raise ModelError(f"module {mod!r} has no {obj!r}")
        out = getattr(out, part)
    return out


def load_table(value: Any, problem) -> list[ControllerSpec]:
    """``[[controller]]`` -> specs; every problem is reported at its key (``problem(path, msg)``)."""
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
                _import(obj)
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
            out.append(ControllerSpec(obj, dict(params), atoms, every, name, senses, trusted=trusted))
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
