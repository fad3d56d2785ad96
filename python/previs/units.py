"""Real units for a scene: what an atom radius, a round and an atom's mass stand for.

The engine works in atom units (docs/model.md): lengths in atom radii, one round per step, unit
masses, and ``c(n+1) = c(n) + tau v(n+1)``, ``v(n+1) = v(n) + j(n)``. A scene file may say what
those stand for::

    [units]
    length = "2 mm"     # one atom radius
    time = "1 ms"       # one round
    mass = "0.5 g"      # one atom

and then give any length, velocity, gravity, round count, force or torque with units
(``gravity = [0, 0, "-9.81 m/s^2"]``, ``center = ["3 cm", 0, 0]``, ``rounds = "2 s"``); they are read
by pint and turned into atom units when the file is loaded, so the engine never sees them.
Summaries, sensors and plots use :meth:`Units.show` and :meth:`Units.to` to speak them again.

With ``L`` the length, ``T`` the time and ``M`` the mass, and the scene's ``tau``, an engine
quantity of each kind stands for (``kind -> factor``)::

    length        L                  time (rounds)   T
    velocity      tau L / T          (an atom moves tau v radii a round)
    acceleration  tau L / T^2        (an impulse per round per atom: gravity)
    force         M tau L / T^2      (impulse per round summed over atoms: docs of control.motors)
    torque        M tau L^2 / T^2    energy  M tau L^2 / T^2 (H of docs/model.md)
    momentum      M tau L / T        rate    tau / T (radians per engine time unit)
    angle         1 radian           degrees 1 degree    mass  M

An unknown unit, a unit of the wrong kind for its key (``center = "3 kg"``), a ``[units]`` value
that is not of its kind, or a value with units in a scene without ``[units]``: one sentence at the
file, line and key (:func:`read_table`, :meth:`Units.convert`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

from .errors import ModelError

__all__ = ["Units", "UnitsError", "read_table", "dump_table", "KEY_KINDS", "registry"]


class UnitsError(ModelError):
    """A value with units that cannot be read as the quantity its key needs."""


@lru_cache(maxsize=1)
def registry():
    """The shared pint registry."""
    import pint

    return pint.UnitRegistry()


# The kind of quantity each scene-file key holds (keys not here take plain numbers only).
KEY_KINDS: dict[str, str] = {
    **dict.fromkeys(
        (
            "center",
            "start",
            "step",
            "spacing",
            "radius",
            "at",
            "positions",
            "offset",
            "rise",
            "within",
            "distance",
            "desired",
            "position",
            "axis_offset",
        ),
        "length",
    ),
    "velocity": "velocity",
    "gravity": "acceleration",
    "rounds": "time",
    "response": "time",
    "max_force": "force",
    "max_torque": "torque",
    "degrees": "degrees",
    "angle": "angle",
    "limits": "angle",
    "rate": "rate",
}

_BASE = {"length": "[length]", "time": "[time]", "mass": "[mass]"}


class Units:
    """What atom units stand for: ``Units(length="2 mm", time="1 ms", mass="0.5 g", tau=0.05)``.

    ``length``: one atom radius; ``time``: one round; ``mass``: one atom (each a pint quantity or a
    string; any left out is 1 of its SI unit). ``tau``: the scene's time step."""

    def __init__(self, length: Any = "1 m", time: Any = "1 s", mass: Any = "1 kg", tau: float = 1.0) -> None:
        ureg = registry()
        self.q = {}
        for name, value in (("length", length), ("time", time), ("mass", mass)):
            q = _parse(value, f"[units] {name}")
            if q.dimensionality != ureg.get_dimensionality(_BASE[name]) or not q.magnitude > 0:
                raise UnitsError(
                    f"[units] {name} must be a {name} > 0 (such as {_EXAMPLE[name]!r}), got {value!r}"
                )
            self.q[name] = q
        self.text = {k: str(v) for k, v in (("length", length), ("time", time), ("mass", mass))}
        self.tau = float(tau)
        L, T, M, tau = self.q["length"], self.q["time"], self.q["mass"], self.tau  # noqa: N806
        one = ureg.Quantity(1.0, "dimensionless")
        self.factor = {
            "length": L,
            "time": T,
            "velocity": tau * L / T,
            "acceleration": tau * L / T**2,
            "force": M * tau * L / T**2,
            "torque": M * tau * L**2 / T**2,
            "energy": M * tau * L**2 / T**2,
            "momentum": M * tau * L / T,
            "rate": tau * ureg.radian / T,
            "angle": ureg.Quantity(1.0, "radian"),
            "degrees": ureg.Quantity(1.0, "degree"),
            "mass": M,
            "number": one,
        }
        self.shown = {
            "length": "m",
            "time": "s",
            "velocity": "m/s",
            "acceleration": "m/s^2",
            "force": "N",
            "torque": "N*m",
            "energy": "J",
            "momentum": "kg*m/s",
            "rate": "rad/s",
            "angle": "rad",
            "degrees": "deg",
            "mass": "kg",
            "number": "",
        }

    def __repr__(self) -> str:
        t = self.text
        return f"Units(length={t['length']!r}, time={t['time']!r}, mass={t['mass']!r}, tau={self.tau})"

    # ---- into atom units ------------------------------------------------------------------
    def value(self, x: Any, kind: str, what: str = "value") -> float:
        """A number (already in atom units) or a string with units -> a number in atom units."""
        if not isinstance(x, str):
            return x
        q = _parse(x, what)
        f = self.factor[kind]
        if q.dimensionality != f.dimensionality:
            raise UnitsError(
                f"{what}: {x!r} is not {_a(kind)} ({_a(kind)} has units like {self.shown[kind]!r})"
            )
        return float((q / f).to("dimensionless").magnitude)

    def convert(self, x: Any, kind: str, what: str = "value") -> Any:
        """Every string in ``x`` (a value, or lists of them) read as ``kind`` -> atom units."""
        if isinstance(x, list):
            return [self.convert(v, kind, what) for v in x]
        out = self.value(x, kind, what)
        if kind == "time" and isinstance(x, str):
            return int(round(out))
        return out

    # ---- out of atom units ----------------------------------------------------------------
    def to(self, x: Any, kind: str) -> Any:
        """``x`` (atom units, a number or an array) as a number or array in the kind's SI unit."""
        f = self.factor[kind].to(self.shown[kind] or "dimensionless").magnitude
        scalar = np.isscalar(x)  # a plain bool: numpy's TypeGuard would narrow x to str | bytes | ...
        return np.asarray(x, float) * f if not scalar else float(x) * f

    def show(self, x: float, kind: str, digits: int = 4) -> str:
        """``x`` (atom units) as text in the kind's unit, with an SI prefix: ``'3.2 mN'``."""
        v = self.to(x, kind)
        unit = _SYMBOL.get(kind, self.shown[kind])
        if kind == "mass":
            v, unit = v * 1000.0, "g"
        if not unit or kind in ("angle", "degrees") or v == 0 or not np.isfinite(v):
            return f"{v:.{digits}g} {unit}".rstrip()
        e = int(np.clip(np.floor(np.log10(abs(v)) / 3) * 3, -9, 6))
        return f"{v / 10.0**e:.{digits}g} {_PREFIX[e]}{unit}"

    def label(self, kind: str) -> str:
        """The unit a plot's axis of ``kind`` is in."""
        return self.shown[kind]

    def describe(self) -> str:
        t = self.text
        return f"1 atom radius = {t['length']}, 1 round = {t['time']}, 1 atom = {t['mass']}"


_EXAMPLE = {"length": "2 mm", "time": "1 ms", "mass": "0.5 g"}
_PREFIX = {-9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M"}
_SYMBOL = {"acceleration": "m/s²", "torque": "N·m", "momentum": "kg·m/s"}


def _a(kind: str) -> str:
    return {"acceleration": "an acceleration", "angle": "an angle", "energy": "an energy"}.get(
        kind, f"a {kind}"
    )


def _parse(x: Any, what: str):
    import pint

    ureg = registry()
    if isinstance(x, ureg.Quantity):
        return x
    if not isinstance(x, str):
        raise UnitsError(f"{what} must be a string with units (such as '2 mm'), got {x!r}")
    try:
        q = ureg.Quantity(x)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as e:
        raise UnitsError(f"{what}: {x!r} has a unit pint does not know ({e})") from None
    except Exception as e:  # pint's parser raises several kinds for text that is not a quantity
        raise UnitsError(f"{what}: {x!r} is not a number with units ({type(e).__name__}: {e})") from None
    if not isinstance(q, ureg.Quantity):
        q = ureg.Quantity(float(q), "dimensionless")
    return q


UNIT_KEYS = ("length", "time", "mass")


def read_table(value: Any, tau: Any, problem: Callable[[tuple, str], None]) -> Units | None:
    """The ``[units]`` table of a scene file -> :class:`Units`; problems at their key."""
    if not isinstance(value, dict):
        problem((), "[units] must be a table: length = '2 mm', time = '1 ms', mass = '0.5 g'")
        return None
    kw, bad = {}, False
    for k, v in value.items():
        if k not in UNIT_KEYS:
            problem((k,), f"unknown key {k!r} in [units] (keys: {', '.join(UNIT_KEYS)})")
            bad = True
            continue
        try:
            Units(**{k: v})
        except UnitsError as e:
            problem((k,), str(e))
            bad = True
        kw[k] = v
    if bad:
        return None
    t = float(tau) if isinstance(tau, (int, float)) and not isinstance(tau, bool) and tau > 0 else 1.0
    return Units(**kw, tau=t)


def dump_table(u: Units) -> dict[str, str]:
    return dict(u.text)


def convert_tree(
    data: Any,
    units: Units | None,
    problem: Callable[[tuple, str], None],
    path: tuple = (),
    kind: str | None = None,
) -> Any:
    """``data`` (a parsed scene file) with every value with units turned into atom units.

    A key of :data:`KEY_KINDS` gives its kind to the strings under it (and to a keyframe table's
    ``values``); strings elsewhere are left alone (names, rules). Problems go to ``problem(path,
    message)``, and the bad value is left as it was (the key's own check then reports nothing
    new that matters)."""
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            if path == () and k == "units":
                out[k] = v
                continue
            sub = KEY_KINDS.get(k, kind if k == "values" else None)
            out[k] = convert_tree(v, units, problem, (*path, k), sub)
        return out
    if isinstance(data, list):
        return [
            convert_tree(v, units, problem, (*path, i) if kind is None else path, kind)
            for i, v in enumerate(data)
        ]
    if isinstance(data, str) and kind is not None and _looks_like_quantity(data):
        if units is None:
            problem(
                path,
                f"{data!r} has units, but the scene has no [units] table saying what an atom radius, a"
                " round and an atom's mass stand for",
            )
            return data
        try:
            return units.convert(data, kind, "value")
        except UnitsError as e:
            problem(path, str(e).removeprefix("value: "))
            return data
    return data


def _looks_like_quantity(s: str) -> bool:
    t = s.strip()
    return bool(t) and (t[0].isdigit() or t[0] in "+-.")
