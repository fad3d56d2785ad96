"""Bond rules (which atoms of a component are bound, at what desired distance) and the checks of
values that components and their rules share, each error naming its key.

Rules, in index order within a component: ``"none"``; ``"all"`` (every atom bound to every other:
a rod); ``chain(k)`` (atoms up to ``k`` apart in index; ``cyclic=True`` wraps around);
``within(d)`` (atoms closer than ``d`` at round 0); ``pairs([[i, k], ...])``; ``clusters(k)``
(every pair within each run of ``k`` atoms: grains); ``stored()`` (an ``atoms`` part's own bonds).
Every rule takes ``desired``: one number, or one per pair for ``pairs``; by default each bond's
initial distance. :mod:`previs.scene` builds components with them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import SceneError
from .model import MAX_BONDS, available_memory

BOND_RULES = ("none", "all", "chain", "within", "pairs", "stored", "clusters")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


class _Key(str):
    """A label such as "component 'a': n" that knows the key it names, for ``SceneError.key``."""

    key: str

    def __new__(cls, where: str, key: str, label: str = "") -> _Key:
        out = super().__new__(cls, f"{where}: {label or key}")
        out.key = key
        return out


def _key_of(what: str) -> str | None:
    return what.key if isinstance(what, _Key) else None


def _vec(what: str, value: Any, length: int = 3) -> tuple[float, ...]:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be {length} numbers, got {value!r}", key=_key_of(what)) from None
    if a.shape != (length,) or not np.isfinite(a).all():
        raise SceneError(f"{what} must be {length} finite numbers, got {value!r}", key=_key_of(what))
    return tuple(float(x) for x in a)


def _vec3(what: str, value: Any) -> tuple[float, float, float]:
    x, y, z = _vec(what, value)
    return x, y, z


def _num(what: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SceneError(f"{what} must be a number, got {value!r}", key=_key_of(what))
    if not math.isfinite(float(value)):
        raise SceneError(f"{what} must be finite, got {value!r}", key=_key_of(what))
    return float(value)


def _int(what: str, value: Any, least: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise SceneError(f"{what} must be an integer, got {value!r}", key=_key_of(what))
    if int(value) < least:
        raise SceneError(f"{what} must be >= {least}, got {value}", key=_key_of(what))
    return int(value)


# --------------------------------------------------------------------------------------------
# Bond rules
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BondRule:
    """Which atoms of a component are bound, and at what desired distance.

    ``rule``: one of :data:`BOND_RULES`. ``k``: index reach of ``chain``; ``cyclic``: ``chain``
    wraps around (index distance ``min(|i-k|, n-|i-k|)``). ``distance``: the open bound of
    ``within`` (``0 < d < distance`` at round 0). ``pairs``: ``(B, 2)`` local indices of ``pairs``.
    ``desired``: ``None`` (initial distances), one number, or ``(B,)`` numbers for ``pairs``.
    ``stored``: the bonds saved with an ``atoms`` part (its file's bonds and desired distances).
    ``clusters``: every pair within each run of ``k`` consecutive atoms (grains: pairs, triples).
    """

    rule: str = "none"
    k: int = 1
    cyclic: bool = False
    distance: float = 2.0
    pairs: tuple[tuple[int, int], ...] = ()
    desired: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.rule not in BOND_RULES:
            raise SceneError(f"bond rule {self.rule!r} is not one of {', '.join(BOND_RULES)}")

    def local_pairs(self, pos: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray | None]:
        """``(B, 2)`` int64 local pairs ``i < k`` and ``(B,)`` desired distances (``None`` = initial)."""
        n = len(pos)
        if self.rule == "stored":
            raise SceneError(f"{where}: the 'stored' rule belongs to an 'atoms' part (its file's bonds)")
        if self.rule == "none":
            p = np.zeros((0, 2), np.int64)
        elif self.rule == "all":
            check_bonds(where, n * (n - 1) // 2)
            i, k = np.triu_indices(n, 1)
            p = np.stack([i, k], 1)
        elif self.rule == "chain":
            if self.k < 1:
                raise SceneError(f"{where}: chain reach k must be >= 1, got {self.k}", key="bonds")
            check_bonds(where, n * min(self.k, max(n - 1, 0)))
            p = chain_pairs(n, self.k, self.cyclic)
        elif self.rule == "clusters":
            if self.k < 1:
                raise SceneError(f"{where}: clusters size k must be >= 1, got {self.k}")
            if n % self.k:
                raise SceneError(f"{where}: {n} atoms do not make clusters of {self.k}")
            i, k = np.triu_indices(self.k, 1)
            base = np.arange(0, n, self.k)[:, None]
            p = np.stack([(base + i).ravel(), (base + k).ravel()], 1)
        elif self.rule == "within":
            if not self.distance > 0:
                raise SceneError(f"{where}: within distance must be > 0, got {self.distance}", key="bonds")
            p = pairs_within(pos, self.distance, where)
        else:
            try:
                p = np.asarray(self.pairs, dtype=np.int64).reshape(-1, 2)
            except (TypeError, ValueError, OverflowError):
                raise SceneError(f"{where}: pairs must be [i, k] pairs of atom indices below 2**63") from None
            bad = (p < 0) | (p >= n)
            if bad.any():
                row = int(np.argmax(bad.any(axis=1)))
                raise SceneError(
                    f"{where}: pair {row} {p[row].tolist()} names atom {int(p[bad][0])}, "
                    f"but the component has {n} atoms (0..{n - 1})",
                    key="bonds",
                )
            same = p[:, 0] == p[:, 1]
            if same.any():
                raise SceneError(
                    f"{where}: pair {int(np.argmax(same))} binds atom {int(p[same][0, 0])} to itself",
                    key="bonds",
                )
        p = p.astype(np.int64).reshape(-1, 2)
        if self.desired is None:
            return p, None
        r = np.asarray(self.desired, dtype=float)
        if r.ndim == 0:
            return p, np.full(len(p), float(r))
        if self.rule != "pairs" or r.shape != (len(p),):
            raise SceneError(
                f"{where}: desired must be one number, or one per pair of a 'pairs' rule "
                f"({len(p)}), got {len(r)} numbers",
                key="bonds",
            )
        return p, r


def _lex(p: np.ndarray) -> np.ndarray:
    """Pairs ``(B, 2)`` with i < k, unique, in lexicographic order (as ``np.triu_indices``)."""
    if len(p) == 0:
        return np.zeros((0, 2), np.int64)
    p = np.sort(p, axis=1).astype(np.int64)
    n = int(p.max()) + 1
    key = np.sort(p[:, 0] * n + p[:, 1])
    key = key[np.r_[True, key[1:] != key[:-1]]]
    return np.stack([key // n, key % n], 1)


def chain_pairs(n: int, k: int, cyclic: bool = False) -> np.ndarray:
    """``(B, 2)`` pairs ``i < j`` at most ``k`` apart in index (``cyclic``: around a ring of n)."""
    idx = np.arange(n, dtype=np.int64)
    parts = []
    for d in range(1, min(k, n - 1) + 1):
        if cyclic:
            parts.append(np.stack([idx, (idx + d) % n], 1))
        else:
            parts.append(np.stack([idx[: n - d], idx[d:]], 1))
    return _lex(np.vstack(parts)) if parts else np.zeros((0, 2), np.int64)


_HALF = [
    (dx, dy, dz) for dz in (-1, 0, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dz, dy, dx) >= (0, 0, 0)
]


def check_bonds(where: str, b: int) -> None:
    """Refuse ``b`` bonds (24 bytes each, a few times over while built) past the memory available."""
    mem = available_memory()
    if b > MAX_BONDS or (mem is not None and b * 96 > mem):
        raise SceneError(
            f"{where}: {b:,} bonds would need about {b * 96 / 1e9:.3g} GB of memory; previs takes at most "
            f"{MAX_BONDS:,} bonds" + (f" and {mem / 1e9:.3g} GB are available" if mem is not None else "")
        )


def pairs_within(pos: np.ndarray, distance: float, where: str = "within") -> np.ndarray:
    """``(B, 2)`` pairs ``i < k`` with ``0 < |c_k - c_i| < distance``, in lexicographic order.

    A cell list (cells of side ``distance``), so large lattices build in O(N) memory and time; the
    same distance formula as a brute-force check, so both give the same pairs."""
    pos = np.asarray(pos, float)
    n = len(pos)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    c = np.floor((pos - pos.min(axis=0)) / distance).astype(np.int64) + 1
    dims = c.max(axis=0) + 2
    key = (c[:, 2] * dims[1] + c[:, 1]) * dims[0] + c[:, 0]
    order = np.argsort(key, kind="stable")
    cells, starts, counts = np.unique(key[order], return_index=True, return_counts=True)
    candidates = 0
    for dx, dy, dz in _HALF:  # the candidate pairs, counted before any is made
        nk = cells + (dz * dims[1] + dy) * dims[0] + dx
        j = np.minimum(np.searchsorted(cells, nk), len(cells) - 1)
        ok = cells[j] == nk
        candidates += int((counts[ok] * counts[j[ok]]).sum())
    check_bonds(where, candidates // 2)
    out = []
    for dx, dy, dz in _HALF:
        nk = cells + (dz * dims[1] + dy) * dims[0] + dx
        j = np.minimum(np.searchsorted(cells, nk), len(cells) - 1)
        ok = cells[j] == nk
        a, b = np.nonzero(ok)[0], j[ok]
        tot = counts[a] * counts[b]
        if tot.sum() == 0:
            continue
        rep = np.repeat(np.arange(len(a)), tot)
        within_cell = np.arange(int(tot.sum())) - np.repeat(np.cumsum(tot) - tot, tot)
        cb = counts[b][rep]
        i = order[starts[a][rep] + within_cell // cb]
        k = order[starts[b][rep] + within_cell % cb]
        if (dx, dy, dz) == (0, 0, 0):
            keep = i < k
            i, k = i[keep], k[keep]
        i, k = np.minimum(i, k), np.maximum(i, k)
        d = np.linalg.norm(pos[k] - pos[i], axis=1)
        sel = (d > 0) & (d < distance)
        out.append(np.stack([i[sel], k[sel]], 1))
    return _lex(np.vstack(out)) if out else np.zeros((0, 2), np.int64)


def none() -> BondRule:
    """No bonds."""
    return BondRule("none")


def all_pairs(desired: float | None = None) -> BondRule:
    """Every atom bound to every other atom of the component (a rod)."""
    return BondRule("all", desired=desired)


def chain(k: int = 1, *, cyclic: bool = False, desired: float | None = None) -> BondRule:
    """Atoms up to ``k`` apart in index (``cyclic``: around a ring)."""
    return BondRule("chain", k=int(k), cyclic=bool(cyclic), desired=desired)


def within(distance: float = 2.0, *, desired: float | None = None) -> BondRule:
    """Atoms ``0 < d < distance`` apart at round 0 (the paper's planes: ``distance = 2``)."""
    return BondRule("within", distance=float(distance), desired=desired)


def clusters(k: int, *, desired: float | None = None) -> BondRule:
    """Every pair within each run of ``k`` consecutive atoms: the bonds of grains of ``k`` atoms."""
    return BondRule("clusters", k=k, desired=desired)


def stored() -> BondRule:
    """The bonds saved with an ``atoms`` part, with their desired distances (its default)."""
    return BondRule("stored")


def pairs(pairs: Any, desired: Any = None) -> BondRule:
    """An explicit list of local index pairs ``(B, 2)``; ``desired``: one number or ``(B,)``."""
    p = tuple((int(a), int(b)) for a, b in np.asarray(pairs, dtype=np.int64).reshape(-1, 2).tolist())
    if desired is not None and np.ndim(desired) > 0:
        desired = tuple(float(x) for x in np.asarray(desired, dtype=float).ravel())
    elif desired is not None:
        desired = float(desired)
    return BondRule("pairs", pairs=p, desired=desired)


def _rules(bonds: Any) -> tuple[BondRule, ...]:
    """``bonds`` as given by a user: a rule, a rule name, or a list of rules."""
    if bonds is None:
        return ()
    if isinstance(bonds, BondRule):
        return (bonds,)
    if isinstance(bonds, str):
        makers = {"none": none, "all": all_pairs, "chain": chain, "within": within, "stored": stored}
        if bonds not in makers:
            raise SceneError(f"bond rule {bonds!r} is not one of {', '.join(makers)} (or a BondRule)")
        return (makers[bonds](),)
    if isinstance(bonds, Iterable):
        out: list[BondRule] = []
        for b in bonds:
            out.extend(_rules(b))
        return tuple(out)
    raise SceneError(f"bonds must be a rule name, a BondRule or a list of them, got {bonds!r}")
