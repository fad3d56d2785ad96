"""The keys of the scene file format (docs/scene-format.md): each table's keys with their checks
(:class:`Key`: the check, whether it is required, its doc), and the checks themselves, each raising
``_Bad`` with the sentence a problem report shows. :mod:`previs.scenefile` reads files with them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

# ------------------------------------------------------------------------------------------
# The schema: every key, what it must be, whether it is required.
# ------------------------------------------------------------------------------------------


class _Bad(Exception):
    """A value of the wrong type or range; the message says what it must be."""


def _is_num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def t_str(x: Any) -> str:
    if not isinstance(x, str):
        raise _Bad(f"must be a string, got {_show(x)}")
    return x


def t_bool(x: Any) -> bool:
    if not isinstance(x, bool):
        raise _Bad(f"must be true or false, got {_show(x)}")
    return x


def t_num(x: Any) -> float:
    if not _is_num(x):
        raise _Bad(f"must be a number, got {_show(x)}")
    if not math.isfinite(x):
        raise _Bad(f"must be finite, got {x}")
    return float(x)


def t_pos(x: Any) -> float:
    v = t_num(x)
    if v <= 0:
        raise _Bad(f"must be > 0, got {x}")
    return v


def t_int(least: int) -> Callable[[Any], int]:
    def check(x: Any) -> int:
        if isinstance(x, bool) or not isinstance(x, int):
            raise _Bad(f"must be an integer, got {_show(x)}")
        if x < least:
            raise _Bad(f"must be >= {least}, got {x}")
        return x

    return check


def t_vec(n: int) -> Callable[[Any], list[float]]:
    def check(x: Any) -> list[float]:
        if not isinstance(x, list) or len(x) != n or not all(_is_num(v) for v in x):
            raise _Bad(f"must be a list of {n} numbers, got {_show(x)}")
        return [float(v) for v in x]

    return check


def t_vecs(x: Any) -> list[list[float]]:
    if (
        not isinstance(x, list)
        or not x
        or not all(isinstance(r, list) and len(r) == 3 and all(_is_num(v) for v in r) for r in x)
    ):
        raise _Bad(f"must be a non-empty list of [x, y, z], got {_show(x)}")
    return x


def t_num_or_vec(n: int) -> Callable[[Any], Any]:
    def check(x: Any) -> Any:
        if _is_num(x):
            return t_num(x)
        try:
            return t_vec(n)(x)
        except _Bad:
            raise _Bad(f"must be a number or a list of {n} numbers, got {_show(x)}") from None

    return check


def t_int_or_ints(n: int) -> Callable[[Any], Any]:
    def check(x: Any) -> Any:
        if isinstance(x, int) and not isinstance(x, bool):
            return t_int(1)(x)
        if (
            isinstance(x, list)
            and len(x) == n
            and all(isinstance(v, int) and not isinstance(v, bool) for v in x)
        ):
            return [t_int(1)(v) for v in x]
        raise _Bad(f"must be an integer or a list of {n} integers, got {_show(x)}")

    return check


def t_pairs(x: Any) -> list[list[int]]:
    ok = isinstance(x, list) and all(
        isinstance(p, list)
        and len(p) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in p)
        for p in x
    )
    if not ok:
        raise _Bad(f"must be a list of [i, k] pairs of atom indices >= 0, got {_show(x)}")
    return x


def t_desired(x: Any) -> Any:
    if _is_num(x):
        v = t_num(x)
        if v < 0:
            raise _Bad(f"must be >= 0, got {x}")
        return v
    if isinstance(x, list) and all(_is_num(v) and v >= 0 for v in x):
        return [float(v) for v in x]
    raise _Bad(f"must be a number >= 0 or a list of them (one per pair), got {_show(x)}")


def t_velocity(x: Any) -> Any:
    if isinstance(x, list) and x and isinstance(x[0], list):
        return t_vecs(x)
    try:
        return t_vec(3)(x)
    except _Bad:
        raise _Bad(f"must be [vx, vy, vz] or one [vx, vy, vz] per atom, got {_show(x)}") from None


def t_damping(x: Any) -> Any:
    if isinstance(x, list):
        if not all(_is_num(v) and 0 <= v <= 1 for v in x):
            raise _Bad("must be a number in [0, 1] or a list of them (one per atom)")
        return [float(v) for v in x]
    v = t_num(x)
    if not 0 <= v <= 1:
        raise _Bad(f"must be in [0, 1], got {x}")
    return v


def t_held(x: Any) -> Any:
    if isinstance(x, bool):
        return x
    if isinstance(x, list) and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in x):
        return x
    raise _Bad(f"must be true, false or a list of atom indices, got {_show(x)}")


def t_names_list(x: Any) -> list[str]:
    if not (isinstance(x, list) and x and all(isinstance(v, str) for v in x)):
        raise _Bad(f"must be a list of names, got {_show(x)}")
    return list(x)


def t_names(x: Any) -> list[str]:
    if not isinstance(x, list) or len(x) != 2 or not all(isinstance(v, str) for v in x):
        raise _Bad(f'must be a pair of component names, like ["a", "b"], got {_show(x)}')
    return x


def _collide_options(opts: dict) -> float | None:
    """The friction of a collide entry's options table (``{friction = 0.6}``), or None."""
    for k in opts:
        if k != "friction":
            raise _Bad(f"has an unknown option {k!r} (known: friction)")
    if "friction" not in opts:
        return None
    mu = opts["friction"]
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not math.isfinite(mu) or mu < 0:
        raise _Bad(f"key friction must be a finite number >= 0, got {_show(mu)}")
    return float(mu)


def _show(x: Any) -> str:
    kind = {
        bool: "a boolean",
        str: "a string",
        int: "an integer",
        float: "a number",
        list: "a list",
        dict: "a table",
    }
    s = repr(x) if not isinstance(x, (list, dict)) else json.dumps(x, default=str)
    if len(s) > 40:
        s = s[:37] + "..."
    return f"{kind.get(type(x), type(x).__name__)} ({s})" if type(x) in kind else s


@dataclass(frozen=True)
class Key:
    check: Callable[[Any], Any]
    required: bool = False
    doc: str = ""


TOP_KEYS: dict[str, Key] = {
    "name": Key(t_str, doc="a short name for the scene"),
    "description": Key(t_str, doc="what the scene shows"),
    "tau": Key(t_pos, True, doc="the time step, > 0"),
    "rounds": Key(t_int(0), doc="rounds that `previs run` computes (default 1000)"),
    "check_stability": Key(t_bool, doc="refuse a tau too large for the bonds (default true)"),
    "record": Key(lambda x: x, doc="table: trajectory settings"),
    "component": Key(
        lambda x: x, doc="array of tables: the components (needed unless a [[robot]] makes them)"
    ),
    "collide": Key(
        lambda x: x, doc="list of component-name pairs that may collide, each optionally with {friction = mu}"
    ),
    "glue": Key(lambda x: x, doc="array of tables: bonds between components"),
    "robot": Key(lambda x: x, doc="array of tables: robots from URDF files (docs/geometry.md)"),
    "nozzle": Key(lambda x: x, doc="array of tables: atoms released over time (docs/fluids.md)"),
    "units": Key(lambda x: x, doc="table: what an atom radius, a round and an atom's mass stand for"),
    "motor": Key(lambda x: x, doc="array of tables: bounded motors (previs.control.scenekeys)"),
    "joint": Key(lambda x: x, doc="array of tables: hinges and sliders (previs.control.scenekeys)"),
}
NOZZLE_KEYS: dict[str, Key] = {
    "name": Key(t_str, True, doc="the component of the released atoms (its pegs: NAME-pegs)"),
    "count": Key(t_int(1), True, doc="how many atoms it releases in all"),
    "at": Key(t_vec(3), True, doc="the exit's centre"),
    "direction": Key(t_vec(3), doc="where the jet goes (default [0, 0, -1])"),
    "radius": Key(t_pos, doc="the exit's radius (default 3)"),
    "speed": Key(t_pos, doc="the jet's speed, radii per unit time (default 1)"),
    "rate": Key(t_pos, doc="atoms a round (default 1)"),
    "start": Key(t_int(0), doc="the first round that releases (default 0)"),
    "gravity": Key(t_vec(3)),
    "damping": Key(t_damping),
}
ROBOT_KEYS: dict[str, Key] = {
    "urdf": Key(t_str, True, doc="the URDF file, relative to the scene file's folder, or pkg://DIST/path"),
    "prefix": Key(t_str, doc="put before each link's name to name its component (default none)"),
    "scale": Key(t_pos, doc="atom radii per metre of the URDF (default 500: a radius is 2 mm)"),
    "spacing": Key(t_pos, doc="lattice spacing of the links' atoms, in radii (default 1)"),
    "at": Key(t_vec(3), doc="where the root link's origin goes"),
    "rotate": Key(lambda x: x, doc="table {axis, degrees}: turns the robot about its root"),
    "root": Key(t_str, doc="folder that package:// mesh names are looked up in"),
    "held": Key(lambda x: x, doc="true: hold every link; or a list of link names (a mounted base)"),
    "links": Key(t_names_list, doc="make atoms of these links only (an end effector of an arm)"),
    "joints": Key(lambda x: x, doc="table: the configuration to build in, joint name = position"),
    "max_force": Key(t_pos, doc="at most this force on any slider's motor (atom units)"),
    "max_torque": Key(t_pos, doc="at most this torque on any hinge's motor (atom units)"),
}
RECORD_KEYS: dict[str, Key] = {"every": Key(t_int(1), doc="rounds between frames (default 10)")}
COMMON_KEYS: dict[str, Key] = {
    "name": Key(t_str, True),
    "shape": Key(t_str, True),
    "bonds": Key(lambda x: x),
    "velocity": Key(t_velocity),
    "damping": Key(t_damping),
    "gravity": Key(t_vec(3)),
    "held": Key(t_held),
    "self_collide": Key(t_int(1)),
    "rotate": Key(lambda x: x),
    "offset": Key(t_vec(3)),
}


def t_fill(x: Any) -> str:
    if x not in ("solid", "shell"):
        raise _Bad(f'must be "solid" or "shell", got {_show(x)}')
    return str(x)


_FILL_KEYS: dict[str, Key] = {
    "fill": Key(t_fill, doc='"solid" (default) or "shell"'),
    "spacing": Key(t_pos, doc="lattice spacing in radii (default 1)"),
    "center": Key(t_vec(3)),
}


def t_grain(x: Any) -> str:
    if x not in ("single", "pair", "triple"):
        raise _Bad(f'must be "single", "pair" or "triple", got {_show(x)}')
    return str(x)


def t_region(x: Any) -> str:
    if x not in ("box", "cylinder", "sphere", "mesh"):
        raise _Bad(f'must be "box", "cylinder", "sphere" or "mesh", got {_show(x)}')
    return str(x)


_REGION_KEYS: dict[str, Key] = {
    "region": Key(t_region, doc='"box" (default), "cylinder", "sphere" or "mesh": what the atoms fill'),
    "size": Key(t_num_or_vec(3), doc="a box region's edge lengths"),
    "radius": Key(t_pos, doc="a cylinder or sphere region's radius"),
    "length": Key(t_pos, doc="a cylinder region's length (along z)"),
    "file": Key(t_str, doc="a mesh region's file, relative to the scene file"),
    "scale": Key(t_num_or_vec(3), doc="a mesh region's radii per mesh unit"),
    "center": Key(t_vec(3)),
    "count": Key(t_int(1), doc="how many atoms (grains), or give denseness"),
    "denseness": Key(t_pos, doc="atoms (grains) per radius^3, at most 1/8 for a fluid"),
    "seed": Key(t_int(0), doc="random orientations and shifts (default 0)"),
}
_SURFACE_KEYS: dict[str, Key] = {
    "center": Key(t_vec(3), doc="the centre of its floor (of a funnel: of its outlet)"),
    "spacing": Key(t_pos, doc="atoms of its surface this far apart (default 1)"),
}
SHAPE_KEYS: dict[str, dict[str, Key]] = {
    "string": {"n": Key(t_int(1), True), "start": Key(t_vec(3)), "step": Key(t_vec(3))},
    "plane": {
        "n": Key(t_int_or_ints(2), True),
        "spacing": Key(t_num_or_vec(2)),
        "center": Key(t_vec(3)),
        "u": Key(t_vec(3)),
        "v": Key(t_vec(3)),
        "up": Key(t_vec(3)),
        "tilt": Key(t_num),
        "rise": Key(t_num),
    },
    "ring": {
        "n": Key(t_int(1), True),
        "radius": Key(t_pos, True),
        "center": Key(t_vec(3)),
        "u": Key(t_vec(3)),
        "v": Key(t_vec(3)),
        "phase": Key(t_num),
    },
    "ball": {"at": Key(t_vec(3), True)},
    "block": {"n": Key(t_int_or_ints(3), True), "spacing": Key(t_num_or_vec(3)), "center": Key(t_vec(3))},
    "points": {"positions": Key(t_vecs, True)},
    # geometry: see docs/geometry.md
    "mesh": {
        "file": Key(t_str, True, doc="STL, OBJ, PLY, glTF/GLB, ...: relative to the scene file's folder"),
        "scale": Key(t_num_or_vec(3), doc="atom radii per mesh unit (default 1)"),
        "fill": Key(t_fill, doc='"solid" (default) or "shell"'),
        "spacing": Key(t_pos, doc="lattice spacing in radii (default 1)"),
        "center": Key(t_vec(3), doc="where the mesh's bounding-box centre goes (default: as in the file)"),
    },
    "box": {"size": Key(t_num_or_vec(3), True), **_FILL_KEYS},
    "sphere": {"radius": Key(t_pos, True), **_FILL_KEYS},
    "cylinder": {"radius": Key(t_pos, True), "length": Key(t_pos, True), **_FILL_KEYS},
    "capsule": {"radius": Key(t_pos, True), "length": Key(t_pos, True), **_FILL_KEYS},
    "atoms": {"file": Key(t_str, True, doc="a part file of `previs atomize`, relative to the scene file")},
    # fluids (docs/fluids.md)
    "fluid": {**_REGION_KEYS, "jitter": Key(t_num, doc="random shift of each atom, radii (default 0.1)")},
    "grains": {
        **_REGION_KEYS,
        "grain": Key(t_grain, doc='"single" (default), "pair" or "triple"'),
        "jitter": Key(t_num, doc="random shift of each grain, radii (default 0)"),
    },
    "open_box": {"size": Key(t_vec(3), True, doc="inner x, y and wall height"), **_SURFACE_KEYS},
    "cup": {"radius": Key(t_pos, True), "height": Key(t_pos, True), **_SURFACE_KEYS},
    "funnel": {
        "radius": Key(t_pos, True),
        "outlet": Key(t_pos, True),
        "height": Key(t_pos, True),
        **_SURFACE_KEYS,
    },
}
COMPONENT_KEYS = {**COMMON_KEYS, **{k: v for keys in SHAPE_KEYS.values() for k, v in keys.items()}}
BOND_KEYS: dict[str, dict[str, Key]] = {
    "none": {},
    "all": {},
    "chain": {"k": Key(t_int(1)), "cyclic": Key(t_bool)},
    "within": {"distance": Key(t_pos)},
    "pairs": {"pairs": Key(t_pairs, True)},
    "stored": {},
    "clusters": {"k": Key(t_int(1), True)},  # grains: every pair within each run of k atoms
}
ROTATE_KEYS = {"axis": Key(t_vec(3), True), "degrees": Key(t_num, True)}
GLUE_KEYS = {
    "between": Key(t_names, True),
    "pairs": Key(t_pairs),
    "within": Key(t_pos),
    "desired": Key(t_desired),
}
