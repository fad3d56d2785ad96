"""The simulation thread behind the live view: play, pause, single round, reset, speed, poke,
and a stop at the scene's rounds.

A :class:`Runner` owns a :class:`~previs.simulation.Simulation` and computes rounds in its own
thread, so drawing never slows the rounds and a slow model never blocks the page. Everything that
touches the world goes through one lock (the engine's world is not to be used from two threads at
once); readers take a :class:`Snapshot`, a copy of the state made between engine calls.

What does not live here: drawing (``app.py``) and colours (``colours.py``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..simulation import Simulation
from . import guard

__all__ = ["Runner", "Snapshot", "Poke"]


@dataclass
class Snapshot:
    """The state at one round, copied out of the world.

    ``positions``: (N, 3) float64; ``velocities``: (N, 3) float64, or None where the runner was
    told not to copy them (:attr:`Runner.velocities`); ``round``: int; ``energy``: the world's
    :meth:`~previs.World.energy` dict plus its ``round`` (refreshed while playing at most 5 times
    a second, and seldom enough that the sum takes at most a twentieth of the simulation thread);
    ``momentum``: (3,) float64, the total momentum at ``energy["round"]``; ``rounds_per_s``: the
    recent round rate; ``seq``: increases by one with every new snapshot."""

    positions: np.ndarray
    velocities: np.ndarray | None
    round: int
    energy: dict
    momentum: np.ndarray
    rounds_per_s: float = 0.0
    seq: int = 0


@dataclass
class Poke:
    """A held drag: pull ``atom`` toward ``target`` (a (3,) point) every round while it lasts.

    The impulse per round is ``stiffness * (target - c) - damping * v``, its length capped at
    ``max_impulse`` (velocity per round), so a far pointer pulls hard but never explodes the model.
    """

    atom: int
    target: np.ndarray
    stiffness: float = 0.02
    damping: float = 0.2
    max_impulse: float = 0.5

    def impulse(self, c: np.ndarray, v: np.ndarray) -> np.ndarray:
        j = self.stiffness * (self.target - c) - self.damping * v
        n = float(np.linalg.norm(j))
        return j * (self.max_impulse / n) if n > self.max_impulse else j


@dataclass
class _Rate:
    """Rounds per second over a sliding window of about one second."""

    samples: list = field(default_factory=list)

    def add(self, t: float, r: int) -> float:
        self.samples.append((t, r))
        while len(self.samples) > 2 and t - self.samples[0][0] > 1.0:
            self.samples.pop(0)
        (t0, r0), (t1, r1) = self.samples[0], self.samples[-1]
        return (r1 - r0) / (t1 - t0) if t1 > t0 else 0.0


class Runner:
    """Computes rounds of ``sim`` in a background thread.

    ``speed``: rounds computed per frame of the view (one engine call of ``speed`` rounds);
    ``frame_hz``: frames per second the runner paces itself to when ``max_speed`` is off, so the
    round rate is ``speed * frame_hz`` where the machine allows; with ``max_speed`` on it computes
    flat out. Starts paused unless ``playing``.

    Every control value is checked here, whoever sends it (the page, a forged message): ``speed``
    is kept within 1..:attr:`MAX_SPEED`, ``frame_hz`` within 1..:attr:`MAX_HZ`, and a poke of an
    atom that does not exist or toward a target that is not finite and within reach is ignored.

    ``rounds``: where playing stops (the scene's ``rounds``; None: it runs on). There the runner
    pauses and :attr:`done` is true; :meth:`play` then runs on past it, and :meth:`reset` stops at
    it again.

    ``velocities``: whether snapshots carry a copy of the velocities (the live view asks for them
    only while it colours by speed: at 10^6 atoms the copy costs 20 ms a snapshot).
    ``on_publish``: called (from the simulation thread, holding :attr:`lock`: it must only signal)
    whenever a new snapshot is out, so that a reader need not poll.
    """

    MAX_SPEED = 10_000  # rounds per frame: an engine call stays well under a second at 10^4 atoms
    MAX_HZ = 120.0

    def __init__(
        self,
        sim: Simulation,
        *,
        speed: int = 10,
        frame_hz: float = 30.0,
        playing: bool = False,
        max_speed: bool = False,
        rounds: int | None = None,
        velocities: bool = True,
        on_publish: Callable[[], None] | None = None,
    ) -> None:
        self.sim = sim
        self.velocities = bool(velocities)
        self.on_publish = on_publish
        self.rounds = None if rounds is None else int(rounds)
        self._run_on = False
        self.world = sim.world
        self.speed = speed
        self.frame_hz = frame_hz
        self.max_speed = bool(max_speed)
        self.lock = threading.RLock()
        self._playing = threading.Event()
        if playing:
            self._playing.set()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._steps = 0
        self._poke: Poke | None = None
        self._rate = _Rate()
        self._last_pub = 0.0
        self._energy_t = 0.0
        self._energy_every = 0.2  # seconds between energy sums while playing (see _take)
        self._energy: dict = {}
        self._momentum = np.zeros(3)
        self.error: Exception | None = None
        self._snap = self._take(0.0)
        self._thread = threading.Thread(target=self._loop, name="previs-sim", daemon=True)

    # -- control ---------------------------------------------------------------------------
    @property
    def speed(self) -> int:
        return self._speed

    @speed.setter
    def speed(self, value) -> None:
        self._speed = int(guard.bounded(value, 1, self.MAX_SPEED, getattr(self, "_speed", 10)))

    @property
    def frame_hz(self) -> float:
        return self._frame_hz

    @frame_hz.setter
    def frame_hz(self, value) -> None:
        self._frame_hz = guard.bounded(value, 1.0, self.MAX_HZ, getattr(self, "_frame_hz", 30.0))

    @property
    def playing(self) -> bool:
        return self._playing.is_set()

    def start(self) -> Runner:
        self._thread.start()
        return self

    @property
    def done(self) -> bool:
        """Whether playing has stopped at :attr:`rounds` (until :meth:`play` runs on)."""
        end = self._end()
        return end is not None and self._snap.round >= end and not self.playing

    def _end(self) -> int | None:
        return None if self.rounds is None or self._run_on else self.rounds

    def play(self) -> None:
        """Play; at or past :attr:`rounds`, run on past them."""
        with self.lock:
            if self.rounds is not None and self.world.round >= self.rounds:
                self._run_on = True
        self._playing.set()
        self._wake.set()

    def pause(self) -> None:
        self._playing.clear()
        with self.lock:
            self._publish()

    def step(self, rounds: int = 1) -> None:
        """Compute ``rounds`` more rounds (while paused: exactly that many, then stay paused)."""
        with self.lock:
            self._steps += int(rounds)
        self._wake.set()

    def reset(self) -> None:
        """Back to round 0 (keeps playing or paused as it was; stops at :attr:`rounds` again)."""
        with self.lock:
            self._run_on = False
            self.world.reset()
            self._poke = None
            self._rate = _Rate()
            self._publish()

    def poke(self, atom: int | None, target=None) -> None:
        """Start or move a poke of ``atom`` toward ``target``; ``atom=None`` ends it. A poke of an
        atom that does not exist, or toward a target not finite and within reach, is ignored."""
        with self.lock:
            if atom is None:
                self._poke = None
                return
            n = self.world.model.n_atoms
            if isinstance(atom, bool) or not isinstance(atom, (int, np.integer)) or not 0 <= atom < n:
                return
            t = guard.poke_target(target, self._snap.positions)
            if t is None:
                return
            if self._poke is not None and self._poke.atom == atom:
                self._poke.target = t
            else:
                self._poke = Poke(int(atom), t)

    def snapshot(self) -> Snapshot:
        """The latest state (a copy; cheap to call from any thread)."""
        return self._snap

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread (it finishes the engine call under way, at most one frame's rounds)."""
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    # -- the thread ------------------------------------------------------------------------
    def refresh(self) -> None:
        """Publish a new snapshot of the current round now (after :attr:`velocities` changed)."""
        with self.lock:
            self._publish()

    def _take(self, rate: float, force: bool = True) -> Snapshot:
        w = self.world
        seq = getattr(self, "_snap", None)
        # The energy sum costs about as much as a round (210 ms at 1.26e6 atoms): while playing it
        # is refreshed at most 5 times a second (the plot's rate) and at most a twentieth of the
        # time, not with every frame; ``energy["round"]`` says which round it is of.
        now = time.perf_counter()
        if force or seq is None or now - self._energy_t >= self._energy_every:
            t0 = time.perf_counter()
            self._energy = {**w.energy(), "round": w.round}
            self._momentum = w.momentum()
            self._energy_t = time.perf_counter()
            self._energy_every = max(0.2, 20 * (self._energy_t - t0))
        return Snapshot(
            w.positions,
            w.velocities if self.velocities else None,
            w.round,
            self._energy,
            self._momentum,
            rate,
            0 if seq is None else seq.seq + 1,
        )

    def _publish(self, force: bool = True) -> None:
        # A snapshot costs a copy of the positions (14 ms at 1.26e6 atoms) and, now and then, an
        # energy sum: made at most twice per frame of the view while playing, and always after a
        # single round, a reset or a pause.
        now = time.perf_counter()
        if not force and now - self._last_pub < 0.5 / self.frame_hz:
            return
        self._last_pub = now
        rate = self._rate.add(now, self.world.round)
        self._snap = self._take(rate, force)
        if self.on_publish is not None:
            self.on_publish()

    def _advance(self, rounds: int, force: bool = False, frame: bool = False) -> None:
        with self.lock:
            if frame and not self._playing.is_set():
                return  # paused while this frame waited for the lock: once pause() returns, no more
            p = self._poke
            if p is None:
                self.sim.run(rounds)
            else:  # one round at a time while an atom is held, the pull recomputed each round
                for _ in range(rounds):
                    i = p.atom
                    c, v = self.world.positions[i], self.world.velocities[i]
                    self.world.add_impulse(i, p.impulse(c, v))
                    self.sim.run(1)
            self._publish(force or not self._playing.is_set())

    def _loop(self) -> None:
        period = 1.0 / self.frame_hz
        nxt = time.perf_counter()
        while not self._stop.is_set():
            try:
                with self.lock:
                    steps, self._steps = self._steps, 0
                if steps:
                    self._advance(steps, force=True)
                    continue
                if not self._playing.is_set():
                    self._wake.wait(0.1)
                    self._wake.clear()
                    nxt = time.perf_counter()
                    continue
                end = self._end()
                n = self.speed if end is None else min(self.speed, end - self.world.round)
                if n <= 0:  # the scene's rounds are done: stop there
                    self._playing.clear()
                    with self.lock:
                        self._publish()
                    continue
                self._advance(n, frame=True)
                if not self.max_speed:
                    nxt += period
                    delay = nxt - time.perf_counter()
                    if delay > 0:
                        self._wake.wait(delay)
                        self._wake.clear()
                    else:
                        nxt = time.perf_counter()
            except Exception as e:  # a runaway state: stop playing, keep the last good round
                self._playing.clear()
                self.error = e
                with self.lock:
                    self._publish()
