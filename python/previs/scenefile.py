"""Scene files: a TOML format that says everything the builders of :mod:`previs.scene` can.

``load(path) -> Scene``, ``loads(text) -> Scene``, ``save(scene, path)``, ``dumps(scene) -> str``.
The format is described, key by key with examples, in ``docs/scene-format.md``.

Loading checks the whole file and reports every problem at once, each with the file, line and key:
unknown keys (with the nearest valid key suggested), wrong types, missing values, rules naming
components that do not exist, and the engine's own model errors (with atoms named by component).
They come together in one :class:`previs.SceneFileError` (``.problems``).

Tables owned by other parts of previs are read and written by them: ``[[controller]]`` by
:mod:`previs.control.scenetable` (into ``scene.extras["controller"]``).

A scene saved with :func:`save` loads back to an identical model.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from . import scene as S
from . import trust as _trust
from . import units as U
from .control import scenetable
from .errors import ModelError, SceneError, SceneFileError

__all__ = ["load", "loads", "save", "dumps", "TOP_KEYS", "COMPONENT_KEYS"]

from .filekeys import (  # noqa: F401  (the format's keys: scenefile.TOP_KEYS, ... for its users)
    _FILL_KEYS,
    _REGION_KEYS,
    _SURFACE_KEYS,
    BOND_KEYS,
    COMMON_KEYS,
    COMPONENT_KEYS,
    GLUE_KEYS,
    NOZZLE_KEYS,
    RECORD_KEYS,
    ROBOT_KEYS,
    ROTATE_KEYS,
    SHAPE_KEYS,
    TOP_KEYS,
    Key,
    _Bad,
    _collide_options,
    _is_num,
    _show,
    t_bool,
    t_damping,
    t_desired,
    t_fill,
    t_grain,
    t_held,
    t_int,
    t_int_or_ints,
    t_names,
    t_names_list,
    t_num,
    t_num_or_vec,
    t_pairs,
    t_pos,
    t_region,
    t_str,
    t_vec,
    t_vecs,
    t_velocity,
)

# Tables that other modules own: name -> (load(value, problem) -> object, dump(object) -> value).
# ``load`` gets the table's parsed value, ``problem(path, message)`` to report a problem at a key
# path inside it (a tuple such as ``(0, "object")``) and the scene file's folder (None for text);
# what it returns goes to ``scene.extras[name]``. ``dump`` turns it back into TOML data.
_TABLES: dict[str, tuple[Callable[..., Any], Callable[[Any], Any]]] = {
    "controller": (scenetable.load_table, scenetable.dump_table),
}


# ------------------------------------------------------------------------------------------
# Where keys are: tomllib gives no line numbers, so scan the text.
# ------------------------------------------------------------------------------------------

_BARE = r"[A-Za-z0-9_\-]+|\"(?:[^\"\\]|\\.)*\"|'[^']*'"
_KEY = re.compile(rf"^\s*((?:{_BARE})(?:\s*\.\s*(?:{_BARE}))*)\s*=")
_HEADER = re.compile(rf"^\s*(\[\[?)\s*((?:{_BARE})(?:\s*\.\s*(?:{_BARE}))*)\s*\]\]?")


def _parts(dotted: str) -> tuple[str, ...]:
    out = []
    for m in re.finditer(_BARE, dotted):
        s = m.group(0)
        out.append(json.loads(s) if s.startswith('"') else s.strip("'"))
    return tuple(out)


def locate(text: str) -> dict[tuple, int]:
    """Line (1-based) of every table header and key: ``("tau",)``, ``("component", 2)``,
    ``("component", 2, "bonds")``. Keys inside inline tables or on continuation lines are not
    listed (a lookup falls back to the longest listed prefix)."""
    lines: dict[tuple, int] = {}
    count: dict[tuple, int] = {}
    table: tuple = ()
    depth = 0
    ml: str | None = None  # the closing quotes of an open multi-line string
    for no, line in enumerate(text.splitlines(), 1):
        rest = line
        if ml is None and depth == 0:
            h = _HEADER.match(line)
            k = _KEY.match(line)
            if h and not k:
                path = _parts(h.group(2))
                if h.group(1) == "[[":
                    i = count.get(path, 0)
                    count[path] = i + 1
                    table = (*path, i)
                else:
                    table = path
                lines.setdefault(table, no)
                continue
            if k:
                lines.setdefault((*table, *_parts(k.group(1))), no)
                rest = line[k.end() :]
        depth, ml = _scan(rest, depth, ml)
    return lines


def _scan(s: str, depth: int, ml: str | None) -> tuple[int, str | None]:
    """Bracket depth and open multi-line string after scanning ``s``."""
    i = 0
    while i < len(s):
        if ml is not None:
            j = s.find(ml, i)
            if j < 0:
                return depth, ml
            i, ml = j + 3, None
            continue
        c = s[i]
        if c == "#":
            break
        if s.startswith('"""', i) or s.startswith("'''", i):
            ml = s[i : i + 3]
            i += 3
        elif c == '"':
            i += 1
            while i < len(s) and s[i] != '"':
                i += 2 if s[i] == "\\" else 1
            i += 1
        elif c == "'":
            j = s.find("'", i + 1)
            i = len(s) if j < 0 else j + 1
        else:
            if c in "[{":
                depth += 1
            elif c in "]}":
                depth = max(0, depth - 1)
            i += 1
    return depth, ml


# ------------------------------------------------------------------------------------------
# Loading
# ------------------------------------------------------------------------------------------


class _Reader:
    def __init__(self, text: str, file: str) -> None:
        self.file = file
        self.lines = locate(text)
        self.problems: list[tuple[str, int | None, str, str]] = []
        self.labels: dict[str, Callable[[int], str]] = {}
        self.folder: str | Path | None = None

    def line(self, path: tuple) -> int | None:
        for n in range(len(path), 0, -1):
            if path[:n] in self.lines:
                return self.lines[path[:n]]
        return None

    def problem(self, path: tuple, message: str) -> None:
        key = _dotted(path)
        if len(path) > 1 and isinstance(path[1], int) and path[0] in self.labels:
            label = self.labels[path[0]](path[1])
            if label:
                key = f"{label} {_dotted(path[2:])}" if path[2:] else label
        self.problems.append((self.file, self.line(path), key, message))

    def table(self, value: Any, path: tuple, keys: dict[str, Key], what: str) -> dict[str, Any]:
        """Check a table against ``keys``: unknown keys, missing keys, types. Returns the good ones."""
        if not isinstance(value, dict):
            self.problem(path, f"{what} must be a table, got {_show(value)}")
            return {}
        out = {}
        for k, v in value.items():
            if k not in keys:
                near = difflib.get_close_matches(k, list(keys), n=1, cutoff=0.6)
                hint = f"; did you mean {near[0]!r}?" if near else f" (valid keys: {', '.join(keys)})"
                self.problem((*path, k), f"unknown key {k!r} in {what}{hint}")
                continue
            try:
                out[k] = keys[k].check(v)
            except _Bad as e:
                self.problem((*path, k), str(e))
        for k, spec in keys.items():
            if spec.required and k not in value:
                self.problem(path, f"{what} is missing the required key {k!r}")
        return out


def _dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def loads(
    text: str,
    file: str = "<scene>",
    *,
    check_stability: bool = True,
    trust: _trust.TrustArg = None,
    folder: str | Path | None = None,
) -> S.Scene:
    """Read a scene from TOML text. Raises :class:`SceneFileError` listing every problem.

    ``folder``: where the scene's own modules lie (a ``[[controller]]``'s ``module:object`` is
    looked up there first); :func:`load` gives the scene file's folder.

    ``check_stability=False`` leaves out the check of ``tau`` against the bonds (``previs check``
    reports it itself); the scene's own ``check_stability`` still applies when it is built.
    ``trust``: which code the scene may name (:mod:`previs.trust`; default the user's trust list,
    whose folders do not apply to text); untrusted code is refused before it is imported."""
    with _trust.using(trust, None):
        return _loads(text, file, check_stability, folder)


def _loads(text: str, file: str, check_stability: bool, folder: str | Path | None = None) -> S.Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        line = getattr(e, "lineno", None)  # Python >= 3.14; before, tomllib's message alone has it
        if line is None:
            m = re.search(r"\(at line (\d+), column \d+\)", str(e))
            line = int(m.group(1)) if m else None
        raise SceneFileError([(file, line, "", f"not valid TOML: {e}")]) from None
    except RecursionError:  # arrays or tables nested thousands deep
        raise SceneFileError([(file, None, "", "not a scene: values nested too deeply to read")]) from None
    r = _Reader(text, file)
    units = None
    if "units" in data:  # values with units -> atom units, before anything reads them
        units = U.read_table(data["units"], data.get("tau"), lambda p, m: r.problem(("units", *p), m))
    if units is not None or "units" not in data:  # (a bad [units] is reported once, above)
        data = U.convert_tree(data, units, r.problem)
    r.folder = folder
    scene = _read(data, r)
    if scene is not None:
        scene.units = units
    if not r.problems and scene is not None:
        try:
            scene.build(check_stability=scene.check_stability and check_stability)
        except ModelError as e:
            _model_errors(e, scene, r, scene.check_stability and check_stability)
    if r.problems:
        raise SceneFileError(sorted(r.problems, key=lambda p: p[1] or 0))
    assert scene is not None
    return scene


def load(path: str | Path, *, check_stability: bool = True, trust: _trust.TrustArg = None) -> S.Scene:
    """Read a scene file. Raises :class:`SceneFileError` listing every problem, with file and line.

    ``trust``: as for :func:`loads`; the trust list's folders apply to the file's folder."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"no scene file {str(p)!r}") from None
    except UnicodeDecodeError:
        raise SceneError(f"{p} is not a UTF-8 text file") from None
    with _trust.using(trust, p):
        return _loads(text, str(p), check_stability, folder=p.parent)


def _read(data: dict[str, Any], r: _Reader) -> S.Scene | None:
    keys = dict(TOP_KEYS)
    for name in _TABLES:
        keys[name] = Key(lambda x: x)
    top = r.table(data, (), keys, "the scene")
    scene = S.Scene(
        tau=top.get("tau", 0.01),
        rounds=top.get("rounds", 1000),
        name=top.get("name", ""),
        description=top.get("description", ""),
        check_stability=top.get("check_stability", True),
    )
    if "record" in data:
        rec = r.table(data["record"], ("record",), RECORD_KEYS, "[record]")
        scene.record_every = rec.get("every", scene.record_every)
    if "component" not in data and "robot" not in data:
        r.problem((), "the scene is missing the required key 'component' (its [[component]] tables)")
    comps = data.get("component", [])
    if not isinstance(comps, list) or not all(isinstance(c, dict) for c in comps):
        r.problem(("component",), "component must be an array of tables ([[component]])")
        comps = []

    def label(i: int) -> str:
        name = comps[i].get("name") if i < len(comps) else None
        return f"component {name!r}" if isinstance(name, str) else ""

    r.labels["component"] = label
    for i, c in enumerate(comps):
        comp = _component(c, ("component", i), r)
        if comp is None:
            continue
        if comp.name in scene.components:
            r.problem(("component", i, "name"), f"component name {comp.name!r} is used twice")
            continue
        scene.components[comp.name] = comp
    names = [c.get("name") for c in comps if isinstance(c.get("name"), str)]
    for robot in _robots(data.get("robot", []), r):
        for comp in robot.components:
            if comp.name in scene.components:
                r.problem(
                    ("robot",), f"robot {robot.name!r}: link component {comp.name!r} is a name used twice"
                )
                continue
            scene.components[comp.name] = comp
            names.append(comp.name)
        for a, b, pairs in robot.glue:
            scene.glue(a, b, pairs)
        scene.robots.append(robot)
    for j, t in enumerate(data.get("nozzle", []) if isinstance(data.get("nozzle", []), list) else []):
        made = _nozzle(t, ("nozzle", j), scene, r)
        names.extend(made)
    known = ", ".join(names) or "none"
    col = data.get("collide", [])
    if not isinstance(col, list):
        r.problem(("collide",), f'collide must be a list of pairs like [["a", "b"]], got {_show(col)}')
        col = []
    for j, pair in enumerate(col):
        opts: dict = {}
        if isinstance(pair, list) and len(pair) == 3 and isinstance(pair[2], dict):
            pair, opts = pair[:2], pair[2]
        try:
            a, b = t_names(pair)
            mu = _collide_options(opts)
        except _Bad as e:
            r.problem(("collide",), f"collide entry {j} {e}")
            continue
        for x in (a, b):
            if x not in names:
                r.problem(
                    ("collide",),
                    f"collide entry {j} names component {x!r}, which does not exist (components: {known})",
                )
        scene.collide(a, b, friction=mu)
    glue = data.get("glue", [])
    if not isinstance(glue, list) or not all(isinstance(g, dict) for g in glue):
        r.problem(("glue",), "glue must be an array of tables ([[glue]])")
        glue = []
    for j, g in enumerate(glue):
        path = ("glue", j)
        gv = r.table(g, path, GLUE_KEYS, f"[[glue]] {j}")
        if "between" not in gv:
            continue
        a, b = gv["between"]
        bad = False
        for x in (a, b):
            if x not in names:
                r.problem(
                    (*path, "between"),
                    f"glue names component {x!r}, which does not exist (components: {known})",
                )
                bad = True
        if ("pairs" in gv) == ("within" in gv):
            r.problem(path, "[[glue]] needs pairs or within, exactly one of them")
            bad = True
        if not bad:
            scene.glue(a, b, gv.get("pairs"), within=gv.get("within"), desired=gv.get("desired"))
    from .control import scenekeys  # [[motor]] and [[joint]]: previs.control owns them

    scenekeys.read(data, scene, r.problem)
    for name, (load_fn, _) in _TABLES.items():
        if name in data:
            try:
                scene.extras[name] = load_fn(
                    data[name], lambda p, m, name=name: r.problem((name, *p), m), r.folder
                )
            except (SceneError, ValueError, TypeError) as e:
                r.problem((name,), str(e))
    return scene


def _nozzle(t: Any, path: tuple, scene: S.Scene, r: _Reader) -> list[str]:
    """A ``[[nozzle]]`` table: its parked atoms, their pegs, and its release schedule."""
    from . import fluids

    if not isinstance(t, dict):
        r.problem(path, "nozzle must be an array of tables ([[nozzle]])")
        return []
    before = len(r.problems)
    v = r.table(t, path, NOZZLE_KEYS, f"[[nozzle]] {path[1]}")
    if len(r.problems) > before or not {"name", "count", "at"} <= set(v):
        return []
    kw = {k: v[k] for k in ("direction", "radius", "speed", "rate", "start") if k in v}
    try:
        made = fluids.add_nozzle(scene, v["name"], v["count"], v["at"], gravity=v.get("gravity", (0, 0, 0)),
                                 damping=v.get("damping", 0.0), **kw)  # fmt: skip
    except SceneError as e:
        msg = str(e).replace(f"nozzle {v['name']!r}: ", "", 1)
        r.problem((*path, e.key) if e.key in NOZZLE_KEYS else path, msg)
        return []
    return made


def _joint_config(value: Any, path: tuple, r: _Reader) -> dict[str, float] | None:
    if value is None:
        return None
    if not isinstance(value, dict) or not all(_is_num(x) for x in value.values()):
        r.problem(path, f"joints must be a table of joint name = position, got {_show(value)}")
        return None
    return {str(k): float(x) for k, x in value.items()}


def _robots(value: Any, r: _Reader) -> list[Any]:
    """The ``[[robot]]`` tables, each read into a :class:`previs.urdf.Robot`."""
    if not value:
        return []
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        r.problem(("robot",), "robot must be an array of tables ([[robot]])")
        return []
    from . import urdf

    out = []
    for i, t in enumerate(value):
        path = ("robot", i)
        before = len(r.problems)
        v = r.table(t, path, ROBOT_KEYS, f"[[robot]] {i}")
        rotate = None
        if "rotate" in v:
            rv = r.table(v["rotate"], (*path, "rotate"), ROTATE_KEYS, "rotate")
            rotate = (rv["axis"], rv["degrees"]) if len(rv) == 2 else None
        held = v.get("held", False)
        if not (isinstance(held, bool) or (isinstance(held, list) and all(isinstance(x, str) for x in held))):
            r.problem((*path, "held"), f"held must be true, false or a list of link names, got {_show(held)}")
        if len(r.problems) > before or "urdf" not in v:
            continue
        try:
            table = dict(v)
            # pkg://DIST/...: a file of an installed Python package, kept as named (urdf.locate)
            named = v["urdf"] if v["urdf"].startswith(urdf.PKG) else _beside(r.file, v["urdf"])
            table["urdf"] = str(named)
            if "root" in v:
                table["root"] = str(_beside(r.file, v["root"]))
            out.append(
                urdf.load_robot(
                    named,
                    prefix=v.get("prefix", ""),
                    scale=v.get("scale", 500.0),
                    spacing=v.get("spacing", 1.0),
                    at=v.get("at", (0.0, 0.0, 0.0)),
                    rotate=rotate,
                    root=_beside(r.file, v["root"]) if "root" in v else None,
                    held=held,
                    where=f"[[robot]] {i}",
                    table=table,
                    links=v.get("links"),
                    joints=_joint_config(v.get("joints"), (*path, "joints"), r),
                )
            )
        except SceneError as e:
            msg = str(e).replace(f"[[robot]] {i}: ", "", 1)
            key = getattr(e, "key", None)
            if key in ROBOT_KEYS and msg.startswith(f"{key}: "):  # named once, by the report
                msg = msg[len(key) + 2 :]
            r.problem((*path, key) if key in ROBOT_KEYS else path, msg)
    return out


def _component(c: dict[str, Any], path: tuple, r: _Reader) -> S.Component | None:
    shape = c.get("shape")
    label = (
        f"[[component]] {c.get('name', path[1])!r}"
        if isinstance(c.get("name"), str)
        else f"[[component]] {path[1]}"
    )
    if not isinstance(shape, str) or shape not in SHAPE_KEYS:  # only its shape is reported missing
        if isinstance(shape, str):
            near = difflib.get_close_matches(shape, list(SHAPE_KEYS), n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            r.problem((*path, "shape"), f"unknown shape {shape!r} (shapes: {', '.join(SHAPE_KEYS)}){hint}")
        keys = {k: Key(spec.check) for k, spec in COMPONENT_KEYS.items() if k not in ("name", "shape")}
        keys = {"name": COMMON_KEYS["name"], "shape": COMMON_KEYS["shape"], **keys}
        shape = None
    else:
        keys = {**COMMON_KEYS, **SHAPE_KEYS.get(shape, {})} if isinstance(shape, str) else COMPONENT_KEYS
    before = len(r.problems)
    # a key that belongs to another shape gets a clearer word than "unknown"
    other = [k for k in c if k in COMPONENT_KEYS and k not in keys] if isinstance(shape, str) else []
    for k in other:
        its = ", ".join(SHAPE_KEYS[str(shape)])
        r.problem((*path, k), f"shape {shape!r} takes no key {k!r} (its keys: {its})")
    v = r.table({k: x for k, x in c.items() if k not in other}, path, keys, label)
    bonds = None
    if "bonds" in c:
        bonds = _bonds(c["bonds"], (*path, "bonds"), r)
    rotate = None
    if "rotate" in c:
        rv = r.table(c["rotate"], (*path, "rotate"), ROTATE_KEYS, "rotate")
        if len(rv) == 2:
            rotate = (rv["axis"], rv["degrees"])
    if len(r.problems) > before or shape is None or "name" not in v:
        return None
    params = {k: v[k] for k in SHAPE_KEYS[shape] if k in v}
    if "file" in params:  # a mesh or part next to its scene file
        params["file"] = str(_beside(r.file, params["file"]))
    kw: dict[str, Any] = {
        k: v[k] for k in ("velocity", "damping", "gravity", "held", "self_collide", "offset") if k in v
    }
    if shape in S.FLUID_SHAPES:
        kw.setdefault("self_collide", 1)  # a fluid's atoms collide with each other
    if shape in S.CONTAINER_SHAPES:
        kw.setdefault("held", True)  # containers are held surfaces
    try:
        if bonds is None:
            bonds = S._rules(S.chain(1, cyclic=True) if shape == "ring" else S.default_bonds(shape, params))
        comp = S.Component(v["name"], shape, params, bonds=bonds, rotate=rotate, **kw)
        comp.positions()
        comp.local_bonds()
        n = comp.n
        for k in ("velocity", "damping"):
            val = kw.get(k)
            if (
                isinstance(val, list)
                and val
                and (isinstance(val[0], list) or k == "damping")
                and len(val) != n
            ):
                r.problem((*path, k), f"{k} has {len(val)} entries for {n} atoms")
                return None
    except SceneError as e:
        msg = str(e).replace(f"component {v['name']!r}: ", "", 1)  # the problem's key names it
        if e.key in keys and msg.startswith(f"{e.key}: "):  # named once, by the report
            msg = msg[len(e.key) + 2 :]
        r.problem((*path, e.key) if e.key in keys else path, msg)
        return None
    return comp


def _beside(scene_file: str, name: str) -> Path:
    """A file named in a scene: as given if absolute, else relative to the scene file's folder
    (a scene read from text, with no file, resolves against the current folder)."""
    p = Path(name).expanduser()
    if p.is_absolute() or scene_file.startswith("<"):
        return p
    return Path(scene_file).parent / p


def _bonds(value: Any, path: tuple, r: _Reader) -> tuple[S.BondRule, ...] | None:
    if isinstance(value, list):
        out: list[S.BondRule] = []
        for j, v in enumerate(value):
            one = _bonds(v, (*path, j), r)
            if one is None:
                return None
            out.extend(one)
        return tuple(out)
    if isinstance(value, str):
        if value not in BOND_KEYS:
            near = difflib.get_close_matches(value, list(BOND_KEYS), n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            r.problem(path, f"unknown bond rule {value!r} (rules: {', '.join(BOND_KEYS)}){hint}")
            return None
        if value == "pairs":
            r.problem(path, 'a "pairs" rule needs its pairs: bonds = {rule = "pairs", pairs = [[0, 1]]}')
            return None
        return S._rules(value)
    if isinstance(value, dict):
        rule = value.get("rule")
        if not isinstance(rule, str) or rule not in BOND_KEYS:
            near = difflib.get_close_matches(str(rule), list(BOND_KEYS), n=1, cutoff=0.5) if rule else []
            hint = f"; did you mean {near[0]!r}?" if near else ""
            r.problem(
                path, f"bonds needs rule = one of {', '.join(map(repr, BOND_KEYS))}, got {_show(rule)}{hint}"
            )
            return None
        keys = {"rule": Key(t_str, True), **BOND_KEYS[rule], "desired": Key(t_desired)}
        before = len(r.problems)
        v = r.table(value, path, keys, f"bond rule {rule!r}")
        if len(r.problems) > before:
            return None
        desired = v.get("desired")
        if isinstance(desired, list):
            desired = tuple(desired)
        return (
            S.BondRule(
                rule,
                k=v.get("k", 1),
                cyclic=v.get("cyclic", False),
                distance=v.get("distance", 2.0),
                pairs=tuple(tuple(p) for p in v.get("pairs", ())),
                desired=desired,
            ),
        )
    r.problem(
        path,
        'bonds must be a rule name ("all", "chain", ...), a table {rule = ...} or a list of them, '
        f"got {_show(value)}",
    )
    return None


def _model_errors(e: ModelError, scene: S.Scene, r: _Reader, stability: bool) -> None:
    """The engine stops at its first error: build each component alone to find them all."""
    found = False
    for c in scene.components.values():
        alone = S.Scene(tau=scene.tau, check_stability=stability).add(c)
        try:
            alone.build()
        except ModelError as ce:
            _place_model_error(ce, scene, r)
            found = True
    if not found:
        _place_model_error(e, scene, r)


def _place_model_error(e: ModelError, scene: S.Scene, r: _Reader) -> None:
    """Put the engine's error on the line of the first component it is about (or of tau)."""
    names = list(scene.components)
    about = [c for c in e.components if c in names]
    if about:
        i = names.index(about[0])
        key = e.key if isinstance(e, SceneError) and e.key else None
        r.problem(("component", i, key) if key else ("component", i), str(e))
    elif e.kind == "tau":
        r.problem(("tau",), str(e))
    else:
        r.problem((), str(e))


# ------------------------------------------------------------------------------------------
# Saving
# ------------------------------------------------------------------------------------------


def _val(x: Any) -> str:
    """One TOML value, inline."""
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        f = float(x)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_val(v)}" for k, v in x.items() if v is not None) + " }"
    if isinstance(x, (list, tuple, np.ndarray)):
        items = [_val(v) for v in x]
        one = "[" + ", ".join(items) + "]"
        if len(one) <= 96:
            return one
        out, line = [], ""
        for it in items:
            if line and len(line) + len(it) > 92:
                out.append(line.rstrip())
                line = ""
            line += it + ", "
        out.append(line.rstrip())
        return "[\n    " + "\n    ".join(out) + "\n]"
    raise SceneError(f"cannot write {type(x).__name__} {x!r} to a scene file")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_\-]+", k) else json.dumps(k)


def _bond_value(rule: S.BondRule) -> Any:
    d = rule.desired
    if rule.rule in ("none", "all") and d is None:
        return rule.rule
    out: dict[str, Any] = {"rule": rule.rule}
    if rule.rule == "chain":
        out.update(k=rule.k, cyclic=rule.cyclic)
    elif rule.rule == "within":
        out["distance"] = rule.distance
    elif rule.rule == "clusters":
        out["k"] = rule.k
    elif rule.rule == "pairs":
        out["pairs"] = [list(p) for p in rule.pairs]
    if d is not None:
        out["desired"] = list(d) if isinstance(d, tuple) else d
    return out


def _component_table(c: S.Component) -> dict[str, Any]:
    t: dict[str, Any] = {"name": c.name, "shape": c.shape}
    for k, v in c.params.items():
        if v is None:
            continue
        t[k] = v.tolist() if isinstance(v, np.ndarray) else v
    b = [_bond_value(x) for x in c.bonds]
    t["bonds"] = b[0] if len(b) == 1 else b if b else "none"
    t["velocity"] = np.asarray(c.velocity, float).tolist()
    t["damping"] = np.asarray(c.damping, float).tolist()
    t["gravity"] = list(c.gravity)
    t["held"] = c.held if isinstance(c.held, bool) else list(c.held)
    if c.self_collide is not None:
        t["self_collide"] = c.self_collide
    if c.rotate is not None:
        t["rotate"] = {"axis": list(c.rotate[0]), "degrees": c.rotate[1]}
    if any(c.offset):
        t["offset"] = list(c.offset)
    return t


def _tables(name: str, rows: list[dict[str, Any]]) -> list[str]:
    out = []
    for row in rows:
        out.append(f"\n[[{name}]]")
        out.extend(f"{_key(k)} = {_val(v)}" for k, v in row.items() if v is not None)
    return out


def dumps(scene: S.Scene) -> str:
    """The scene as TOML text (see ``docs/scene-format.md``); :func:`loads` reads it back."""
    out = ["# A previs scene (docs/scene-format.md).  Run it with: previs run FILE"]
    for k in ("name", "description"):
        if getattr(scene, k):
            out.append(f"{k} = {_val(getattr(scene, k))}")
    out.append(f"tau = {_val(float(scene.tau))}")
    out.append(f"rounds = {int(scene.rounds)}")
    if not scene.check_stability:
        out.append("check_stability = false")
    pegs = {(nz.fluid, f"{nz.fluid}-pegs") for nz in scene.nozzles}  # a [[nozzle]] makes these
    col = [
        [*p, {"friction": scene.friction[p]}] if p in scene.friction else list(p)
        for p in scene.collisions
        if tuple(p) not in pegs
    ]
    if col:
        out.append(f"collide = {_val(col)}")
    out.append(f"\n[record]\nevery = {int(scene.record_every)}")
    made = {c.name for rb in scene.robots for c in rb.components}  # written as their [[robot]] table
    made |= {x for nz in scene.nozzles for x in (nz.fluid, f"{nz.fluid}-pegs")}  # and [[nozzle]]
    comps = [_component_table(c) for c in scene.components.values() if c.name not in made]
    out.extend(_tables("component", comps))
    out.extend(_tables("robot", [dict(rb.table) for rb in scene.robots]))
    out.extend(_tables("nozzle", [nz.table() for nz in scene.nozzles]))
    glue = []
    for g in scene.glue_rules:
        if g.a in made and g.b in made:
            continue
        row: dict[str, Any] = {"between": [g.a, g.b]}
        if g.within is not None:
            row["within"] = g.within
        else:
            row["pairs"] = [list(p) for p in g.pairs]
        if g.desired is not None:
            row["desired"] = list(g.desired) if isinstance(g.desired, tuple) else g.desired
        glue.append(row)
    out.extend(_tables("glue", glue))
    if scene.units is not None:
        out.append("\n[units]")
        out.extend(f"{k} = {_val(v)}" for k, v in U.dump_table(scene.units).items())
    from .control import scenekeys

    for name, rows in scenekeys.dump(scene).items():
        out.extend(_tables(name, rows))
    for name, obj in scene.extras.items():
        if name in scenekeys.TABLES:
            continue
        if name not in _TABLES:
            tables = ", ".join(_TABLES)
            raise SceneError(f"scene.extras[{name!r}] is no table of a scene file (tables: {tables})")
        value = _TABLES[name][1](obj)
        if isinstance(value, list) and all(isinstance(v, dict) for v in value):
            out.extend(_tables(name, value))
        elif isinstance(value, dict):
            out.append(f"\n[{name}]")
            out.extend(f"{_key(k)} = {_val(v)}" for k, v in value.items())
        else:
            out.insert(1, f"{_key(name)} = {_val(value)}")
    return "\n".join(out) + "\n"


def save(scene: S.Scene, path: str | Path) -> None:
    """Write the scene to ``path`` as TOML."""
    Path(path).write_text(dumps(scene), encoding="utf-8")
