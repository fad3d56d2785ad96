"""A sweep: a scene, the values to set in it, seeds, measures; and its runs.

:class:`Sweep` is the description (from a sweep file by :func:`load`, or built in Python);
:meth:`Sweep.runs` expands it into :class:`RunSpec` s, one per run, each with its resume key.

Values (``values``: axis name -> values), each axis one of:

- a list ``[a, b, c]``;
- a range ``{start, stop, step}`` (stop included when the steps reach it) or ``{start, stop, num}``
  (evenly spaced, ``log = true``: geometrically);
- random samples ``{uniform = [lo, hi], samples = n}`` (or ``loguniform``, ``normal = [mean, sd]``,
  ``choice = [...]``), drawn from the sweep's ``seed``;
- any of these with ``set = {key = factor}`` or ``{key = [factor, add]}``: the axis is then a
  named number that sets each key to ``factor x value + add`` (one gravity for two balls).

Axes combine as a grid (every combination, the first axis slowest) or, with ``combine = "zip"``,
in step. ``seeds = Seeds(count, jitter={key: amount})`` repeats each combination ``count`` times,
seed k adding ``k x amount`` to each jittered key (``kind = "uniform"`` / ``"normal"``: a random
amount drawn from seed k instead).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import sys
import zlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from .. import scenefile
from ..errors import PrevisError
from ..scene import Scene
from . import keys as K
from .measures import Measure, resolve

__all__ = ["Sweep", "Seeds", "Axis", "RunSpec", "SweepError", "load", "loads"]

TOP = ("name", "description", "scene", "rounds", "every", "combine", "seed", "values", "seeds", "measure")
RANDOM = ("uniform", "loguniform", "normal", "choice")


class SweepError(PrevisError, ValueError):
    """A sweep cannot be run as described: one sentence naming the file, key and what is wrong."""


@dataclass
class Seeds:
    """``count`` seeds (0 .. count-1); seed k moves each jittered key by k x amount (``step``) or
    by a random amount of that size drawn from k (``uniform``: in [-amount, amount]; ``normal``)."""

    count: int = 1
    jitter: dict[str, float] = field(default_factory=dict)
    kind: str = "step"

    def shift(self, seed: int, key: str, amount: float) -> float:
        if self.kind == "step":
            return seed * amount
        rng = np.random.default_rng([seed, zlib.crc32(key.encode())])
        return float(rng.uniform(-amount, amount) if self.kind == "uniform" else rng.normal(0.0, amount))


@dataclass
class Axis:
    """One swept value: its ``name`` (the table's column), ``values``, and the keys it sets
    (``set``: key -> (factor, add); empty: the name is the key itself)."""

    name: str
    values: list[Any]
    set: dict[str, tuple[float, float]] = field(default_factory=dict)

    def settings(self, v: Any) -> dict[str, Any]:
        if not self.set:
            return {self.name: v}
        return {k: f * v + a for k, (f, a) in self.set.items()}


@dataclass
class RunSpec:
    """One run: its index, the axis values, the seed, the dotted keys to set, its resume key."""

    index: int
    scene: str
    point: dict[str, Any]
    seed: int
    settings: dict[str, Any]
    key: str = ""

    def label(self) -> str:
        parts = [f"{k}={v}" for k, v in self.point.items()] + [f"seed={self.seed}"]
        return f"run {self.index} ({', '.join(parts)})"


def _canon(x: Any) -> Any:
    if isinstance(x, (np.floating, float)):
        return float(x).hex()
    if isinstance(x, (np.integer, int)) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_canon(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _canon(v) for k, v in x.items()}
    return x


@dataclass
class Sweep:
    """What to run: ``scene`` (a file, a list of files, or a :class:`~previs.Scene`), ``values``
    (axis name -> values or :class:`Axis`), ``seeds``, ``measures``, ``rounds`` (default: the
    scene's), ``every`` (rounds between the frames measures see; default: the scene's ``[record]
    every``), ``combine`` ("grid" or "zip"), ``seed`` (of random samples)."""

    scene: Any
    values: dict[str, Any] = field(default_factory=dict)
    seeds: Seeds = field(default_factory=Seeds)
    measures: list[Measure] = field(default_factory=list)
    rounds: int | None = None
    every: int | None = None
    combine: str = "grid"
    seed: int = 0
    name: str = ""
    description: str = ""
    file: str = "<sweep>"
    base: Path = field(default_factory=Path.cwd)
    _scenes: dict[str, Scene] = field(default_factory=dict, repr=False)
    _axes: list[Axis] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        self.measures = [m if isinstance(m, Measure) else _measure(m, self.file, i)
                         for i, m in enumerate(self.measures)]  # fmt: skip
        if isinstance(self.seeds, int):
            self.seeds = Seeds(self.seeds)
        self._load_scenes()
        self._axes = [v if isinstance(v, Axis) else _axis(k, v, self) for k, v in self.values.items()]
        self._check()

    # -- the scenes, through previs.scenefile.load (so its rules on [[controller]] apply) --------
    def _load_scenes(self) -> None:
        items = self.scene if isinstance(self.scene, (list, tuple)) else [self.scene]
        if not items:
            raise SweepError(f"{self.file}: scene: no scene to sweep")
        for s in items:
            if isinstance(s, Scene):
                self._scenes[s.name or f"scene {len(self._scenes)}"] = s
                continue
            p = Path(s)
            path = p if p.is_absolute() else self.base / p
            self._scenes[str(s)] = scenefile.load(path)

    @property
    def scenes(self) -> dict[str, Scene]:
        """The loaded scenes, by the name the table gives them (the file as written)."""
        return self._scenes

    @property
    def axes(self) -> list[Axis]:
        return list(self._axes)

    @property
    def import_paths(self) -> tuple[str, ...]:
        """Where ``module:function`` measures are imported from, besides the installed packages:
        the sweep file's folder and the current folder (on the driver and on every worker)."""
        return tuple(dict.fromkeys([str(Path(self.base).resolve()), str(Path.cwd())]))

    def _check(self) -> None:
        f = self.file
        for p in self.import_paths:
            if p not in sys.path:
                sys.path.append(p)
        if self.combine not in ("grid", "zip"):
            raise SweepError(f'{f}: combine must be "grid" or "zip", got {self.combine!r}')
        if self.combine == "zip" and len({len(a.values) for a in self._axes}) > 1:
            lens = ", ".join(f"{a.name} {len(a.values)}" for a in self._axes)
            raise SweepError(f'{f}: combine = "zip" needs axes of one length, got {lens}')
        if self.rounds is not None and (not isinstance(self.rounds, int) or self.rounds < 0):
            raise SweepError(f"{f}: rounds must be an integer >= 0, got {self.rounds!r}")
        if self.every is not None and (not isinstance(self.every, int) or self.every < 1):
            raise SweepError(f"{f}: every must be an integer >= 1, got {self.every!r}")
        s = self.seeds
        if not isinstance(s.count, int) or s.count < 1:
            raise SweepError(f"{f}: seeds.count must be an integer >= 1, got {s.count!r}")
        if s.kind not in ("step", "uniform", "normal"):
            raise SweepError(f"{f}: seeds.kind must be step, uniform or normal, got {s.kind!r}")
        for k, amount in s.jitter.items():
            if not isinstance(amount, (int, float)) or isinstance(amount, bool):
                raise SweepError(f"{f}: seeds.jitter.{k} must be a number, got {amount!r}")
        for label, sc in self._scenes.items():
            for a in self._axes:
                for k in a.set or [a.name]:
                    K.check_key(sc, k, f"{f}: values")
            for k in s.jitter:
                K.check_key(sc, k, f"{f}: seeds.jitter")
                try:
                    v = K.get(sc, k)
                except PrevisError as e:
                    raise SweepError(f"{f}: seeds.jitter: {e}") from None
                if not isinstance(v, (int, float)) or isinstance(v, bool):
                    raise SweepError(f"{f}: seeds.jitter.{k} must name a number in {label}, it holds {v!r}")
            for i, m in enumerate(self.measures):
                resolve(m, list(sc.components), f"{f}: measure {i} ({m.use})")
        if not self.measures:
            raise SweepError(
                f"{f}: nothing to measure: add a [[measure]] (a claim, previs.measure or module:fn)"
            )

    # -- the runs ----------------------------------------------------------------------------
    def points(self) -> list[dict[str, Any]]:
        """The axis values of each combination, in order."""
        if not self._axes:
            return [{}]
        names = [a.name for a in self._axes]
        combos: Iterable[tuple[Any, ...]]
        if self.combine == "zip":
            combos = zip(*(a.values for a in self._axes))
        else:
            combos = itertools.product(*(a.values for a in self._axes))
        return [dict(zip(names, c)) for c in combos]

    def runs(self) -> list[RunSpec]:
        """Every run: scenes x combinations x seeds, each with its resume key."""
        out: list[RunSpec] = []
        measures = [m.__dict__ for m in self.measures]
        for label, sc in self._scenes.items():
            text = scenefile.dumps(sc)
            for point in self.points():
                settings: dict[str, Any] = {}
                if self.rounds is not None:
                    settings["rounds"] = self.rounds
                for a in self._axes:
                    settings.update(a.settings(point[a.name]))
                for seed in range(self.seeds.count):
                    st = dict(settings)
                    for k, amount in self.seeds.jitter.items():
                        base = st.get(k, K.get(sc, k))
                        moved = seed or self.seeds.kind != "step"
                        st[k] = base + self.seeds.shift(seed, k, amount) if moved else base
                    doc = {
                        "scene": text,
                        "settings": _canon(st),
                        "seed": seed,
                        "every": self.every,
                        "measures": measures,
                    }
                    key = hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[
                        :16
                    ]
                    out.append(RunSpec(len(out), label, dict(point), seed, st, key))
        return out


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _axis(name: str, v: Any, sw: Sweep) -> Axis:
    where = f"{sw.file}: values.{name}"
    sets: dict[str, tuple[float, float]] = {}
    if isinstance(v, dict) and "set" in v:
        raw = v["set"]
        if not isinstance(raw, dict) or not raw:
            raise SweepError(f"{where}: set must be a table of key = factor or key = [factor, add]")
        for k, fa in raw.items():
            if _num(fa):
                sets[k] = (float(fa), 0.0)
            elif isinstance(fa, list) and len(fa) == 2 and all(_num(x) for x in fa):
                sets[k] = (float(fa[0]), float(fa[1]))
            else:
                raise SweepError(f"{where}: set.{k} must be a factor or [factor, add], got {fa!r}")
        v = {k: x for k, x in v.items() if k != "set"}
        if set(v) == {"list"}:
            v = v["list"]
    values = _values(v, where, sw.seed, name)
    if not values:
        raise SweepError(f"{where}: gives no values")
    if sets and not all(_num(x) for x in values):
        raise SweepError(f"{where}: an axis with set = ... must take numbers")
    return Axis(name, values, sets)


def _values(v: Any, where: str, seed: int, name: str) -> list[Any]:
    if isinstance(v, list):
        return list(v)
    if not isinstance(v, dict):
        return [v]
    kinds = [k for k in RANDOM if k in v]
    if kinds:
        kind = kinds[0]
        extra = set(v) - {kind, "samples"}
        if extra:
            raise SweepError(f"{where}: random samples take {kind} and samples, not {sorted(extra)[0]!r}")
        n = v.get("samples")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SweepError(f"{where}: samples must be an integer >= 1, got {n!r}")
        rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
        arg = v[kind]
        if kind == "choice":
            if not isinstance(arg, list) or not arg:
                raise SweepError(f"{where}: choice must be a non-empty list")
            return [arg[i] for i in rng.integers(0, len(arg), n)]
        if not (isinstance(arg, list) and len(arg) == 2 and all(_num(x) for x in arg)):
            raise SweepError(f"{where}: {kind} must be [low, high] (normal: [mean, sd]), got {arg!r}")
        a, b = float(arg[0]), float(arg[1])
        if kind == "uniform":
            return rng.uniform(a, b, n).tolist()
        if kind == "normal":
            return rng.normal(a, b, n).tolist()
        if a <= 0 or b <= 0:
            raise SweepError(f"{where}: loguniform needs low and high > 0, got {arg!r}")
        return np.exp(rng.uniform(math.log(a), math.log(b), n)).tolist()
    allowed = {"start", "stop", "step", "num", "log"}
    extra = set(v) - allowed
    if extra:
        raise SweepError(
            f"{where}: unknown key {sorted(extra)[0]!r} (a list, {{start, stop, step}}, "
            f"{{start, stop, num}}, or random samples {{{', '.join(RANDOM)} = ..., samples = n}})"
        )
    if "start" not in v or "stop" not in v or ("step" in v) == ("num" in v):
        raise SweepError(f"{where}: a range needs start, stop and one of step or num")
    a, b = v["start"], v["stop"]
    if not (_num(a) and _num(b)):
        raise SweepError(f"{where}: start and stop must be numbers")
    if "num" in v:
        n = v["num"]
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise SweepError(f"{where}: the range from {a} to {b} in num = {n!r} values has no values")
        if v.get("log"):
            if a <= 0 or b <= 0:
                raise SweepError(f"{where}: a log range needs start and stop > 0")
            return _decimal(np.geomspace(a, b, n).tolist())
        return _decimal(np.linspace(a, b, n).tolist())
    s = v["step"]
    if not _num(s) or s == 0 or (b - a) * s < 0:
        raise SweepError(f"{where}: the range from {a} to {b} by step {s!r} has no values")
    n = int(math.floor((b - a) / s + 1e-9)) + 1
    if all(isinstance(x, int) for x in (a, b, s)):
        return [a + i * s for i in range(n)]
    return _decimal([a + i * s for i in range(n)])


def _decimal(xs: list[float]) -> list[float]:
    """A range's values to 12 significant digits: 0.04, not 0.039999999999999994 (what the table
    shows is what runs)."""
    return [float(f"{x:.12g}") for x in xs]


def _measure(m: Any, file: str, i: int) -> Measure:
    if isinstance(m, str):
        return Measure(m)
    if not isinstance(m, dict) or not isinstance(m.get("use"), str):
        raise SweepError(f"{file}: measure {i} needs use = a claim, a previs.measure function or 'module:fn'")
    own = {"use", "name", "keys", "reduce", "frame"}
    return Measure(
        m["use"],
        m.get("name", ""),
        {k: v for k, v in m.items() if k not in own},
        m.get("keys"),
        m.get("reduce"),
        m.get("frame", "last"),
    )


def loads(text: str, file: str = "<sweep>", base: Path | None = None) -> Sweep:
    """A sweep from the text of a sweep file (TOML; ``docs/sweeps.md``)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{file}: not valid TOML: {e}") from None
    for k in data:
        if k not in TOP:
            import difflib

            near = difflib.get_close_matches(k, TOP, n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else f" (keys: {', '.join(TOP)})"
            raise SweepError(f"{file}: unknown key {k!r}{hint}")
    if "scene" not in data:
        raise SweepError(f'{file}: no scene: give scene = "path/to/scene.toml" (relative to this file)')
    seeds = data.get("seeds", {})
    if isinstance(seeds, int):
        seeds = {"count": seeds}
    if not isinstance(seeds, dict) or set(seeds) - {"count", "jitter", "kind"}:
        raise SweepError(f"{file}: seeds must be a table of count, jitter and kind")
    measures = data.get("measure", [])
    if not isinstance(measures, list):
        raise SweepError(f"{file}: measure must be an array of tables ([[measure]])")
    values = data.get("values", {})
    if not isinstance(values, dict):
        raise SweepError(f"{file}: values must be a table: key = [values...]")
    return Sweep(
        scene=data["scene"],
        values=values,
        seeds=Seeds(seeds.get("count", 1), dict(seeds.get("jitter", {})), seeds.get("kind", "step")),
        measures=measures,
        rounds=data.get("rounds"),
        every=data.get("every"),
        combine=data.get("combine", "grid"),
        seed=data.get("seed", 0),
        name=data.get("name", ""),
        description=data.get("description", ""),
        file=file,
        base=base if base is not None else Path.cwd(),
    )


def load(path: str | Path) -> Sweep:
    """Read a sweep file; scene paths in it are relative to its folder."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(f"no sweep file {str(p)!r}") from None
    sw = loads(text, str(p), p.parent)
    sw.name = sw.name or p.stem
    return sw
