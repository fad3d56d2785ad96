"""The engine's Python face: :class:`Model` (immutable) and :class:`World` (state and rounds).

Units are the paper's: lengths in atom radii (contact at distance 2), time in rounds, impulses in
velocity per round. One round is ``j = sum of forces at round n; v += j; c += tau * v``.

This module checks shapes and types and turns them into the exact arrays the Rust core takes; the
core checks values (indices, finiteness, duplicates, rules, stability). Both raise
:class:`previs.ModelError` with a message naming the array and the atom, bond or component.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from . import _core
from .errors import ModelError

__all__ = [
    "Model",
    "World",
    "MAX_ATOMS",
    "MAX_BONDS",
    "MAX_COORD",
    "MAX_COMPONENTS",
    "MAX_THREADS",
    "check_atoms",
]

# Limits: inputs past them are refused before anything is allocated, with the number they would
# need, instead of exhausting memory or aborting the interpreter (docs/security.md).
MAX_ATOMS = 10**8  # atoms in one model, whatever the memory
MAX_COMPONENTS = 2**20  # component indices (groups) and n_groups
MAX_THREADS = max(256, 4 * (os.cpu_count() or 1))
MAX_BONDS = 10**9  # bonds a scene may make
MAX_COORD = 1e12  # |coordinate| of an atom, in atom radii: past it a round calls the state a runaway
MAX_INDEX = 2**62  # any other integer handed to the core (a self-collision gap)
# What a model and its world take per atom at most, by measurement (a block with within(2) bonds:
# 13 bonds an atom, its positions, velocities and the scene's intermediate arrays, about 1.2 kB).
BYTES_PER_ATOM = 2048


def available_memory() -> int | None:
    """Bytes of memory available now (None where the system does not say)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def check_atoms(where: str, n: int, error: type[ModelError] = ModelError) -> None:
    """Refuse ``n`` atoms past :data:`MAX_ATOMS` or the memory available, before allocating."""
    if n > MAX_ATOMS:
        raise error(f"{where}: {n:,} atoms is more than previs takes ({MAX_ATOMS:,} atoms in one model)")
    mem = available_memory()
    if mem is not None and n * BYTES_PER_ATOM > mem:
        raise error(
            f"{where}: {n:,} atoms would need about {n * BYTES_PER_ATOM / 1e9:.3g} GB of memory, "
            f"more than the {mem / 1e9:.3g} GB available"
        )


def _bounded(name: str, value: Any, least: int, most: int) -> int:
    """An integer argument within ``least..most`` (inclusive), refused with its name otherwise."""
    if isinstance(value, bool):
        raise ModelError(f"{name} must be an integer, got {value!r}")
    try:
        v = int(value)
        if v != value:
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{name} must be an integer, got {value!r}") from None
    if v < least:
        raise ModelError(f"{name} must be >= {least}, got {v}")
    if v > most:
        raise ModelError(f"{name} must be <= {most:,}, got {v:,}")
    return v


def _check_shape(name: str, a: np.ndarray, shape: tuple[int | None, ...]) -> None:
    if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
        dims = ", ".join("N" if s is None else str(s) for s in shape)
        want = f"({dims},)" if len(shape) == 1 else f"({dims})"
        raise ModelError(f"{name} must have shape {want}, got {a.shape}")


def _array(name: str, value: Any) -> np.ndarray:
    """``np.asarray(value)``, a ragged or otherwise unreadable value refused with its name."""
    try:
        return np.asarray(value)
    except Exception as e:  # ragged lists, integers past 64 bits and the like
        raise ModelError(f"{name} cannot be read as an array: {e}") from None


def _real(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a C-contiguous float64 array of ``shape`` (None = any length)."""
    try:
        a = np.asarray(value)
    except Exception as e:  # ragged lists and the like
        raise ModelError(f"{name} cannot be read as an array: {e}") from None
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise ModelError(f"{name} must hold real numbers, got dtype {a.dtype}")
    if np.issubdtype(a.dtype, np.complexfloating):
        raise ModelError(f"{name} must hold real numbers, got complex dtype {a.dtype}")
    _check_shape(name, a, shape)
    return np.asarray(a, dtype=np.float64, order="C")


def _ints(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as e:  # ragged lists, integers past 64 bits
        raise ModelError(f"{name} cannot be read as an array of indices: {e}") from None
    if a.dtype == object:
        raise ModelError(f"{name} must hold integer atom or component indices (below 2**63)")
    if a.size == 0:
        try:
            a = a.reshape([0 if s is None else s for s in shape])
        except ValueError:  # empty, where entries are needed (groups=[] for three atoms)
            _check_shape(name, a, shape)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or a.size == 0):
        if (
            np.issubdtype(a.dtype, np.floating)
            and np.all(np.isfinite(a))
            and np.all(a == np.round(a))
            and np.all(np.abs(a) < 2.0**63)
        ):
            a = a.astype(np.int64)
        else:
            raise ModelError(f"{name} must hold integer atom or component indices, got dtype {a.dtype}")
    _check_shape(name, a, shape)
    return np.ascontiguousarray(a, dtype=np.int64)


def _per_atom(name: str, value: Any, n: int, default: float) -> np.ndarray:
    """A scalar, or one value per atom: ``(n,)`` float64."""
    if value is None:
        return np.full(n, default)
    a = _array(name, value)
    if a.ndim == 0:
        return np.full(n, float(_real(name, a, ())))
    return _real(name, a, (n,))


def _per_atom3(name: str, value: Any, n: int) -> np.ndarray:
    """None, one (3,) vector for every atom, or ``(n, 3)``."""
    if value is None:
        return np.zeros((n, 3))
    a = _array(name, value)
    if a.ndim == 1:
        return np.tile(_real(name, a, (3,)), (n, 1))
    return _real(name, a, (n, 3))


def _mask(name: str, value: Any, n: int) -> np.ndarray:
    """A boolean mask ``(n,)`` or a list of atom indices -> ``(n,)`` bool."""
    if value is None:
        return np.zeros(n, bool)
    a = _array(name, value)
    if a.dtype == bool:
        if a.shape != (n,):
            raise ModelError(f"{name} as a mask must have shape ({n},), got {a.shape}")
        return np.ascontiguousarray(a)
    idx = _ints(name, a, (None,))
    bad = (idx < 0) | (idx >= n)
    if bad.any():
        raise ModelError(f"{name} names atom {int(idx[bad][0])}, but the model has {n} atoms (0..{n})")
    m = np.zeros(n, bool)
    m[idx] = True
    return m


class Model:
    """An immutable atomic model: atoms, bonds, collision rules and forces.

    Parameters
    ----------
    positions : (N, 3) array of float
        Initial centres, in atom radii.
    tau : float
        Time step, ``> 0``. Checked against the bonds' stiffness unless ``check_stability=False``
        (then :class:`StabilityError` reports the largest stable value).
    velocities : (N, 3) array, optional
        Initial velocities (default: at rest).
    bonds : (B, 2) array of int, optional
        Bonded atom pairs, each pair once.
    desired : (B,) array of float, optional
        Desired distance of each bond, ``>= 0``; default: the pair's initial distance.
    groups : (N,) array of int, optional
        Component of each atom, ``0..G-1`` (default: all in component 0).
    n_groups : int, optional
        Number of components G (default: one more than the largest in ``groups``).
    collide : iterable of (int, int)
        Component pairs whose atoms may collide; ``(g, g)`` lets every atom of g collide with every
        other atom of g.
    self_collide : mapping {component: gap}
        Within component g, atoms collide iff their indices within g differ by at least ``gap``
        (the paper's strings: ``{g: 8}``).
    damping : float or (N,) array
        Damping coefficient ``m`` in [0, 1]; the force is ``-m v``.
    gravity : (3,) or (N, 3) array
        Constant impulse per round on every atom (a (3,) vector) or on each atom.
    held : (N,) bool mask or list of atom indices
        Held atoms keep their velocity: every impulse on them is cancelled (the paper's
        inelastic surface). Held from rest, they never move.
    friction : iterable of (int, int, float)
        Coulomb friction ``(a, b, mu)`` between components a and b (``(g, g)``: within g), each a
        pair that may collide, ``mu`` finite and ``>= 0`` (default: none, the paper's model). The
        law, its derivation and its limits: ``docs/grasping.md``.
    """

    def __init__(
        self,
        positions: Any,
        *,
        tau: float,
        velocities: Any = None,
        bonds: Any = None,
        desired: Any = None,
        groups: Any = None,
        n_groups: int | None = None,
        collide: Iterable[tuple[int, int]] = (),
        self_collide: Mapping[int, int] | None = None,
        damping: Any = None,
        gravity: Any = None,
        held: Any = None,
        check_stability: bool = True,
        friction: Iterable[tuple[int, int, float]] = (),
    ) -> None:
        pos = _real("positions", positions, (None, 3))
        n = len(pos)
        check_atoms("positions", n)
        far = np.isfinite(pos) & (np.abs(pos) > MAX_COORD)
        if far.any():
            at = int(np.flatnonzero(far.any(axis=1))[0])
            raise ModelError(
                f"positions of atom {at} is {pos[at].tolist()}: previs takes coordinates within "
                f"+-{MAX_COORD:g} atom radii"
            )
        vel = np.zeros((n, 3)) if velocities is None else _real("velocities", velocities, (n, 3))
        try:
            tau = float(tau)
        except (TypeError, ValueError):
            raise ModelError(f"tau must be a number, got {tau!r}") from None
        b = _ints("bonds", np.zeros((0, 2), np.int64) if bonds is None else bonds, (None, 2))
        r = None if desired is None else _real("desired", desired, (len(b),))
        g = np.zeros(n, np.int64) if groups is None else _ints("groups", groups, (n,))
        if len(g) and int(g.max()) >= MAX_COMPONENTS:  # the core checks the negative ones
            at = int(np.argmax(g))
            raise ModelError(
                f"atom {at} is in component {int(g[at]):,}; previs takes components 0..{MAX_COMPONENTS - 1:,}"
            )
        n_groups = 0 if n_groups is None else _bounded("n_groups", n_groups, 0, MAX_COMPONENTS)
        pairs: list[tuple[int, int]] = []
        for row, p in enumerate(collide):
            try:
                a, c = p
            except (TypeError, ValueError):
                raise ModelError(
                    f"collide entry {row} must be a pair of component indices, got {p!r}"
                ) from None
            where = f"collide entry {row}"
            pairs.append(
                (
                    _bounded(where, a, -MAX_COMPONENTS, MAX_COMPONENTS),
                    _bounded(where, c, -MAX_COMPONENTS, MAX_COMPONENTS),
                )
            )
        gaps = []
        for comp, gap in dict(self_collide or {}).items():
            where = f"self_collide {comp!r}: {gap!r}"
            gaps.append(
                (_bounded(f"{where}: component", comp, 0, MAX_COMPONENTS), _bounded(where, gap, 0, MAX_INDEX))
            )
        mus = []
        for row, f in enumerate(friction):
            try:
                a, c, mu = f
                mus.append(
                    (
                        _bounded(f"friction entry {row}", a, 0, MAX_COMPONENTS),
                        _bounded(f"friction entry {row}", c, 0, MAX_COMPONENTS),
                        float(mu),
                    )
                )
            except (TypeError, ValueError):
                raise ModelError(
                    f"friction entry {row} must be (component, component, mu), got {f!r}"
                ) from None
        self._m = _core.Model(
            pos, vel, tau, b, r, g, n_groups, pairs, gaps,
            _per_atom("damping", damping, n, 0.0), _per_atom3("gravity", gravity, n),
            _mask("held", held, n), bool(check_stability), mus,
        )  # fmt: skip

    n_atoms = property(lambda self: self._m.n_atoms, doc="Number of atoms N.")
    n_bonds = property(lambda self: self._m.n_bonds, doc="Number of bonds B.")
    n_groups = property(lambda self: self._m.n_groups, doc="Number of components G.")
    tau = property(lambda self: self._m.tau, doc="The time step.")
    bonds = property(lambda self: self._m.bonds, doc="(B, 2) int64 bonded pairs, i < k.")
    desired = property(lambda self: self._m.desired, doc="(B,) float64 desired distances.")
    positions = property(lambda self: self._m.initial_positions, doc="(N, 3) positions at round 0.")
    velocities = property(lambda self: self._m.initial_velocities, doc="(N, 3) velocities at round 0.")
    groups = property(lambda self: self._m.groups, doc="(N,) int64 component of each atom.")
    damping = property(lambda self: self._m.damping, doc="(N,) damping coefficients.")
    gravity = property(lambda self: self._m.gravity, doc="(N, 3) constant impulse per round.")
    held = property(lambda self: self._m.held, doc="(N,) bool held atoms.")

    def friction(self, a: int, b: int) -> float:
        """The friction coefficient between components ``a`` and ``b`` (0.0: none)."""
        return self._m.friction(int(a), int(b))

    def may_collide(self, i: int, k: int) -> bool:
        """Whether atoms ``i`` and ``k`` may collide under the model's rules."""
        return self._m.may_collide(int(i), int(k))

    def stability(self) -> dict:
        """The bond graph's stability: ``max_tau`` (power iteration, 4 / lambda_max),
        ``gershgorin_tau`` (a safe lower bound), ``lambda`` and the ``atom`` of the stiffest mode."""
        return self._m.stability()

    def contacts(self, positions: Any | None = None) -> np.ndarray:
        """(P, 2) int64 pairs ``i < k`` that may collide and are closer than 2 (default: at round 0)."""
        p = self.positions if positions is None else _real("positions", positions, (self.n_atoms, 3))
        return self._m.contacts(p)

    def __repr__(self) -> str:
        return (
            f"Model({self.n_atoms} atoms, {self.n_bonds} bonds, {self.n_groups} components, tau={self.tau})"
        )


class World:
    """The state of a :class:`Model` and the rounds that advance it.

    ``threads``: worker threads for the rounds; by default 1 below 1,024 atoms (two blocks of 512:
    a smaller model cannot be split, and a parallel region stalls on a busy machine) and every core
    above, where each round runs on them or on one thread alone, whichever the world's timed
    rounds say is faster now (on a busy machine one thread can be). A count given is used for every
    round. Results are bit-identical for any thread count.
    """

    def __init__(self, model: Model, threads: int | None = None) -> None:
        if not isinstance(model, Model):
            raise ModelError(f"World needs a previs.Model, got {type(model).__name__}")
        if threads is not None:
            threads = _bounded("threads", threads, 1, MAX_THREADS)
        self.model = model
        self._w = _core.World(model._m, threads)

    round = property(lambda self: self._w.round, doc="Rounds computed since round 0.")
    threads = property(lambda self: self._w.threads, doc="Threads the rounds run on.")
    serial_rounds = property(
        lambda self: self._w.serial_rounds,
        doc="Rounds run on one thread alone (default threads): where it measured faster than the pool, "
        "and the probes that measured it.",
    )

    def step(self, rounds: int = 1) -> int:
        """Compute ``rounds`` rounds (GIL released; Ctrl-C stops between slices of ~50 ms, leaving a
        consistent state). Raises :class:`RunawayError` naming the round and atoms if the state
        becomes non-finite or explodes; the last good round is kept. Returns the rounds done."""
        rounds = int(rounds)
        if rounds < 0:
            raise ModelError(f"rounds must be >= 0, got {rounds}")
        return self._w.step(rounds)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) float64: a copy of the positions at the current round."""
        return self._w.positions

    @positions.setter
    def positions(self, value: Any) -> None:
        self._w.set_positions(self._finite("positions", value))

    @property
    def velocities(self) -> np.ndarray:
        """(N, 3) float64: a copy of the velocities at the current round."""
        return self._w.velocities

    @velocities.setter
    def velocities(self, value: Any) -> None:
        self._w.set_velocities(self._finite("velocities", value))

    def _finite(self, name: str, value: Any) -> np.ndarray:
        a = _real(name, value, (self.model.n_atoms, 3))
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ModelError(f"{name} of atom {int(np.argmax(bad))} is not finite")
        return a

    def state(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(positions, velocities, round)``: everything needed to continue later."""
        return self.positions, self.velocities, self.round

    def set_state(self, positions: Any, velocities: Any, round: int) -> None:
        """Restore a state from :meth:`state`; the run then continues bit-identically."""
        self.positions = positions
        self.velocities = velocities
        self._w.set_round(int(round))

    def reset(self) -> None:
        """Back to round 0 of the model."""
        self._w.reset()

    def add_impulse(self, atoms: Any, impulse: Any) -> None:
        """Add an impulse to ``atoms`` (an index or (K,) indices) in the next round only.

        ``impulse`` is (3,) for all of them or (K, 3). Held atoms ignore it (their impulse is
        cancelled). Calls add up until the next round.
        """
        idx = _ints("atoms", np.atleast_1d(atoms), (None,))
        n = self.model.n_atoms
        bad = (idx < 0) | (idx >= n)
        if bad.any():
            raise ModelError(f"atoms names atom {int(idx[bad][0])}, but the model has {n} atoms (0..{n})")
        j = np.asarray(impulse, float)
        j = (
            np.tile(_real("impulse", j, (3,)), (len(idx), 1))
            if j.ndim == 1
            else _real("impulse", j, (len(idx), 3))
        )
        if not np.isfinite(j).all():
            raise ModelError("impulse is not finite")
        self._w.add_impulse(idx, j)

    @property
    def bonds(self) -> np.ndarray:
        """(B, 2) int64 bonds now in force, ``i < k`` (they change with :meth:`set_bonds`)."""
        return self._w.bonds

    @property
    def desired(self) -> np.ndarray:
        """(B,) float64 desired distances of :attr:`bonds`."""
        return self._w.desired

    def set_bonds(self, bonds: Any, desired: Any = None) -> None:
        """Replace every bond, from the next round on (grip, release, weld, tear).

        ``bonds`` (B, 2) atom pairs; ``desired`` (B,) distances, default: the current distances.
        Raises :class:`ModelError` on bad pairs (the bonds stay as they were).
        """
        b = _ints("bonds", np.zeros((0, 2), np.int64) if bonds is None else bonds, (None, 2))
        r = None if desired is None else _real("desired", desired, (len(b),))
        self._w.set_bonds(b, r)

    def add_bonds(self, bonds: Any, desired: Any = None) -> None:
        """Add bonds (B, 2); desired distances default to the current distances."""
        new = _ints("bonds", bonds, (None, 2))
        if desired is None:
            p = self.positions
            bad = (new < 0) | (new >= len(p))
            if bad.any():
                n = len(p)
                raise ModelError(f"bonds names atom {int(new[bad][0])}, but the model has {n} atoms (0..{n})")
            desired = np.linalg.norm(p[new[:, 1]] - p[new[:, 0]], axis=1)
        r = _real("desired", desired, (len(new),))
        self.set_bonds(np.vstack([self.bonds, new]), np.concatenate([self.desired, r]))

    def remove_bonds(self, bonds: Any) -> int:
        """Remove the given pairs (either order) if bonded; returns how many were removed."""
        gone = np.sort(_ints("bonds", bonds, (None, 2)), axis=1)  # (P, 2) int64, i <= k
        cur = self.bonds  # (B, 2), i < k
        n = max(self.model.n_atoms, 1)
        gone = gone[((gone >= 0) & (gone < n)).all(axis=1)]  # a pair of no atoms is not bonded
        # One key per pair, in numpy rather than a Python loop (models have millions of bonds).
        keep = ~np.isin(cur[:, 0] * n + cur[:, 1], gone[:, 0] * n + gone[:, 1])
        self.set_bonds(cur[keep], self.desired[keep])
        return int((~keep).sum())

    def energy(self) -> dict:
        """docs/model.md's ``H`` at the current round and its parts: ``kinetic`` (tau/2 sum |v|^2),
        ``bond``, ``collision``, ``gravity`` (-sum g.c) and ``total``."""
        return self._w.energy()

    def momentum(self) -> np.ndarray:
        """(3,) total momentum, sum of v (unit masses)."""
        return self._w.momentum()

    def contacts(self) -> np.ndarray:
        """(P, 2) int64 pairs ``i < k`` colliding at the current round."""
        return self._w.contacts()

    def __repr__(self) -> str:
        return f"World({self.model!r}, round={self.round}, threads={self.threads})"
