"""Trajectories: GSD files (read by OVITO and the HOOMD tools) and an extended-XYZ export.

A frame holds the state of one round, in the HOOMD schema:

- ``particles.position`` ``(N, 3)`` float32 (the schema's type), ``particles.typeid`` ``(N,)`` =
  component index, ``particles.types`` = component names, ``particles.diameter`` = 2 (unit balls);
- ``bonds.group`` ``(B, 2)`` (written again only when the bonds change), ``configuration.step`` =
  the round, ``configuration.box`` = a box around the atoms (previs has no periodic box);
- and, in the frame's ``log``, the exact state: ``previs/position`` and ``previs/velocity``
  ``(N, 3)`` float64, so a run continues bit-identically from any frame; frame 0 also logs
  ``previs/tau`` and ``previs/scene`` (the scene file's text, UTF-8 bytes);
- integrity: each frame logs ``previs/checksum``, the SHA-256 of its exact state (round, then the
  float64 positions and velocities), and frame 0 ``previs/scene_sha256`` (of the scene's text).
  Reading a frame's state checks its checksum and names the frame if it does not match; files
  written before checksums read as before (``Trajectory.checked`` is False).

:class:`TrajectoryWriter` appends frames and flushes each one: an interrupted or failed run keeps
every frame written so far, readable. :class:`Trajectory` reads them (frames, rounds, positions,
names, groups, bonds). :func:`export_xyz` writes extended XYZ for other tools.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import gsd.fl
import gsd.hoomd
import numpy as np

from .errors import PrevisError
from .model import World

__all__ = ["TrajectoryWriter", "Trajectory", "TrajectoryError", "record", "export_xyz", "scene_hash"]


def _free_bytes(path: Path) -> int:
    try:
        return shutil.disk_usage(path.parent).free
    except OSError:  # pragma: no cover - the folder vanished: the write will say so
        return 1 << 62


def state_digest(positions: np.ndarray, velocities: np.ndarray, rnd: int) -> np.ndarray:
    """(32,) uint8 SHA-256 of a frame's exact state: the round (int64), positions, velocities."""
    h = hashlib.sha256(np.int64(rnd).tobytes())
    h.update(np.ascontiguousarray(positions, np.float64).tobytes())
    h.update(np.ascontiguousarray(velocities, np.float64).tobytes())
    return np.frombuffer(h.digest(), np.uint8)


def scene_hash(text: str) -> str:
    """The hex SHA-256 of a scene's text, as frame 0 logs it."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class TrajectoryError(PrevisError):
    """A trajectory file cannot be read or written."""


def _types(names: Mapping[str, np.ndarray], n: int) -> tuple[list[str], np.ndarray]:
    types = list(names) or ["atoms"]
    typeid = np.zeros(n, np.uint32)
    for g, idx in enumerate(names.values()):
        typeid[np.asarray(idx, np.int64)] = g
    return types, typeid


class TrajectoryWriter:
    """Appends frames of a :class:`~previs.World` to a GSD file, one flush per frame.

    ``names``: component name -> atom indices (the ``types``/``typeid`` of the file).
    ``scene_text``: the scene file's TOML, kept in frame 0 so a trajectory says what made it.
    ``append=True`` continues an existing file (``previs run --resume``). ``logs``: name ->
    ``(reading, kind)``, each ``reading()`` logged in every frame (``Simulation.logs``).

    Each frame is flushed as it is written (GSD syncs the data to disk, then its index), so a
    killed run keeps every frame and never a torn one. ``flush_seconds > 0`` flushes at most that
    often instead (each flush costs an ``fsync``): a killed process then loses at most the frames
    of the last ``flush_seconds``; :meth:`close` (also on Ctrl-C or an error) flushes the rest.

    Use as a context manager, or call :meth:`close`. As a :class:`~previs.Simulation` observer:
    ``sim.add_hook(writer.hook, every=k)`` (see :func:`record`).
    """

    def __init__(
        self,
        path: str | Path,
        world: World,
        names: Mapping[str, np.ndarray] | None = None,
        *,
        scene_text: str | None = None,
        append: bool = False,
        flush_seconds: float = 0.0,
        logs: Mapping[str, tuple[Any, str]] | None = None,
    ) -> None:
        self.path = Path(path)
        self.logs = logs if logs is not None else {}
        self.flush_seconds = float(flush_seconds)
        self._flushed = time.perf_counter()
        self.world = world
        n = world.model.n_atoms
        self.types, self.typeid = _types(names or {}, n)
        self.scene_text = scene_text
        self.frames = 0
        self.synced = 0  # frames synced to disk: what a killed run or a full disk leaves
        self.last_round: int | None = None
        self.last_on_close = False
        try:
            self._f = gsd.hoomd.open(str(self.path), mode="a" if append else "w")
        except (OSError, RuntimeError) as e:
            raise TrajectoryError(f"cannot write trajectory {str(self.path)!r}: {e}") from None
        if append:
            self.frames = self.synced = len(self._f)
            if self.frames:
                self.last_round = int(self._f[self.frames - 1].configuration.step)

    def write(self) -> None:
        """Append the world's current round as a frame, and flush it to disk."""
        w = self.world
        pos, vel, rnd = w.positions, w.velocities, w.round
        f = gsd.hoomd.Frame()
        f.configuration.step = int(rnd)
        span = np.abs(pos).max(axis=0) if len(pos) else np.zeros(3)
        f.configuration.box = [*(2 * span + 4.0).tolist(), 0.0, 0.0, 0.0]
        f.particles.N = len(pos)
        f.particles.types = self.types
        f.particles.typeid = self.typeid
        f.particles.position = pos.astype(np.float32)
        f.particles.velocity = vel.astype(np.float32)
        f.particles.diameter = np.full(len(pos), 2.0, np.float32)
        b = w.bonds
        f.bonds.N = len(b)
        f.bonds.types = ["bond"]
        f.bonds.typeid = np.zeros(len(b), np.uint32)
        f.bonds.group = b.astype(np.int32)
        f.log["previs/position"] = pos
        f.log["previs/velocity"] = vel
        for name, (reading, _) in self.logs.items():
            f.log[f"previs/log/{name}"] = np.atleast_1d(np.asarray(reading(), np.float64))
        f.log["previs/checksum"] = state_digest(pos, vel, rnd)
        if self.frames == 0:
            if self.logs:
                kinds = json.dumps({k: kind for k, (_, kind) in self.logs.items()})
                f.log["previs/log-kinds"] = np.frombuffer(kinds.encode("utf-8"), np.uint8)
            f.log["previs/tau"] = np.array([w.model.tau])
            if self.scene_text is not None:
                f.log["previs/scene"] = np.frombuffer(self.scene_text.encode("utf-8"), np.uint8)
                f.log["previs/scene_sha256"] = np.frombuffer(
                    bytes.fromhex(scene_hash(self.scene_text)), np.uint8
                )
        if self._f is None:
            raise TrajectoryError(f"{self.path} is closed (a write failed): it keeps {self.synced} frames")
        try:
            self._f.append(f)
            self.frames += 1
            self.last_round = int(rnd)
            now = time.perf_counter()
            # sync on time, and at every frame once the disk has little room left: the frames not
            # yet synced are the ones a full disk would take
            frame_bytes = pos.nbytes * 3 + len(b) * 8 + 4096
            low = _free_bytes(self.path) < 8 * frame_bytes * (self.frames - self.synced + 1)
            if low or now - self._flushed >= self.flush_seconds:
                self._f.flush()
                self._flushed = now
                self.synced = self.frames
        except OSError as e:
            self._failed(e)

    def _failed(self, e: OSError) -> None:
        """A write or sync failed (a full disk): abandon the buffered frames, say what the file keeps."""
        f, self._f = self._f, None
        try:
            f.close()
        except OSError:
            pass  # the same failure again: the buffered frames are lost
        try:
            with gsd.fl.open(name=str(self.path), mode="r") as g:
                kept = int(g.nframes)
                step = "configuration/step"
                last = None
                if kept:  # HOOMD leaves out a step of 0
                    has = g.chunk_exists(frame=kept - 1, name=step)
                    last = int(g.read_chunk(frame=kept - 1, name=step)[0]) if has else 0
        except (OSError, RuntimeError, ValueError, KeyError):
            kept, last = 0, None
        self.synced = self.frames = kept
        upto = f", up to round {last}" if last is not None else ""
        raise TrajectoryError(
            f"cannot write {self.path}: {e.strerror or e}; it keeps {kept} complete "
            f"frame{'' if kept == 1 else 's'}{upto}, readable"
        ) from None

    @property
    def open(self) -> bool:
        """False once closed, or after a write failed."""
        return getattr(self, "_f", None) is not None

    def hook(self, sim: Any = None) -> None:
        """A :class:`~previs.Simulation` observer: write the current round (once)."""
        if self.last_round != self.world.round:
            self.write()

    def close(self) -> None:
        """Flush and close the file (safe to call twice). With ``last_on_close`` (as
        :func:`record` sets it), first write the world's round if no frame holds it yet."""
        if getattr(self, "_f", None) is not None:
            if self.last_on_close:
                self.hook()  # may fail and close the file: then nothing is left to flush
            if self._f is None:
                return
            try:
                self._f.flush()
            except OSError as e:
                self._failed(e)
            self.synced = self.frames
            self._f.close()
            self._f = None

    def __enter__(self) -> TrajectoryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def record(sim: Any, path: str | Path, every: int = 10, *, scene_text: str | None = None) -> TrajectoryWriter:
    """Record ``sim`` (a :class:`~previs.Simulation`) to ``path``: a frame every ``every`` rounds
    and one of the last round.

    The caller closes the writer when the run ends (or uses it as a context manager); closing
    writes the round the run reached, unless a frame holds it already: ``sim.run(100)`` with
    ``every=25`` gives the rounds 0, 25, 50, 75 and 100.
    """
    w = TrajectoryWriter(path, sim.world, sim.names, scene_text=scene_text, logs=sim.logs)
    w.last_on_close = True
    sim.add_hook(w.hook, every=every, name="trajectory")
    return w


class Trajectory:
    """A GSD trajectory, read frame by frame (previs files, or any HOOMD-schema file).

    ``frames``: number of frames; ``rounds``: ``(F,)`` int64 round of each frame; ``names``:
    component names; ``groups``: ``(N,)`` component index of each atom; ``bonds``: ``(B, 2)`` of
    frame 0 (:meth:`bonds_at` for a later frame).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise TrajectoryError(f"no trajectory file {str(self.path)!r}")
        try:
            self._f = gsd.fl.open(name=str(self.path), mode="r")
        except (OSError, RuntimeError, ValueError) as e:
            raise TrajectoryError(f"{self.path} is not a readable GSD trajectory: {e}") from None
        self.frames = int(self._f.nframes)
        if self.frames == 0:
            self._f.close()
            raise TrajectoryError(f"{self.path} holds no frames")
        self.rounds = np.array(
            [int(self._chunk(i, "configuration/step", 0)[0]) for i in range(self.frames)], np.int64
        )
        types = self._chunk(0, "particles/types", None)
        self.names = [bytes(r).split(b"\0", 1)[0].decode() for r in types] if types is not None else ["A"]
        n = self._chunk(0, "particles/N", None)
        self.n_atoms = int(n[0]) if n is not None else 0
        tid = self._chunk(0, "particles/typeid", None)
        self.groups = np.zeros(self.n_atoms, np.int64) if tid is None else tid.astype(np.int64)
        self.bonds = self.bonds_at(0)
        tau = self._chunk(0, "log/previs/tau", None)
        self.tau = None if tau is None else float(tau[0])
        scene = self._chunk(0, "log/previs/scene", None)
        try:
            self.scene_text = None if scene is None else bytes(scene).decode("utf-8")
        except UnicodeDecodeError:
            self._f.close()
            raise TrajectoryError(f"{self.path}: frame 0 is corrupt: its scene text is not UTF-8") from None
        sh = self._chunk(0, "log/previs/scene_sha256", None)
        self.scene_hash = bytes(sh).hex() if sh is not None else None
        if self.scene_hash and self.scene_text is not None and scene_hash(self.scene_text) != self.scene_hash:
            self._f.close()
            raise TrajectoryError(f"{self.path}: frame 0 is corrupt: its scene text does not match its hash")
        self.exact = bool(self._f.chunk_exists(frame=0, name="log/previs/position"))
        # False for files written before frames carried checksums: they read, unchecked
        self.checked = bool(self._f.chunk_exists(frame=0, name="log/previs/checksum"))
        self._verified: set[int] = set()

    def verify(self, frame: int) -> None:
        """Check a frame's exact state against its checksum (once); raises naming the frame."""
        f = self._frame(frame)
        if f in self._verified or not self._f.chunk_exists(frame=f, name="log/previs/checksum"):
            return
        want = self._f.read_chunk(frame=f, name="log/previs/checksum")
        names = ("log/previs/position", "log/previs/velocity")
        if all(self._f.chunk_exists(frame=f, name=n) for n in names):
            pos, vel = (self._f.read_chunk(frame=f, name=n) for n in names)
            got = state_digest(pos, vel, int(self.rounds[f]))
            if len(want) == len(got) and (want == got).all():
                self._verified.add(f)
                return
        raise TrajectoryError(
            f"{self.path}: frame {f} (round {int(self.rounds[f])}) is corrupt: its state does not match "
            "its checksum"
        )

    def _chunk(self, frame: int, name: str, default: Any) -> Any:
        """The chunk in ``frame``, else in frame 0 (the GSD rule), else ``default``."""
        for fr in (frame, 0):
            if self._f.chunk_exists(frame=fr, name=name):
                return self._f.read_chunk(frame=fr, name=name)
        if default is None:
            return None
        return np.array([default])

    def _frame(self, frame: int) -> int:
        f = int(frame)
        if f < 0:
            f += self.frames
        if not 0 <= f < self.frames:
            raise TrajectoryError(f"{self.path} has frames 0..{self.frames - 1}, not {frame}")
        return f

    def __len__(self) -> int:
        return self.frames

    def logs(self) -> dict[str, tuple[np.ndarray, str]]:
        """Logged readings: name -> ``((F, ...) values per frame, kind)`` (NaN where a frame lacks
        one); empty for files with none."""
        kinds = self._chunk(0, "log/previs/log-kinds", None)
        if kinds is None:
            return {}
        out = {}
        for name, kind in json.loads(bytes(kinds).decode("utf-8")).items():
            key = f"log/previs/log/{name}"
            have = [self._f.chunk_exists(frame=i, name=key) for i in range(self.frames)]
            rows = [
                self._f.read_chunk(frame=i, name=key).astype(np.float64) if h else None
                for i, h in enumerate(have)
            ]
            width = max((len(r) for r in rows if r is not None), default=1)
            out[name] = (np.array([np.full(width, np.nan) if r is None else r for r in rows]), kind)
        return out

    def atoms(self, name: str) -> np.ndarray:
        """``(k,)`` int64 atom indices of the component ``name``."""
        if name not in self.names:
            raise TrajectoryError(
                f"no component named {name!r} in {self.path} (components: {', '.join(self.names)})"
            )
        return np.nonzero(self.groups == self.names.index(name))[0]

    @property
    def names_map(self) -> dict[str, np.ndarray]:
        """Component name -> atom indices, as :meth:`previs.Scene.build` gives them."""
        return {name: self.atoms(name) for name in self.names}

    def positions(self, frame: int) -> np.ndarray:
        """``(N, 3)`` float64 positions of a frame: exact where the file logs them, else float32's."""
        f = self._frame(frame)
        if self.exact and self._f.chunk_exists(frame=f, name="log/previs/position"):
            self.verify(f)
            return self._f.read_chunk(frame=f, name="log/previs/position").reshape(-1, 3).astype(np.float64)
        return self._chunk(f, "particles/position", None).reshape(-1, 3).astype(np.float64)

    def velocities(self, frame: int) -> np.ndarray:
        """``(N, 3)`` float64 velocities of a frame (zeros if the file has none)."""
        f = self._frame(frame)
        self.verify(f)
        for name in ("log/previs/velocity", "particles/velocity"):
            if self._f.chunk_exists(frame=f, name=name):
                return self._f.read_chunk(frame=f, name=name).reshape(-1, 3).astype(np.float64)
        return np.zeros((self.n_atoms, 3))

    def state(self, frame: int = -1) -> tuple[np.ndarray, np.ndarray, int]:
        """``(positions, velocities, round)`` of a frame, for :meth:`previs.World.set_state`."""
        f = self._frame(frame)
        if not self.exact:
            raise TrajectoryError(f"{self.path} holds no exact state (only float32 positions) to resume from")
        return self.positions(f), self.velocities(f), int(self.rounds[f])

    def bonds_at(self, frame: int) -> np.ndarray:
        """``(B, 2)`` int64 bonds in force at a frame."""
        g = self._chunk(self._frame(frame), "bonds/group", None)
        return np.zeros((0, 2), np.int64) if g is None else g.reshape(-1, 2).astype(np.int64)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> Trajectory:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"Trajectory({str(self.path)!r}: {self.frames} frames, "
            f"rounds {self.rounds[0]}..{self.rounds[-1]}, "
            f"{self.n_atoms} atoms, components {', '.join(self.names)})"
        )


def export_xyz(traj: Trajectory | str | Path, out: str | Path, frames: Iterable[int] | None = None) -> int:
    """Write frames of a trajectory as extended XYZ (ASE, OVITO, VMD): per atom its component
    name, position and velocity; ``Time`` = the round. Returns the number of frames written."""
    t = traj if isinstance(traj, Trajectory) else Trajectory(traj)
    idx = range(t.frames) if frames is None else [t._frame(f) for f in frames]
    species = np.array(t.names, dtype=object)[t.groups]
    count = 0
    tmp = Path(str(out) + ".part")
    with open(tmp, "w", encoding="utf-8") as fh:
        for f in idx:
            p, v = t.positions(f), t.velocities(f)
            fh.write(f"{t.n_atoms}\n")
            fh.write(f'Properties=species:S:1:pos:R:3:velo:R:3 Time={int(t.rounds[f])} pbc="F F F"\n')
            rows = np.hstack([p, v])
            for s, r in zip(species, rows):
                fh.write(f"{s} " + " ".join(f"{x:.17g}" for x in r) + "\n")
            count += 1
    tmp.replace(out)
    if not isinstance(traj, Trajectory):
        t.close()
    return count
