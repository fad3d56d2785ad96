"""What the view, the figures, the plots and the exports show: a scene to simulate, or a recorded
trajectory, behind one interface.

:func:`open_source` takes a scene file (``.toml``), a trajectory (``.gsd``) or a built
:class:`~previs.simulation.Simulation` and gives a :class:`Source`: the model's components, bonds
and gravity, and the state at any round (:meth:`Source.at`), simulated on demand or read from the
file. No drawing here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PrevisError
from ..model import World
from ..simulation import Simulation

__all__ = ["Source", "State", "open_source", "parse_rounds"]


@dataclass
class State:
    """One round: ``positions``/``velocities`` (N, 3) float64 (velocities None if unknown)."""

    round: int
    positions: np.ndarray
    velocities: np.ndarray | None


class Source:
    """A model to show. ``names``: component -> atom indices; ``groups`` (N,) int64; ``bonds``
    (B, 2) int64 and ``desired`` (B,) float64; ``gravity`` (N, 3) or None; ``tau``; ``label``;
    ``held`` (N,) bool, or None where it is not known (a trajectory without its scene).

    ``sim`` is the simulation of a scene (None for a trajectory without its scene); ``traj`` the
    trajectory, if one was opened. :meth:`at` gives the state at a round; :attr:`rounds` lists the
    recorded rounds of a trajectory (None for a scene: any round can be computed).
    """

    def __init__(
        self,
        *,
        label: str,
        names: Mapping[str, np.ndarray],
        groups: np.ndarray,
        bonds: np.ndarray,
        desired: np.ndarray,
        gravity: np.ndarray | None,
        tau: float | None,
        sim: Simulation | None = None,
        traj=None,
        scene=None,
        default_rounds: int = 1000,
        held: np.ndarray | None = None,
    ) -> None:
        self.label = label
        self.names = {k: np.asarray(v, np.int64) for k, v in names.items()}
        self.groups = np.asarray(groups, np.int64)
        self.bonds = np.asarray(bonds, np.int64).reshape(-1, 2)
        self.desired = np.asarray(desired, float)
        self.gravity = gravity
        self.tau = tau
        self.sim = sim
        self.traj = traj
        self.scene = scene
        self.default_rounds = int(default_rounds)
        self.held = None if held is None else np.asarray(held, bool)

    @property
    def n_atoms(self) -> int:
        return len(self.groups)

    @property
    def rounds(self) -> np.ndarray | None:
        return None if self.traj is None else np.asarray(self.traj.rounds, np.int64)

    @property
    def recorded(self) -> bool:
        return self.traj is not None

    def fresh_simulation(self) -> Simulation:
        """A new simulation of the scene at round 0 (for a live view of it)."""
        if self.scene is not None:
            return self.scene.simulation()
        if self.sim is not None:
            self.sim.world.reset()
            return self.sim
        raise PrevisError(f"{self.label}: a trajectory without its scene cannot be simulated")

    def at(self, rounds: Sequence[int]) -> list[State]:
        """States at ``rounds`` (ascending). A scene is simulated from round 0 (each call starts
        over); a trajectory gives its frame of that round, and fails naming the nearest recorded
        rounds if it has none."""
        rounds = [int(r) for r in rounds]
        if any(b < a for a, b in zip(rounds, rounds[1:])):
            raise PrevisError(f"rounds must be ascending, got {rounds}")
        if self.traj is not None:
            rec = np.asarray(self.traj.rounds, np.int64)
            out = []
            for r in rounds:
                hit = np.nonzero(rec == r)[0]
                if not len(hit):
                    near = ", ".join(map(str, sorted(rec[np.argsort(np.abs(rec - r))[:2]])))
                    raise PrevisError(f"{self.label} has no frame of round {r} (nearest: {near})")
                f = int(hit[0])
                out.append(State(r, self.traj.positions(f), self.traj.velocities(f)))
            return out
        sim = self.fresh_simulation()
        w = sim.world
        out = []
        for r in rounds:
            if r > w.round:
                sim.run(r - w.round)
            out.append(State(w.round, w.positions, w.velocities))
        return out

    def frames(self, every: int, last: int | None = None):
        """Yield states every ``every`` rounds from 0 to ``last`` (a trajectory: its frames whose
        round is a multiple of ``every``, up to ``last``)."""
        if self.traj is not None:
            for f, r in enumerate(np.asarray(self.traj.rounds, np.int64)):
                if (last is None or r <= last) and r % every == 0:
                    yield State(int(r), self.traj.positions(f), self.traj.velocities(f))
            return
        last = self.default_rounds if last is None else int(last)
        sim = self.fresh_simulation()
        w = sim.world
        while True:
            yield State(w.round, w.positions, w.velocities)
            if w.round + every > last:
                break
            sim.run(every)

    def frame_count(self, every: int, last: int | None = None) -> int:
        """How many states :meth:`frames` yields."""
        if self.traj is not None:
            r = np.asarray(self.traj.rounds, np.int64)
            keep = r % every == 0
            if last is not None:
                keep &= r <= last
            return int(keep.sum())
        last = self.default_rounds if last is None else int(last)
        return last // every + 1

    def world_for_diagnostics(self) -> World | None:
        """A world of the model, to evaluate energy at recorded states (None without the scene)."""
        if self.scene is not None:
            return self.scene.simulation().world
        if self.sim is not None:
            return self.sim.world
        return None


def _from_scene(scene, label: str) -> Source:
    sim = scene.simulation()
    m = sim.world.model
    return Source(
        label=label,
        names=sim.names,
        groups=m.groups,
        bonds=m.bonds,
        desired=m.desired,
        gravity=m.gravity,
        tau=m.tau,
        sim=sim,
        scene=scene,
        default_rounds=scene.rounds,
        held=m.held,
    )


def open_source(target, label: str | None = None) -> Source:
    """A :class:`Source` for a scene file, a ``.gsd`` trajectory or a Simulation."""
    if isinstance(target, Simulation):
        m = target.world.model
        return Source(
            label=label or "model",
            names=target.names,
            groups=m.groups,
            bonds=target.world.bonds,
            desired=target.world.desired,
            gravity=m.gravity,
            tau=m.tau,
            sim=target,
            held=m.held,
        )
    path = Path(target)
    if path.suffix == ".gsd":
        from .. import scenefile
        from ..trajectory import Trajectory

        t = Trajectory(path)
        scene = None
        if t.scene_text:
            try:
                scene = scenefile.loads(t.scene_text, f"{path} (its scene)")
            except PrevisError:
                scene = None
        p0 = t.positions(0)
        b = t.bonds
        if scene is not None:
            m = scene.build().model
            gravity, desired, held = m.gravity, m.desired, m.held
            if len(desired) != len(b):
                desired = np.linalg.norm(p0[b[:, 1]] - p0[b[:, 0]], axis=1)
        else:
            gravity, held = None, None
            desired = np.linalg.norm(p0[b[:, 1]] - p0[b[:, 0]], axis=1) if len(b) else np.zeros(0)
        name = label or (scene.name if scene is not None and scene.name else path.stem)
        return Source(
            label=name,
            names=t.names_map,
            groups=t.groups,
            bonds=b,
            desired=desired,
            gravity=gravity,
            tau=t.tau,
            traj=t,
            scene=scene,
            held=held,
        )
    from .. import scenefile

    scene = scenefile.load(path)
    return _from_scene(scene, label or scene.name or path.stem)


def parse_rounds(text: str) -> list[int]:
    """``"0,250,350"`` -> [0, 250, 350] (ascending, >= 0)."""
    try:
        rounds = [int(x) for x in str(text).replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise PrevisError(f"--rounds takes whole numbers separated by commas, got {text!r}") from None
    if not rounds or any(r < 0 for r in rounds):
        raise PrevisError(f"--rounds needs one or more rounds >= 0, got {text!r}")
    return sorted(set(rounds))
