"""Contact forces as sensors: the normal and tangential force each round, per pair of components
and per atom (a tactile array), computed from the state with the model's own laws.

For a pair ``(i, k)`` colliding now (``d = c_k - c_i``, ``s = |d| < 2``, ``n = d / s``):

- the **normal** force on ``i`` is the collision law of docs/model.md, ``d min(0, 1 - 4 / s^2)``: size
  ``N = (4 / s^2 - 1) s`` along ``-n`` (an impulse per round; force in the sense of
  :mod:`.motors`);
- the **tangential** force on ``i`` is the Coulomb friction law of docs/grasping.md: with
  ``u = v_i - v_k``, ``u_t = u - (u.n) n``, ``w = |u_t|`` and ``mu = mu(a, b)`` the friction of the
  pair's components, ``-min(mu N, h w) u_t / w`` where ``h = 1 / (z_i + z_k)`` (``1 / (z_i + 1)``
  against a held atom) and ``z`` counts each atom's contacts through pairs with friction. It reads
  the model's friction table (``Model.friction``); with none, or ``mu = 0`` (the paper's model),
  it is zero and the sensors still give the **slip**: the relative tangential speed ``w``.

The readings are what the next round applies (they are computed from the same state), in atom
units; with a ``[units]`` table, :class:`ContactLog` marks them as forces so plots speak newtons.

Sensors: :class:`ContactForce` (the net normal and tangential force on one component from
another, and the squeeze: the sum of normal sizes), :class:`Tactile` (per atom of a component:
normal size, tangential size, slip speed). :class:`ContactLog` puts readings in the trajectory
(``previs plot`` draws them against time).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from .sensors import Frame, Sensor, frozen, resolve_atoms

if TYPE_CHECKING:
    from collections.abc import Callable

    from ..simulation import Simulation

__all__ = ["friction_table", "contact_impulses", "ContactForce", "Tactile", "ContactLog"]


def friction_table(model: Any) -> np.ndarray:
    """(G, G) friction coefficients of the model's component pairs (zeros: frictionless).

    Reads ``model.friction`` where the model has one: a method ``friction(a, b)``, or a list of
    ``(a, b, mu)`` rows."""
    g = int(model.n_groups)
    mu = np.zeros((g, g))
    table = getattr(model, "friction", None)
    if table is None:
        return mu
    if callable(table):
        for a in range(g):
            for b in range(a, g):
                mu[a, b] = mu[b, a] = float(table(a, b))
        return mu
    for a, b, m in table:
        mu[int(a), int(b)] = mu[int(b), int(a)] = float(m)
    return mu


def contact_impulses(model: Any, mu: np.ndarray, frame: Frame) -> dict[str, np.ndarray]:
    """Every contact now: ``pairs`` (P, 2) ``i < k``; ``normal`` (P, 3) and ``tangential`` (P, 3)
    the forces on ``i`` (``k`` gets their negation); ``size`` (P,) the normal sizes ``N``;
    ``slip`` (P,) the relative tangential speeds ``w``."""
    c = frame.contacts
    p, v = frame.positions, frame.velocities
    if len(c) == 0:
        z3 = np.zeros((0, 3))
        return {"pairs": c, "normal": z3, "tangential": z3, "size": np.zeros(0), "slip": np.zeros(0)}
    i, k = c[:, 0], c[:, 1]
    d = p[k] - p[i]
    s2 = np.einsum("ij,ij->i", d, d)
    s = np.sqrt(s2)
    n = d / s[:, None]
    size = (4.0 / s2 - 1.0) * s
    normal = -size[:, None] * n
    u = v[i] - v[k]
    ut = u - np.einsum("ij,ij->i", u, n)[:, None] * n
    w = np.linalg.norm(ut, axis=1)
    groups = np.asarray(model.groups)
    m = mu[groups[i], groups[k]]
    tangential = np.zeros_like(normal)
    on = (m > 0) & (w > 0)
    if on.any():
        held = np.asarray(model.held)
        z = np.zeros(len(p), np.int64)
        np.add.at(z, i[m > 0], 1)
        np.add.at(z, k[m > 0], 1)
        zz = np.where(held[k], z[i] + 1, np.where(held[i], z[k] + 1, z[i] + z[k]))
        f = np.minimum(m * size, w / np.maximum(zz, 1)) / np.where(w > 0, w, 1.0)
        tangential[on] = -f[on, None] * ut[on]
    return {"pairs": c, "normal": normal, "tangential": tangential, "size": size, "slip": w}


class _Contacting(Sensor):
    def __init__(self, of: Any, other: Any = None) -> None:
        self.of, self.other = of, other

    def bind(self, sim: Simulation) -> None:
        n = sim.world.model.n_atoms
        self.model = sim.world.model
        self.mu = friction_table(self.model)
        self.atoms = resolve_atoms(sim, self.of)
        if len(self.atoms) == 0:
            raise ModelError(f"{type(self).__name__}({self.of!r}) names no atoms")
        self.mine = np.zeros(n, bool)
        self.mine[self.atoms] = True
        if self.other is None:
            self.theirs = ~self.mine
        else:
            self.theirs = np.zeros(n, bool)
            self.theirs[resolve_atoms(sim, self.other)] = True
        self.slot = np.full(n, -1, np.int64)
        self.slot[self.atoms] = np.arange(len(self.atoms))

    def _mine(self, frame: Frame):
        """(atom of mine, normal, tangential, size, slip) for each contact with ``other``."""
        c = contact_impulses(self.model, self.mu, frame)
        pairs = c["pairs"]
        if len(pairs) == 0:
            return np.zeros(0, np.int64), c["normal"], c["tangential"], c["size"], c["slip"]
        i, k = pairs[:, 0], pairs[:, 1]
        fwd = self.mine[i] & self.theirs[k]
        back = self.mine[k] & self.theirs[i]
        atom = np.concatenate([i[fwd], k[back]])
        normal = np.vstack([c["normal"][fwd], -c["normal"][back]])
        tang = np.vstack([c["tangential"][fwd], -c["tangential"][back]])
        size = np.concatenate([c["size"][fwd], c["size"][back]])
        slip = np.concatenate([c["slip"][fwd], c["slip"][back]])
        return atom, normal, tang, size, slip

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.of!r}, {self.other!r})"


class ContactForce(_Contacting):
    """(3, 3) read-only: row 0 the net normal force on ``of`` from ``other`` (None: everything
    else), row 1 the net tangential (friction) force, row 2 ``[squeeze, contacts, slip]``: the sum
    of the normal sizes (a finger's grip force), how many atom pairs touch, and their largest slip
    speed. Forces per round, in atom units (see :mod:`.motors`)."""

    def read(self, frame: Frame) -> np.ndarray:
        _, normal, tang, size, slip = self._mine(frame)
        out = np.zeros((3, 3))
        out[0] = normal.sum(axis=0)
        out[1] = tang.sum(axis=0)
        out[2] = [size.sum(), len(size), slip.max(initial=0.0)]
        return frozen(out)


class Tactile(_Contacting):
    """(K, 3) read-only, one row per atom of ``of``: the size of the normal force on it from
    ``other``, the size of the tangential force, and the largest slip speed of its contacts (a
    tactile array over a finger's atoms; zeros where it touches nothing)."""

    def read(self, frame: Frame) -> np.ndarray:
        atom, normal, tang, _, slip = self._mine(frame)
        out = np.zeros((len(self.atoms), 3))
        if len(atom):
            slot = self.slot[atom]
            nvec = np.zeros((len(self.atoms), 3))
            tvec = np.zeros((len(self.atoms), 3))
            np.add.at(nvec, slot, normal)
            np.add.at(tvec, slot, tang)
            out[:, 0] = np.linalg.norm(nvec, axis=1)
            out[:, 1] = np.linalg.norm(tvec, axis=1)
            np.maximum.at(out[:, 2], slot, slip)
        return frozen(out)


class ContactLog:
    """Logs contact forces in the trajectory: for each ``[a, b]`` of ``pairs``, every frame gets
    ``contact/a:b/squeeze`` (the sum of normal sizes on ``a`` from ``b``), ``.../normal`` and
    ``.../tangential`` (the net vectors) and, with ``tactile=True``, ``contact/a:b/tactile`` (the
    normal size on each atom of ``a``). A ``[[controller]]`` of scene files::

        [[controller]]
        object = "previs.control.contacts:ContactLog"
        params = { pairs = [["finger_l", "ball"], ["finger_r", "ball"]] }

    It acts on nothing: it registers readings in ``sim.logs`` that the trajectory writer calls
    at each frame. ``previs plot`` draws every scalar log (the squeezes) against the rounds.
    """

    def __init__(self, pairs: Any, tactile: bool = False) -> None:
        if not isinstance(pairs, (list, tuple)) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in pairs
        ):
            raise ModelError(
                f'pairs must be a list of component-name pairs like [["finger", "ball"]], got {pairs!r}'
            )
        self.pairs = [tuple(p) for p in pairs]
        self.tactile = bool(tactile)

    def attach(self, sim: Simulation, every: int = 1) -> None:
        for a, b in self.pairs:
            force = ContactForce(a, b)
            force.bind(sim)
            key = f"contact/{a}:{b}"
            sim.logs[f"{key}/squeeze"] = (_reading(sim, force, (2, 0)), "force")
            sim.logs[f"{key}/normal"] = (_reading(sim, force, 0), "force")
            sim.logs[f"{key}/tangential"] = (_reading(sim, force, 1), "force")
            if self.tactile:
                t = Tactile(a, b)
                t.bind(sim)
                sim.logs[f"{key}/tactile"] = (_reading(sim, t, (slice(None), 0)), "force")


def _reading(sim: Simulation, sensor: Sensor, index: Any) -> Callable[[], Any]:
    """The log entry: ``sensor``'s reading of ``sim``'s current frame at ``index``."""
    return lambda: sensor.read(sim.frame())[index]
