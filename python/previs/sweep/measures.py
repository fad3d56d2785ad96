"""What a sweep measures in each run: the paper's claims, :mod:`previs.measure`, or the user's own.

A measure is ``use`` (a name) and its arguments:

- a claim of :mod:`previs.sweep.claims` (``ring_rolls``, ``strings_collide``, ...);
- a function of :mod:`previs.measure` (``roundness``, ``rebound``, ``tilt``, ...): its atom
  arguments (``atoms``, ``a``, ``b``, ``surface``, ...) are given as component names;
- ``module:function`` of the user.

Every function is called with its parameters bound by name: ``t`` (rounds of the frames), ``P``
(positions, (F, N, 3)), ``p`` (one frame: ``frame = "last"``, ``"first"`` or a round), ``names``
(component -> atoms), ``sim`` (the :class:`~previs.Simulation` at the end of the run), ``scene``,
``values`` (the run's dotted keys and values), and the measure's own arguments. It returns a
number (one column, the measure's ``name``), a table of numbers (a column ``name.key`` each;
``keys`` picks some) or an array, which ``reduce`` (max, min, mean, median, first, last) turns
into a number.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import measure as M
from ..errors import PrevisError
from .claims import CLAIMS

__all__ = ["Measure", "MeasureError", "resolve", "evaluate"]

BOUND = ("t", "P", "p", "names", "sim", "scene", "values")
ATOM_ARGS = ("atoms", "a", "b", "surface", "load", "rod", "thread", "atom")
REDUCE: dict[str, Callable[[np.ndarray], float]] = {
    "max": np.nanmax,
    "min": np.nanmin,
    "mean": np.nanmean,
    "median": np.nanmedian,
    "first": lambda a: a[0],
    "last": lambda a: a[-1],
}
BUILTIN = [n for n in M.__all__ if n != "record"]


class MeasureError(PrevisError, ValueError):
    """A measure cannot be used as given, or gave something that is not a number."""


@dataclass
class Measure:
    """One measure of a sweep: ``use``, the column ``name`` (default: ``use``), ``args`` for it,
    ``keys`` of a table to keep (default: all), ``reduce`` of an array, ``frame`` for ``p``."""

    use: str
    name: str = ""
    args: dict[str, Any] = field(default_factory=dict)
    keys: list[str] | None = None
    reduce: str | None = None
    frame: Any = "last"

    def __post_init__(self) -> None:
        self.name = self.name or self.use.rpartition(":")[2]


def _function(use: str, where: str) -> tuple[Callable, str]:
    """The function and its kind ("claim", "measure" or "user")."""
    if ":" in use:
        mod, _, fn = use.partition(":")
        try:
            m = importlib.import_module(mod)
        except ImportError as e:
            raise MeasureError(f"{where}: cannot import module {mod!r} for measure {use!r}: {e}") from None
        f = getattr(m, fn, None)
        if not callable(f):
            raise MeasureError(f"{where}: module {mod!r} has no function {fn!r} (measure {use!r})")
        return f, "user"
    if use in CLAIMS:
        return CLAIMS[use], "claim"
    if use in BUILTIN:
        return getattr(M, use), "measure"
    near = difflib.get_close_matches(use, [*CLAIMS, *BUILTIN], n=1, cutoff=0.5)
    hint = f"did you mean {near[0]!r}? " if near else ""
    raise MeasureError(
        f"{where}: unknown measure {use!r}; {hint}a measure is a claim ({', '.join(CLAIMS)}), a function "
        "of previs.measure, or 'module:function'"
    )


def resolve(m: Measure, components: list[str], where: str) -> None:
    """Check a measure against its function's parameters and the scene's components."""
    f, kind = _function(m.use, where)
    if m.reduce is not None and m.reduce not in REDUCE:
        raise MeasureError(f"{where}: reduce must be one of {', '.join(REDUCE)}, got {m.reduce!r}")
    sig = inspect.signature(f)
    params = sig.parameters
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    for k, v in m.args.items():
        if k not in params and not takes_any:
            near = difflib.get_close_matches(k, [p for p in params if p not in BOUND], n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise MeasureError(f"{where}: measure {m.use!r} takes no argument {k!r}{hint}")
        if kind != "user" and (k in ATOM_ARGS or (kind == "claim" and isinstance(v, str))):
            for c in [v] if isinstance(v, str) else list(v):
                if c not in components:
                    raise MeasureError(
                        f"{where}: measure {m.use!r} {k} = {c!r} is not a component "
                        f"(components: {', '.join(components)})"
                    )
    for p in params.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.default is not p.empty:
            continue
        if p.name not in BOUND and p.name not in m.args:
            what = " (a component name)" if p.name in ATOM_ARGS else ""
            raise MeasureError(f"{where}: measure {m.use!r} needs the argument {p.name!r}{what}")
    ret = str(sig.return_annotation)
    if kind == "measure" and "ndarray" in ret and m.reduce is None:
        raise MeasureError(
            f"{where}: measure {m.use!r} gives an array over frames; say how to make it one number "
            f"(reduce = {', '.join(REDUCE)})"
        )


def _frame(t: np.ndarray, P: np.ndarray, frame: Any) -> np.ndarray:
    if frame == "last":
        return P[-1]
    if frame == "first":
        return P[0]
    return P[min(int(np.searchsorted(t, int(frame))), len(t) - 1)]


def _number(x: Any, what: str) -> float:
    if x is None:
        return math.nan
    if isinstance(x, (bool, np.bool_, int, float, np.integer, np.floating)):
        return float(x)
    raise MeasureError(f"{what} gave {type(x).__name__} {str(x)[:40]!r}, not a number")


def evaluate(m: Measure, ctx: dict[str, Any]) -> dict[str, float]:
    """Columns of one measure on one run; ``ctx`` holds the bound names (t, P, names, sim, ...)."""
    f, kind = _function(m.use, "measure")
    params = inspect.signature(f).parameters
    kw: dict[str, Any] = {}
    for k in params:
        if k == "p":
            kw[k] = _frame(ctx["t"], ctx["P"], m.frame)
        elif k in BOUND and k not in m.args:
            kw[k] = ctx[k]
    names = ctx["names"]
    for k, v in m.args.items():
        if kind == "measure" and k in ATOM_ARGS:
            v = names[v] if isinstance(v, str) else np.concatenate([names[c] for c in v])
        kw[k] = v
    out = f(**kw)
    what = f"measure {m.name!r}"
    if isinstance(out, dict):
        keys = m.keys if m.keys is not None else list(out)
        missing = [k for k in keys if k not in out]
        if missing:
            raise MeasureError(f"{what} gave no {missing[0]!r} (it gives {', '.join(out)})")
        return {f"{m.name}.{k}": _number(out[k], f"{what}.{k}") for k in keys}
    if isinstance(out, (np.ndarray, list, tuple)):
        a = np.asarray(out, float)
        if a.ndim == 0:
            return {m.name: float(a)}
        if m.reduce is None:
            raise MeasureError(f"{what} gave an array of shape {a.shape}; give reduce = {', '.join(REDUCE)}")
        return {m.name: float(REDUCE[m.reduce](a.ravel()))}
    return {m.name: _number(out, what)}
