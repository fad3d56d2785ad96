"""Dotted keys into a scene: the values a sweep sets.

A key names one value of a loaded :class:`~previs.Scene`, in the words of its scene file:

- ``tau``, ``rounds``, ``record.every``, ``check_stability``;
- ``<component>.<key>``: any key of ``[[component]]`` but its name, shape and bonds (``ring.gravity``,
  ``ring.offset``, ``surface.rise``, ``ring.rotate.degrees``), and ``<component>.bonds.k``,
  ``.cyclic``, ``.distance``, ``.desired`` of its one bond rule (``bonds[j].k`` where it has several);
- ``controller[i].params.<name>``, ``controller[i].every`` (or ``controller.<its name>...``): any
  keyword argument, also one the file does not set (previs never imports a controller to check);
- ``[i]`` after a list value picks one entry: ``ring.gravity[1]``, ``ring.offset[0]``.

:func:`valid_keys` lists a scene's keys (for the nearest one to suggest); :func:`apply` returns a
copy of the scene with values set, through the scene's own builders, so a bad value is the same
:class:`~previs.SceneError` as in a file.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import re
from typing import Any

import numpy as np

from ..errors import SceneError
from ..scene import Component, Scene

__all__ = ["valid_keys", "check_key", "apply", "get", "KeyError_"]

TOP = ("tau", "rounds", "record.every", "check_stability")
FIELDS = ("velocity", "damping", "gravity", "held", "self_collide", "offset", "rotate.axis", "rotate.degrees")
BOND_FIELDS = ("k", "cyclic", "distance", "desired")
_INDEX = re.compile(r"\[(\d+)\]")


class KeyError_(SceneError):  # noqa: N801 - not the builtin KeyError
    """A dotted key names nothing in the scene (the message suggests the nearest valid key)."""


def _split(key: str) -> tuple[str, list[int]]:
    """``"ring.gravity[1]"`` -> ``("ring.gravity", [1])``; indices only at the end of a key,
    except ``controller[i]`` and ``bonds[j]``, which stay in the base."""
    base = key.strip()
    idx: list[int] = []
    while True:
        m = re.search(r"\[(\d+)\]$", base)
        if not m or re.search(r"(controller|bonds)\[\d+\]$", base):
            break
        idx.insert(0, int(m.group(1)))
        base = base[: m.start()]
    return base, idx


def _controllers(scene: Scene) -> list:
    return list(scene.extras.get("controller") or [])


def valid_keys(scene: Scene) -> list[str]:
    """Every dotted key (without ``[i]``) a sweep may set in ``scene``."""
    out = list(TOP)
    for name, c in scene.components.items():
        out += [f"{name}.{f}" for f in FIELDS]
        out += [f"{name}.{p}" for p in c.params]
        if len(c.bonds) == 1:
            out += [f"{name}.bonds.{f}" for f in BOND_FIELDS]
        out += [f"{name}.bonds[{j}].{f}" for j in range(len(c.bonds)) for f in BOND_FIELDS]
    for i, s in enumerate(_controllers(scene)):
        heads = [f"controller[{i}]"] + ([f"controller.{s.name}"] if s.name else [])
        for h in heads:
            out.append(f"{h}.every")
            out += [f"{h}.params.{p}" for p in s.params]
    return out


def check_key(scene: Scene, key: str, where: str) -> None:
    """Raise :class:`KeyError_` (one sentence, the nearest valid key) if ``key`` names nothing."""
    base, _ = _split(key)
    keys = valid_keys(scene)
    if base in keys:
        return
    m = re.fullmatch(r"(controller(?:\[\d+\]|\.[A-Za-z0-9_\-]+))\.params\.\w+", base)
    if m and f"{m.group(1)}.every" in keys:
        # a keyword the file does not set: the controller's own code says whether it takes it (that
        # run fails with its error if not); previs does not import it to look
        return
    near = difflib.get_close_matches(base, keys, n=1, cutoff=0.5)
    hint = f"; did you mean {near[0]!r}?" if near else f" (keys look like {', '.join(keys[:6])}, ...)"
    label = scene.name or "the scene"
    raise KeyError_(f"{where}: unknown key {key!r} in {label}{hint}")


def _set_index(value: Any, idx: list[int], new: Any, key: str) -> Any:
    if not idx:
        return new
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise SceneError(f"{key}: {value!r} is not a list, so it has no entry [{idx[0]}]")
    out = list(value)
    if idx[0] >= len(out):
        raise SceneError(f"{key}: index {idx[0]} is past the end of {len(out)} entries")
    out[idx[0]] = _set_index(out[idx[0]], idx[1:], new, key)
    return out


def _get_index(value: Any, idx: list[int], key: str) -> Any:
    for i in idx:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)) or i >= len(value):
            raise SceneError(f"{key}: {value!r} has no entry [{i}]")
        value = value[i]
    return value


def _bond_rule(c: Component, rest: str, key: str) -> tuple[int, str]:
    m = re.fullmatch(r"bonds(?:\[(\d+)\])?\.(\w+)", rest)
    if not m:
        raise KeyError_(f"{key}: expected {c.name}.bonds.k or {c.name}.bonds[j].k")
    j = int(m.group(1)) if m.group(1) is not None else 0
    if m.group(1) is None and len(c.bonds) != 1:
        raise KeyError_(f"{key}: component {c.name!r} has {len(c.bonds)} bond rules; name one as bonds[j]")
    if j >= len(c.bonds):
        raise KeyError_(f"{key}: component {c.name!r} has {len(c.bonds)} bond rules")
    return j, m.group(2)


def _controller(scene: Scene, base: str) -> tuple[int, str]:
    specs = _controllers(scene)
    m = re.fullmatch(r"controller(?:\[(\d+)\]|\.([A-Za-z0-9_\-]+))\.(.+)", base)
    if not m:
        raise KeyError_(f"{base}: expected controller[i].params.NAME or controller[i].every")
    if m.group(1) is not None:
        i = int(m.group(1))
    else:
        named = [k for k, s in enumerate(specs) if s.name == m.group(2)]
        if not named:
            raise KeyError_(f"{base}: no controller named {m.group(2)!r}")
        i = named[0]
    if i >= len(specs):
        raise KeyError_(f"{base}: the scene has {len(specs)} controllers")
    return i, m.group(3)


def get(scene: Scene, key: str) -> Any:
    """The value ``key`` names in ``scene`` (lists as lists)."""
    base, idx = _split(key)
    if base.startswith("controller"):
        i, rest = _controller(scene, base)
        s = _controllers(scene)[i]
        if rest == "every":
            v = s.every
        else:
            p = rest.removeprefix("params.")
            if p not in s.params:
                raise SceneError(f"{key}: controller {i} sets no param {p!r} in its scene file")
            v = s.params[p]
        return _get_index(v, idx, key)
    if base in ("tau", "rounds", "check_stability"):
        return _get_index(getattr(scene, base), idx, key)
    if base == "record.every":
        return scene.record_every
    name, _, rest = base.partition(".")
    c = scene[name]
    if rest.startswith("bonds"):
        j, f = _bond_rule(c, rest, key)
        v = getattr(c.bonds[j], f)
    elif rest.startswith("rotate."):
        if c.rotate is None:
            raise SceneError(f"{key}: component {name!r} has no rotate")
        v = list(c.rotate[0]) if rest == "rotate.axis" else c.rotate[1]
    elif rest in c.params:
        v = c.params[rest]
    else:
        v = getattr(c, rest)
    if isinstance(v, tuple):
        v = list(v)
    return _get_index(v, idx, key)


def apply(scene: Scene, values: dict[str, Any]) -> Scene:
    """A copy of ``scene`` with each dotted key of ``values`` set (in order)."""
    sc = copy.deepcopy(scene)
    for key, new in values.items():
        base, idx = _split(key)
        if base.startswith("controller"):
            i, rest = _controller(sc, base)
            specs = _controllers(sc)
            s = specs[i]
            if rest == "every":
                specs[i] = dataclasses.replace(s, every=_set_index(s.every, idx, new, key))
            else:
                p = rest.removeprefix("params.")
                params = dict(s.params)
                params[p] = _set_index(params.get(p), idx, new, key)
                specs[i] = dataclasses.replace(s, params=params)
            sc.extras["controller"] = specs
            continue
        if base == "tau":
            sc.tau = new
        elif base == "rounds":
            sc.rounds = int(new)
        elif base == "check_stability":
            sc.check_stability = bool(new)
        elif base == "record.every":
            sc.record_every = int(new)
        else:
            name, _, rest = base.partition(".")
            c = sc[name]
            if rest.startswith("bonds"):
                j, f = _bond_rule(c, rest, key)
                bonds = list(c.bonds)
                bonds[j] = dataclasses.replace(
                    bonds[j], **{f: _set_index(getattr(bonds[j], f), idx, new, key)}
                )
                sc.replace(c.copy(bonds=tuple(bonds)))
            elif rest.startswith("rotate."):
                axis, deg = c.rotate if c.rotate is not None else ((1.0, 0.0, 0.0), 0.0)
                if rest == "rotate.axis":
                    axis = _set_index(list(axis), idx, new, key)
                else:
                    deg = new
                sc.replace(c.copy(rotate=(axis, deg)))
            elif rest in c.params:
                sc.replace(c.copy(params={**c.params, rest: _set_index(c.params[rest], idx, new, key)}))
            else:
                old = getattr(c, rest)
                sc.replace(c.copy(**{rest: _set_index(old, idx, new, key)}))
    if not isinstance(sc.tau, (int, float)) or isinstance(sc.tau, bool) or not sc.tau > 0:
        raise SceneError(f"tau must be a number > 0, got {sc.tau!r}")
    return sc
