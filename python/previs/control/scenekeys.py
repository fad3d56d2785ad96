"""The ``[[motor]]`` and ``[[joint]]`` tables of scene files (docs/scene-format.md).

::

    [[motor]]
    name = "press"                       # in errors and logs (default: motor N)
    atoms = "finger"                     # a component, or ["finger", [0, 1, 2]]: some of its atoms
    law = "pd"                           # "pd" (Motor) or "path" (a Driver: keyframes followed)
    position = { rounds = [0, 400], values = [[0, 0, 0], [0, -3, 0]], interp = "smooth" }
    max_force = 0.05                     # or "2 N" with [units]
    against = "palm"                     # who takes the reaction (optional)

    [[joint]]
    name = "wrist"
    type = "hinge"                       # or "slider"
    parent = "arm"
    child = "palm"
    axle = [3, 7]                        # two atoms of the parent (rail = [i, j] for a slider)
    angle = { rounds = [0, 800], values = [0, "90 deg"] }
    max_torque = 1.0
    angles = ["-100 deg", "100 deg"]     # stops (travel = [lo, hi] for a slider)

A motor's ``position`` and ``velocity`` are (3,) or keyframes (``{rounds, values, interp}``);
``turn = {axis, degrees}`` (or ``{axis, rounds, values}``) is a target orientation. A joint's
``angle``/``rate`` (hinge) or ``position``/``speed`` (slider) are numbers or keyframes.
:func:`read` checks them (file, line and key for every problem, atoms against the components'
sizes), :func:`dump` writes them back, :func:`attach` puts joints (first) and motors on a
simulation; ``Scene.simulation()`` and ``previs run`` call it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import ModelError
from .drivers import Driver, Keyframes
from .joints import Hinge, Slider
from .motors import Motor, check_limit

__all__ = ["read", "dump", "attach", "tables", "Tables", "TABLES", "MOTOR_KEYS", "JOINT_KEYS"]

TABLES = ("motor", "joint")
MOTOR_KEYS = (
    "name",
    "atoms",
    "law",
    "position",
    "velocity",
    "turn",
    "max_force",
    "max_torque",
    "response",
    "against",
    "every",
    "relative",
)
JOINT_KEYS = (
    "name",
    "type",
    "parent",
    "child",
    "axle",
    "rail",
    "angle",
    "rate",
    "max_torque",
    "angles",
    "grip",
    "position",
    "speed",
    "max_force",
    "travel",
    "response",
    "stop",
    "every",
)
HINGE_ONLY = ("axle", "angle", "rate", "max_torque", "angles", "grip")
SLIDER_ONLY = ("rail", "position", "speed", "max_force", "travel")
INTERP = ("linear", "smooth", "cubic")


class _Bad(Exception):
    def __init__(self, key: Any, msg: str) -> None:
        super().__init__(msg)
        self.key = key


def _num(x: Any, key: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x):
        raise _Bad(key, f"{key} must be a number, got {x!r}")
    return float(x)


def _vec(x: Any, key: str) -> list[float]:
    if not isinstance(x, list) or len(x) != 3:
        raise _Bad(key, f"{key} must be [x, y, z], got {x!r}")
    return [_num(v, key) for v in x]


def _keyframes(x: Any, key: str, width: int) -> dict:
    """``{rounds, values, interp}`` checked (values (T,) numbers or (T, 3))."""
    bad = set(x) - {"rounds", "values", "interp", "axis"}
    if bad:
        raise _Bad(key, f"unknown key {sorted(bad)[0]!r} in {key} keyframes (keys: rounds, values, interp)")
    if "rounds" not in x or "values" not in x:
        raise _Bad(key, f"{key} keyframes need rounds = [...] and values = [...]")
    rounds, values = x["rounds"], x["values"]
    if (
        not isinstance(rounds, list)
        or not rounds
        or not all(isinstance(r, int) and not isinstance(r, bool) for r in rounds)
    ):
        raise _Bad(key, f"{key}.rounds must be a list of whole rounds, got {rounds!r}")
    if any(b <= a for a, b in zip(rounds, rounds[1:])):
        raise _Bad(key, f"{key}.rounds must increase, got {rounds!r}")
    if not isinstance(values, list) or len(values) != len(rounds):
        raise _Bad(key, f"{key}.values must have one value per round ({len(rounds)}), got {values!r}")
    vals = [_vec(v, key) if width == 3 else _num(v, key) for v in values]
    interp = x.get("interp", "smooth")
    if interp not in INTERP:
        raise _Bad(key, f"{key}.interp must be one of {', '.join(INTERP)}, got {interp!r}")
    return {"rounds": rounds, "values": vals, "interp": interp}


def _target(x: Any, key: str, width: int) -> Any:
    if isinstance(x, dict):
        return _keyframes(x, key, width)
    return _vec(x, key) if width == 3 else _num(x, key)


def _limit(t: dict, key: str) -> float | None:
    if key not in t:
        return None
    try:
        return check_limit(key, t[key])
    except ModelError as e:
        raise _Bad(key, str(e)) from None


def _rounds_num(x: Any, key: str) -> float:
    v = _num(x, key)
    if v <= 0:
        raise _Bad(key, f"{key} must be a number of rounds > 0, got {x!r}")
    return v


def _every(t: dict) -> int:
    e = t.get("every", 1)
    if not isinstance(e, int) or isinstance(e, bool) or e < 1:
        raise _Bad("every", f"every must be an integer >= 1, got {e!r}")
    return e


def _atoms(x: Any, comps: dict[str, int], key: str) -> Any:
    if isinstance(x, str):
        if x not in comps:
            raise _Bad(
                key, f"{key} names component {x!r}, which does not exist (components: {', '.join(comps)})"
            )
        return x
    if isinstance(x, list) and len(x) == 2 and isinstance(x[0], str) and isinstance(x[1], list):
        name, local = x
        _atoms(name, comps, key)
        for i in local:
            if not isinstance(i, int) or isinstance(i, bool) or not -comps[name] <= i < comps[name]:
                raise _Bad(
                    key,
                    f"{key}: {name!r} has {comps[name]} atoms (0..{comps[name] - 1}); there is no atom {i!r}",
                )
        return [name, list(local)]
    raise _Bad(key, f'{key} must be a component name or ["component", [atom, ...]], got {x!r}')


def _motor(t: dict, comps: dict[str, int]) -> dict:
    spec: dict[str, Any] = {"name": t.get("name", "")}
    if not isinstance(spec["name"], str):
        raise _Bad("name", "name must be a string")
    if "atoms" not in t:
        raise _Bad(None, "[[motor]] needs atoms = a component name")
    spec["atoms"] = _atoms(t["atoms"], comps, "atoms")
    law = t.get("law", "pd")
    if law not in ("pd", "path"):
        raise _Bad("law", f"law must be 'pd' (a PD motor) or 'path' (keyframes followed), got {law!r}")
    spec["law"] = law
    for k in ("position", "velocity"):
        if k in t:
            spec[k] = _target(t[k], k, 3)
    if "turn" in t:
        turn = t["turn"]
        if not isinstance(turn, dict) or "axis" not in turn:
            raise _Bad(
                "turn", "turn must be a table {axis = [x, y, z], degrees = d} or {axis, rounds, values}"
            )
        axis = _vec(turn["axis"], "turn")
        if not np.linalg.norm(axis) > 0:
            raise _Bad("turn", "turn.axis must not be zero")
        if "degrees" in turn:
            spec["turn"] = {"axis": axis, "degrees": _num(turn["degrees"], "turn")}
        else:
            spec["turn"] = {"axis": axis, **_keyframes(turn, "turn", 1)}
    if not any(k in spec for k in ("position", "velocity", "turn")):
        raise _Bad(None, "[[motor]] needs a target: position, velocity or turn")
    if law == "path" and "position" not in spec:
        raise _Bad("law", "law = 'path' follows position keyframes; give position")
    spec["max_force"], spec["max_torque"] = _limit(t, "max_force"), _limit(t, "max_torque")
    if "response" in t:
        spec["response"] = _rounds_num(t["response"], "response")
    if "against" in t:
        spec["against"] = _atoms(t["against"], comps, "against")
    spec["every"] = _every(t)
    rel = t.get("relative", True)
    if not isinstance(rel, bool):
        raise _Bad("relative", f"relative must be true or false, got {rel!r}")
    spec["relative"] = rel
    return {k: v for k, v in spec.items() if v is not None}


def _joint(t: dict, comps: dict[str, int]) -> dict:
    kind = t.get("type")
    if kind not in ("hinge", "slider"):
        raise _Bad("type", f"type must be 'hinge' or 'slider', got {kind!r}")
    spec: dict[str, Any] = {"type": kind, "name": t.get("name", "")}
    if not isinstance(spec["name"], str):
        raise _Bad("name", "name must be a string")
    for k in ("parent", "child"):
        if k not in t:
            raise _Bad(None, f"[[joint]] needs {k} = a component name")
        if not isinstance(t[k], str):
            raise _Bad(k, f"{k} must be a component name, got {t[k]!r}")
        spec[k] = _atoms(t[k], comps, k)
    if spec["parent"] == spec["child"]:
        raise _Bad("child", f"a joint joins two components; {spec['child']!r} cannot be joined to itself")
    other = SLIDER_ONLY if kind == "hinge" else HINGE_ONLY
    for k in other:
        if k in t:
            raise _Bad(k, f"{k} is a key of the {'slider' if kind == 'hinge' else 'hinge'}, not of a {kind}")
    ends = "axle" if kind == "hinge" else "rail"
    if ends not in t:
        raise _Bad(None, f"a {kind} needs {ends} = [i, j], two atoms of {spec['parent']!r}")
    e = t[ends]
    n = comps[spec["parent"]]
    if not (
        isinstance(e, list) and len(e) == 2 and all(isinstance(i, int) and not isinstance(i, bool) for i in e)
    ):
        raise _Bad(ends, f"{ends} must be [i, j], two atoms of {spec['parent']!r}, got {e!r}")
    for i in e:
        if not -n <= i < n:
            raise _Bad(ends, f"{ends}: {spec['parent']!r} has {n} atoms (0..{n - 1}); there is no atom {i}")
    if e[0] % n == e[1] % n:
        raise _Bad(ends, f"{ends} needs two different atoms, got {e!r}")
    spec[ends] = e
    pos, rate, lim, stops = (
        ("angle", "rate", "max_torque", "angles")
        if kind == "hinge"
        else ("position", "speed", "max_force", "travel")
    )
    for k in (pos, rate):
        if k in t:
            spec[k] = _target(t[k], k, 1)
    spec[lim] = _limit(t, lim)
    if stops in t:
        s = t[stops]
        if not (isinstance(s, list) and len(s) == 2):
            raise _Bad(stops, f"{stops} must be [low, high], got {s!r}")
        lo, hi = _num(s[0], stops), _num(s[1], stops)
        if not lo < hi:
            raise _Bad(stops, f"{stops} must be [low, high] with low < high, got {s!r}")
        spec[stops] = [lo, hi]
    for k in ("response", "stop"):
        if k in t:
            spec[k] = _rounds_num(t[k], k)
    if "grip" in t:
        g = t["grip"]
        if not isinstance(g, int) or isinstance(g, bool) or g < 3:
            raise _Bad("grip", f"grip must be an integer >= 3 (child atoms bonded to the axle), got {g!r}")
        spec["grip"] = g
    spec["every"] = _every(t)
    return {k: v for k, v in spec.items() if v is not None}


def read(data: dict, scene: Any, problem: Callable[[tuple, str], None]) -> None:
    """Check the ``[[motor]]`` and ``[[joint]]`` tables of ``data`` against ``scene``'s components
    and put them in ``scene.extras``; every problem goes to ``problem(path, message)``."""
    comps = {name: c.n for name, c in scene.components.items()}
    for table, (keys, check) in {"motor": (MOTOR_KEYS, _motor), "joint": (JOINT_KEYS, _joint)}.items():
        if table not in data:
            continue
        rows = data[table]
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            problem((table,), f"{table} must be an array of tables ([[{table}]])")
            continue
        specs = []
        for i, t in enumerate(rows):
            unknown = [k for k in t if k not in keys]
            for k in unknown:
                problem((table, i, k), f"unknown key {k!r} in [[{table}]] (keys: {', '.join(keys)})")
            if unknown:
                continue
            try:
                specs.append(check(t, comps))
            except _Bad as e:
                problem((table, i) if e.key is None else (table, i, e.key), str(e))
        if specs and len(specs) == len(rows):
            scene.extras[table] = specs
            tables(scene)


def dump(scene: Any) -> dict[str, list[dict]]:
    """The tables to write back: ``{"motor": [...], "joint": [...]}`` (those the scene has)."""
    return {t: [dict(s) for s in scene.extras[t]] for t in TABLES if scene.extras.get(t)}


def _path(x: Any, width: int) -> Any:
    if isinstance(x, dict) and "rounds" in x:
        values = np.asarray(x["values"], float)
        if width == 1:  # a number a keyframe: interpolate it as the first of three
            values = np.repeat(values[:, None], 3, axis=1)
        k = Keyframes(x["rounds"], values, x.get("interp", "smooth"))
        return k if width == 3 else (lambda n, k=k: float(k(n)[0]))
    return np.asarray(x, float) if width == 3 else float(x)


def _atoms_of(x: Any) -> Any:
    return (x[0], x[1]) if isinstance(x, list) else x


def _turn(spec: dict) -> Any:
    from ..scene import _rotation

    axis = spec["axis"]
    if "degrees" in spec:
        return _rotation(axis, spec["degrees"])
    k = Keyframes(
        spec["rounds"], np.asarray(spec["values"], float)[:, None].repeat(3, axis=1), spec["interp"]
    )
    return lambda n: _rotation(axis, float(k(n)[0]))


def make_motor(spec: dict) -> Any:
    """The controller object of one ``[[motor]]`` spec (a :class:`Motor` or a bounded Driver)."""
    if spec["law"] == "path":
        return Driver(
            _path(spec["position"], 3), relative=spec.get("relative", True), max_force=spec.get("max_force")
        )
    return Motor(
        position=_path(spec["position"], 3) if "position" in spec else None,
        velocity=_path(spec["velocity"], 3) if "velocity" in spec else None,
        orientation=_turn(spec["turn"]) if "turn" in spec else None,
        max_force=spec.get("max_force"),
        max_torque=spec.get("max_torque"),
        response=spec.get("response", 50.0),
        relative=spec.get("relative", True),
        against=_atoms_of(spec["against"]) if "against" in spec else None,
    )


def make_joint(spec: dict) -> Hinge | Slider:
    """The joint object of one ``[[joint]]`` spec."""
    kw = {k: spec[k] for k in ("response", "stop", "every") if k in spec}
    kw["name"] = spec.get("name", "")
    if spec["type"] == "hinge":
        return Hinge(
            spec["parent"],
            spec["child"],
            spec["axle"],
            angle=_path(spec["angle"], 1) if "angle" in spec else None,
            rate=_path(spec["rate"], 1) if "rate" in spec else None,
            max_torque=spec.get("max_torque"),
            angles=spec.get("angles"),
            grip=spec.get("grip", 4),
            **kw,
        )
    return Slider(
        spec["parent"],
        spec["child"],
        spec["rail"],
        position=_path(spec["position"], 1) if "position" in spec else None,
        speed=_path(spec["speed"], 1) if "speed" in spec else None,
        max_force=spec.get("max_force"),
        travel=spec.get("travel"),
        **kw,
    )


class Tables:
    """A scene's ``[[joint]]`` and ``[[motor]]`` tables (in ``scene.extras``) as one of its
    ``attachments``: attached, they become joints and motors (:func:`attach`)."""

    def __init__(self, scene: Any) -> None:
        self.scene = scene

    def attach(self, sim: Any) -> None:
        attach(sim, self.scene.extras)

    def __deepcopy__(self, memo: dict) -> Tables:  # a copied scene's own tables
        return Tables(memo.get(id(self.scene), self.scene))


def tables(scene: Any) -> None:
    """Make ``scene`` attach its ``[[joint]]`` and ``[[motor]]`` tables (once)."""
    if not any(isinstance(a, Tables) for a in scene.attachments):
        scene.attachments.append(Tables(scene))


def attach(sim: Any, extras: dict) -> dict[str, list]:
    """Attach a scene's joints, then its motors, to ``sim``; returns ``{"joint": [...], "motor":
    [...]}`` (the joint objects and the motors' controllers)."""
    out: dict[str, list] = {"joint": [], "motor": []}
    for spec in extras.get("joint") or []:
        j = make_joint(spec)
        j.attach(sim)
        out["joint"].append(j)
    for i, spec in enumerate(extras.get("motor") or []):
        name = spec.get("name") or f"motor {i}"
        c = sim.add_controller(make_motor(spec), _atoms_of(spec["atoms"]), every=spec["every"], name=name)
        m = c.target
        sim.logs[f"motor/{name}/force"] = (lambda m=m: m.force, "force")
        if isinstance(m, Motor) and m.orientation is not None:
            sim.logs[f"motor/{name}/torque"] = (lambda m=m: m.torque, "torque")
        out["motor"].append(c)
    return out
