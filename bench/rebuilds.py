"""How often a workload's collision list must be rebuilt: the engine's rule against the fewest.

The engine rebuilds a Verlet list of skin ``s`` when the two largest displacements since its build
add up to ``s`` (``Neighbours::stale``). That is the least a bound on each atom's own displacement
can do, but pairs come into contact far more rarely: this counts, on the workload's own
trajectory, the rebuilds of

- ``rule``: the engine's rule, from the positions of every round (what the engine does; its own
  count, from the profile, is printed beside it);
- ``suspects``: a per-atom rule (built and measured in the eleventh pass, docs/log/pass-11.md, not
  kept): the list stands while every atom displaced by more than ``0.499 s`` has all its contacts
  listed, up to one such atom in ten and a largest displacement below ``0.998 s``;
- ``fewest``: a rebuild only in a round that has a pair in contact that is not listed (an oracle:
  finding that out costs a search of every pair, which is what the list is there to avoid).

Pairs are found by the engine's own contact search (``Model.contacts``, pairs closer than 2 that
may collide), on positions scaled by ``2 / (2 + s)`` for the list itself.

    .venv/bin/python bench/rebuilds.py --workload fluid-10648 --skins 0.6,1.0
"""

from __future__ import annotations

import argparse

import numpy as np

import previs
from previs import workloads


def pair_keys(model: previs.Model, pos: np.ndarray, n: int) -> np.ndarray:
    c = model.contacts(pos).astype(np.int64)
    return np.sort(c[:, 0] * n + c[:, 1])


class Lists:
    """The builds one rule makes along a trajectory: the positions at its last build, and (for the
    rules that look at pairs) the pairs it listed then, as sorted keys ``i * n + k``."""

    def __init__(self, model: previs.Model, x: np.ndarray, skin: float, pairs: bool) -> None:
        self.model, self.skin, self.pairs, self.builds = model, skin, pairs, 0
        self.build(x, count=False)

    def build(self, x: np.ndarray, count: bool = True) -> None:
        self.ref, self.builds = x, self.builds + count
        if self.pairs:
            self.listed = pair_keys(self.model, x * (2.0 / (2.0 + self.skin)), len(x))

    def displacements(self, x: np.ndarray) -> np.ndarray:
        return np.sqrt(((x - self.ref) ** 2).sum(1))

    def unlisted(self, c: np.ndarray, n: int) -> bool:
        return not np.isin(c[:, 0] * n + c[:, 1], self.listed, assume_unique=True).all()


def count(model: previs.Model, world: previs.World, rounds: int, skin: float) -> dict[str, int]:
    """Step ``world`` through ``rounds`` rounds and count each rule's builds on its positions."""
    x = world.positions.copy()
    n = len(x)
    rule, suspects, fewest = (Lists(model, x, skin, pairs) for pairs in (False, True, True))
    for _ in range(rounds):
        world.step(1)
        x = world.positions.copy()
        contacts = model.contacts(x).astype(np.int64)
        # The engine's rule: the two largest displacements since the build.
        if np.partition(rule.displacements(x), -2)[-2:].sum() >= 0.999 * skin:
            rule.build(x)
        # The per-atom rule: the contacts of the atoms displaced by more than 0.499 skins.
        d = suspects.displacements(x)
        fast = d > 0.499 * skin
        if d.max() >= 0.998 * skin or 10 * fast.sum() > n:
            suspects.build(x)
        elif suspects.unlisted(contacts[fast[contacts[:, 0]] | fast[contacts[:, 1]]], n):
            suspects.build(x)
        # The fewest: a build only where a pair in contact is not listed.
        if fewest.unlisted(contacts, n):
            fewest.build(x)
    return {"rule": rule.builds, "suspects": suspects.builds, "fewest": fewest.builds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workload", default="fluid-10648")
    ap.add_argument("--skins", default="0.6,0.8,1.0")
    args = ap.parse_args()
    w = workloads.build(args.workload)
    model = w.model()
    for skin in (float(s) for s in args.skins.split(",")):
        world = previs.World(model)
        world._w.set_skin(skin)
        world._w.set_profiling(True)
        c = count(model, world, w.rounds, skin)
        engine = world._w.profile()["rebuilds"]
        print(
            f"{args.workload}, skin {skin}, {w.rounds} rounds: rebuilds by the engine {engine},"
            f" by its rule {c['rule']}, by the per-atom suspects {c['suspects']}, fewest {c['fewest']}",
            flush=True,
        )


if __name__ == "__main__":
    main()
