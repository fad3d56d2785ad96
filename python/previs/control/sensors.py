"""Sensors: what a controller reads, as read-only numpy arrays, without indexing by hand.

A sensor names what it looks at (a component by name, or atom indices) and is *bound* to a
:class:`~previs.Simulation` when its controller is attached: names become indices then, and
references (an orientation's rest shape, a strain's desired distances) are taken from the world
at that moment. Each time it is read it gets a :class:`Frame`, the world's state at the current
round read once and shared by every controller due in that round.

Every array a sensor returns has ``writeable=False``: a controller acts only through the impulses
it returns (or writes into its own buffer), never by editing what it senses.

Not here: acting on the world (:mod:`previs.control.controller`, :mod:`.drivers`, :mod:`.grasp`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ModelError
from ..simulation import Frame, frozen, resolve_atoms

if TYPE_CHECKING:
    from ..simulation import Simulation

__all__ = [
    "Frame",
    "Sensor",
    "Positions",
    "Velocities",
    "CentreOfMass",
    "CentreVelocity",
    "Orientation",
    "Contacts",
    "Touching",
    "BondStrain",
    "Custom",
    "frozen",
    "resolve_atoms",
]


class Sensor:
    """Base class: ``bind(sim)`` once, then ``read(frame)`` each time its controller runs."""

    def bind(self, sim: Simulation) -> None:  # pragma: no cover - trivial
        pass

    def read(self, frame: Frame) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


class _OfAtoms(Sensor):
    def __init__(self, of: Any) -> None:
        self.of = of
        self.atoms = np.zeros(0, np.int64)

    def bind(self, sim: Simulation) -> None:
        self.atoms = resolve_atoms(sim, self.of)
        if len(self.atoms) == 0:
            raise ModelError(f"{type(self).__name__}({self.of!r}) names no atoms")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.of!r})"


class Positions(_OfAtoms):
    """(K, 3) positions of a component's atoms (or of the given atoms), in atom radii."""

    def read(self, frame: Frame) -> np.ndarray:
        return frozen(frame.positions[self.atoms])


class Velocities(_OfAtoms):
    """(K, 3) velocities of a component's atoms, in atom radii per unit time."""

    def read(self, frame: Frame) -> np.ndarray:
        return frozen(frame.velocities[self.atoms])


class CentreOfMass(_OfAtoms):
    """(3,) mean position of the atoms (all atoms have unit mass)."""

    def read(self, frame: Frame) -> np.ndarray:
        return frozen(frame.positions[self.atoms].mean(axis=0))


class CentreVelocity(_OfAtoms):
    """(3,) mean velocity of the atoms: the component's momentum over its atom count."""

    def read(self, frame: Frame) -> np.ndarray:
        return frozen(frame.velocities[self.atoms].mean(axis=0))


class Orientation(_OfAtoms):
    """(3, 3) rotation R that best carries the atoms' shape at binding onto their shape now.

    The least-squares fit (Kabsch): ``c_now - com_now ~ R (c_ref - com_ref)``. Its columns are the
    component's x, y and z axes as they point now, so for a robot built facing +x its heading in
    the ground plane is ``atan2(R[1, 0], R[0, 0])``. ``reference``: (K, 3) the shape in the
    component's own frame (default: as it is at binding, so R starts as the identity). Needs at
    least three atoms not in a line.
    """

    def __init__(self, of: Any, reference: Any = None) -> None:
        super().__init__(of)
        self.reference = None if reference is None else np.asarray(reference, float)

    def bind(self, sim: Simulation) -> None:
        super().bind(sim)
        ref = sim.world.positions[self.atoms] if self.reference is None else self.reference
        if ref.shape != (len(self.atoms), 3):
            raise ModelError(f"Orientation reference must be ({len(self.atoms)}, 3), got {ref.shape}")
        self.ref = ref - ref.mean(axis=0)
        if len(self.atoms) < 3 or np.linalg.matrix_rank(self.ref, tol=1e-9) < 2:
            raise ModelError(f"Orientation({self.of!r}) needs at least three atoms not in a line")

    def read(self, frame: Frame) -> np.ndarray:
        p = frame.positions[self.atoms]
        h = self.ref.T @ (p - p.mean(axis=0))  # (3, 3) covariance: sum ref_i now_i^T
        u, _, vt = np.linalg.svd(h)
        d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
        return frozen(vt.T @ np.diag([1.0, 1.0, d]) @ u.T)


class Contacts(Sensor):
    """(P, 2) int64 pairs ``(atom of this component, atom of other)`` colliding now.

    ``other`` is a component name, names or indices; None means any atom outside ``of``.
    """

    def __init__(self, of: Any, other: Any = None) -> None:
        self.of, self.other = of, other

    def bind(self, sim: Simulation) -> None:
        n = sim.world.model.n_atoms
        self.mine = np.zeros(n, bool)
        self.mine[resolve_atoms(sim, self.of)] = True
        if self.other is None:
            self.theirs = ~self.mine
        else:
            self.theirs = np.zeros(n, bool)
            self.theirs[resolve_atoms(sim, self.other)] = True

    def read(self, frame: Frame) -> np.ndarray:
        c = frame.contacts
        if len(c) == 0:
            return frozen(np.zeros((0, 2), np.int64))
        i, k = c[:, 0], c[:, 1]
        fwd = self.mine[i] & self.theirs[k]
        back = self.mine[k] & self.theirs[i]
        out = np.vstack([c[fwd], c[back][:, ::-1]])
        return frozen(out)

    def __repr__(self) -> str:
        return f"Contacts({self.of!r}, {self.other!r})"


class Touching(Contacts):
    """(K,) bool: which atoms of ``of`` touch ``other`` now (a per-atom contact sensor)."""

    def bind(self, sim: Simulation) -> None:
        super().bind(sim)
        self.atoms = resolve_atoms(sim, self.of)
        self._pos_in = np.full(sim.world.model.n_atoms, -1, np.int64)
        self._pos_in[self.atoms] = np.arange(len(self.atoms))

    def read(self, frame: Frame) -> np.ndarray:
        out = np.zeros(len(self.atoms), bool)
        out[self._pos_in[super().read(frame)[:, 0]]] = True
        return frozen(out)


class BondStrain(Sensor):
    """(B,) strain ``|c_k - c_i| / r - 1`` of bonds: a touch or load sensor.

    ``of``: the bonds with both atoms in a component (those in force when bound), or ``bonds``:
    (B, 2) atom pairs, with desired distances taken from the world's bonds (or, for pairs not
    bonded, their distance at binding). Positive: stretched; negative: compressed.
    """

    def __init__(self, of: Any = None, bonds: Any = None) -> None:
        if (of is None) == (bonds is None):
            raise ModelError("BondStrain needs exactly one of of= (a component) or bonds= (pairs)")
        self.of, self.given = of, bonds

    def bind(self, sim: Simulation) -> None:
        w = sim.world
        cur, r = w.bonds, w.desired
        if self.of is not None:
            inside = np.zeros(w.model.n_atoms, bool)
            inside[resolve_atoms(sim, self.of)] = True
            keep = inside[cur[:, 0]] & inside[cur[:, 1]]
            self.pairs, self.r = cur[keep], r[keep]
        else:
            pairs = np.sort(np.asarray(self.given, np.int64).reshape(-1, 2), axis=1)
            lookup = {tuple(p): d for p, d in zip(cur.tolist(), r.tolist())}
            p0 = w.positions
            self.pairs = pairs
            self.r = np.array(
                [lookup.get(tuple(p), np.linalg.norm(p0[p[1]] - p0[p[0]])) for p in pairs.tolist()]
            )
        if np.any(self.r <= 0):
            raise ModelError("BondStrain needs bonds with a desired distance > 0")

    def read(self, frame: Frame) -> np.ndarray:
        p = frame.positions
        d = np.linalg.norm(p[self.pairs[:, 1]] - p[self.pairs[:, 0]], axis=1)
        return frozen(d / self.r - 1.0)


class Custom(Sensor):
    """Whatever ``fn(frame)`` returns, made read-only: an escape hatch for other readings."""

    def __init__(self, fn: Callable[[Frame], Any]) -> None:
        self.fn = fn

    def read(self, frame: Frame) -> np.ndarray:
        return frozen(np.array(self.fn(frame)))
