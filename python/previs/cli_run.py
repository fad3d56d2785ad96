"""The ``previs`` subcommands that run and inspect scenes.

- ``previs run SCENE [--rounds N] [--out DIR] [--every K] [--threads T]``: simulate with a
  progress bar (rounds/s, ETA), write the GSD trajectory, print a summary;
- ``previs check SCENE``: validate the scene file and report the stability bound on ``tau``;
- ``previs info TRAJ``: what a trajectory holds;
- ``previs export-xyz TRAJ OUT``: a trajectory as extended XYZ.

Errors reach :func:`previs.cli.main`, which prints one sentence (or the list of a scene file's
problems) and exits non-zero.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import scene as S
from . import scenefile
from . import trust as _trust
from .errors import HookError, PrevisError, RunawayError, SceneError
from .model import World
from .simulation import Simulation
from .trajectory import Trajectory, TrajectoryError, TrajectoryWriter, export_xyz, scene_hash


def register(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    # also after the subcommand; SUPPRESS keeps the value given before it
    common.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    _trust.add_option(common)
    p = sub.add_parser("run", parents=[common], help="simulate a scene file and write its trajectory")
    p.add_argument("scene", help="scene file (TOML, docs/scene-format.md)")
    p.add_argument("--rounds", type=int, help="rounds to compute (default: the scene's rounds)")
    p.add_argument("--out", default="runs", help="folder for the trajectory (default: runs)")
    p.add_argument(
        "--every", type=int, help="rounds between trajectory frames (default: the scene's [record] every)"
    )
    p.add_argument(
        "--threads",
        type=int,
        help="worker threads (default: 1 below 1,024 atoms; above, all cores or one, as measured)",
    )
    p.add_argument("--no-trajectory", action="store_true", help="write no trajectory (timing runs)")
    p.add_argument(
        "--flush",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="sync the trajectory to disk at most this often (default 1; 0: every frame). Ctrl-C and "
        "errors lose nothing; a SIGKILL or power loss loses at most the last SECONDS of frames",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the trajectory in --out from its last frame"
    )
    p.add_argument("--force", action="store_true", help="replace an existing trajectory in --out")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "check", parents=[common], help="validate a scene file and report the stability bound on tau"
    )
    p.add_argument("scene", nargs="+", help="scene file(s)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("info", parents=[common], help="what a trajectory file holds")
    p.add_argument("trajectory", help="a .gsd file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("export-xyz", parents=[common], help="write a trajectory as extended XYZ")
    p.add_argument("trajectory", help="a .gsd file")
    p.add_argument("out", help="the .xyz file to write")
    p.add_argument("--every", type=int, default=1, help="keep every k-th frame (default: all)")
    p.set_defaults(func=cmd_export_xyz)


# --------------------------------------------------------------------------------------------


def _fmt_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:+.6g}" for x in v) + "]"


class _Progress:
    """A rich progress bar on stderr when it is a terminal; nothing otherwise. ``unit``: what it
    counts (rounds for ``previs run``, frames for ``previs render --video``)."""

    def __init__(self, total: int, label: str, quiet: bool, unit: str = "rounds") -> None:
        self.bar: Any = None
        if quiet or not sys.stderr.isatty():
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(f"{unit}  {{task.fields[rate]:>8}} {unit}/s  ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        )
        self.task = self.bar.add_task(label, total=total, rate="-")
        self.label = label
        self._stage = ("", 0.0)
        self.bar.start()

    def update(self, done: int, rate: float) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=done, rate=f"{rate:,.0f}")

    def frames(self, done: int, total: int, stage: str) -> None:
        """A ``progress(done, total, stage)`` callback: each stage (computing, rendering) fills
        the bar once, its rate counted from the stage's start."""
        if self.bar is None:
            return
        now = time.perf_counter()
        if stage != self._stage[0]:
            self._stage = (stage, now)
            self.bar.reset(self.task, total=total, description=f"{self.label}: {stage}")
        el = now - self._stage[1]
        self.bar.update(self.task, completed=done, total=total, rate=f"{done / el:,.1f}" if el > 0 else "-")

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def _energy_lines(at0: dict, e1: float, start: int) -> list[str]:
    """H at the start and now, and its change since then: absolute, relative to |H| and to the
    kinetic energy at the start. H holds each bond's potential at rest (``s^2/2 - r^2 ln s`` at
    ``s = r``), a constant that can be large and negative (the rods: about -1.06e6); only the
    change says whether energy is kept."""
    e0 = at0["total"]
    d = e1 - e0
    rel = [f"{d / abs(e0):+.3g} of |H|"] if e0 else []
    if at0.get("kinetic", 0.0) > 0:
        rel.append(f"{100 * d / at0['kinetic']:+.3g} % of the kinetic energy then")
    since = f"change since round {start}"
    note = " (H includes the bonds' potential at rest, a constant)" if at0.get("bond", 0.0) else ""
    return [
        f"energy      H {e0:,.2f} -> {e1:,.2f}{note}",
        f"            {since} {d:+.3g}" + (f": {', '.join(rel)}" if rel else ""),
    ]


def _run_loop(sim: Simulation, rounds: int, progress: _Progress) -> None:
    """Compute ``rounds`` rounds in slices of about 0.1 s, so the bar moves and Ctrl-C is prompt."""
    w = sim.world
    start, end = w.round, w.round + rounds
    t0 = time.perf_counter()
    chunk = 16
    while w.round < end:
        t = time.perf_counter()
        sim.run(min(chunk, end - w.round))
        dt = time.perf_counter() - t
        chunk = int(max(1, min(chunk * 4, chunk * 0.1 / dt if dt > 0 else chunk * 4)))
        el = time.perf_counter() - t0
        progress.update(w.round - start, (w.round - start) / el if el > 0 else 0.0)


def cmd_run(args: argparse.Namespace) -> int:
    path = Path(args.scene)
    scene = scenefile.load(path)
    if args.rounds is not None and args.rounds < 0:
        raise SceneError(f"--rounds must be >= 0, got {args.rounds}")
    if args.every is not None and args.every < 1:
        raise SceneError(f"--every must be >= 1, got {args.every}")
    if args.threads is not None and args.threads < 1:
        raise SceneError(f"--threads must be >= 1, got {args.threads}")
    rounds = scene.rounds if args.rounds is None else args.rounds
    every = scene.record_every if args.every is None else args.every
    built = scene.build()
    world = World(built.model, threads=args.threads)
    sim = Simulation(world, built.names)
    scene.attach(sim)  # joints, motors, robots, [[controller]] tables, nozzles
    text = scenefile.dumps(scene)
    label = scene.name or path.stem
    out = Path(args.out) / f"{path.stem}.gsd"
    writer = None
    if args.resume:
        if args.no_trajectory:
            raise SceneError("--resume continues a trajectory; it cannot go with --no-trajectory")
        with Trajectory(out) as t:
            if t.scene_text is None and t.scene_hash is None:
                raise TrajectoryError(
                    f"{out} does not record the scene that made it, so previs cannot tell it comes from "
                    f"{path}; run with --force to start it over"
                )
            if (t.scene_text is not None and t.scene_text != text) or (
                t.scene_hash is not None and t.scene_hash != scene_hash(text)
            ):
                raise TrajectoryError(
                    f"{out} was made by a different version of {path}; run without --resume"
                )
            world.set_state(*t.state(-1))
        rounds = max(0, rounds - world.round)
    if not args.no_trajectory and not args.resume and out.exists() and not args.force:
        raise TrajectoryError(
            f"{out} exists; pass --resume to continue it or --force to replace it (or another --out)"
        )
    if not args.no_trajectory:
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = TrajectoryWriter(
            out,
            world,
            built.names,
            scene_text=text,
            append=args.resume,
            flush_seconds=max(0.0, args.flush),
            logs=sim.logs,
        )
        sim.add_hook(writer.hook, every=every, name="trajectory")
    start = world.round
    en0, p0 = world.energy(), world.momentum()
    progress = _Progress(rounds, label, args.quiet)
    t0, c0 = time.perf_counter(), time.process_time()
    status, code = "done", 0
    try:
        _run_loop(sim, rounds, progress)
    except KeyboardInterrupt:
        status, code = f"interrupted at round {world.round}", 130
    except (RunawayError, HookError) as e:  # a blow-up, or a controller that raised: keep the frames
        progress.stop()
        if isinstance(e.__cause__, TrajectoryError):  # the trajectory itself (a full disk): its sentence
            raise e.__cause__ from None
        if writer is not None and writer.open:
            if writer.last_round != world.round:
                writer.write()  # the last good round, to see what ran away
            writer.close()
            print(f"previs: {out} keeps {writer.frames} frames, up to round {world.round}", file=sys.stderr)
        atoms = getattr(e, "atoms", None) or []
        if atoms:
            named = ", ".join(f"{c!r} atom {i}" for c, i in (built.component_of(int(a)) for a in atoms))
            named_e = RunawayError(f"{e} (that is {named})")
            named_e.__dict__.update(vars(e))  # round, atoms, n_bad, reason
            raise named_e from None
        raise
    finally:
        progress.stop()
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    if writer is not None:
        if writer.last_round != world.round:
            writer.write()
        writer.close()
    done = world.round - start
    e1, p1 = world.energy()["total"], world.momentum()
    m = built.model
    print(f"scene       {label} ({path})")
    print(f"atoms       {m.n_atoms} in {m.n_groups} components ({', '.join(built.names)}), {m.n_bonds} bonds")
    alone = f" ({world.serial_rounds} of them on one thread, by measurement)" if world.serial_rounds else ""
    print(
        f"rounds      {done} ({status}; now at round {world.round}), tau {m.tau:g}, "
        f"{world.threads} thread(s){alone}"
    )
    rate = f"{done / dt:,.0f} rounds/s" if dt > 0 else "-"
    print(f"time        {dt:.3f} s, {rate} ({cpu:.3f} s of CPU)")
    for line in _energy_lines(en0, e1, start):
        print(line)
    print(f"momentum    {_fmt_vec(p0)} -> {_fmt_vec(p1)}")
    u = scene.units
    if u is not None:
        print(f"units       {u.describe()}: {done} rounds = {u.show(done, 'time')}, "
              f"energy change {u.show(e1 - en0['total'], 'energy')}")  # fmt: skip
    for name, (reading, kind) in sim.logs.items():  # sensors' last readings (contacts, joints)
        v = np.asarray(reading(), float)
        if v.size == 1:
            shown = u.show(float(v), kind) if u is not None and kind else f"{float(v):.4g}"
            print(f"reading     {name} = {shown}")
    if writer is not None:
        print(f"trajectory  {out}: {writer.frames} frames, every {every} rounds")
    if code:
        print(f"previs: {status}; the trajectory keeps every frame written so far", file=sys.stderr)
    return code


def cmd_check(args: argparse.Namespace) -> int:
    bad = 0
    for f in args.scene:
        path = Path(f)
        # without --trust, an audit: code the scene names outside previs is listed, not imported
        audit = None if args.trust else _trust.Trust.from_config(audit=True)
        scene = scenefile.load(path, check_stability=False, trust=audit)  # all problems but stability
        built = scene.build(check_stability=False)
        m = built.model
        st = m.stability()
        # the engine's own test (even where the scene turns the check off), from the same figures:
        # within the Gershgorin bound, or below the power iteration's 4 / lambda_max
        stable = m.tau <= st["gershgorin_tau"] or m.tau < st["max_tau"]
        where, local = built.component_of(int(st["atom"])) if m.n_atoms else ("-", 0)
        print(f"{path}: {scene.name or path.stem}")
        for name, idx in built.names.items():
            c = scene.components[name]
            fill = S.fill_summary(c)
            print(
                f"  component {name:<12} {c.shape:<7} {len(idx):6d} atoms" + (f"  ({fill})" if fill else "")
            )
        print(
            f"  atoms {m.n_atoms}, bonds {m.n_bonds}, rounds {scene.rounds}, "
            f"record every {scene.record_every}"
        )
        print(
            f"  tau {m.tau:g}; largest stable tau about {st['max_tau']:.6g} "
            f"(safe bound {st['gershgorin_tau']:.6g}), "
            f"stiffest around {where!r} atom {local}"
        )
        for spec in scene.extras.get("controller") or []:
            who = "previs" if _trust.is_own(spec.object) else ("trusted" if spec.trusted else "NOT TRUSTED")
            print(f"  runs        {spec.object} ({who}, every {spec.every} rounds)")
        if audit is not None and audit.refused:
            print(f"  refused: {audit.message(audit.refused[0])}", file=sys.stderr)
            bad += 1
        if stable:
            print(f"  ok: tau is {m.tau / st['max_tau']:.0%} of the largest stable tau")
        else:
            print(f"  too large: use tau <= {st['max_tau']:.6g}", file=sys.stderr)
            bad += 1
    return 1 if bad else 0


def _fills(scene_text: str | None, where: Any) -> dict[str, str]:
    """The fill summary of each geometry component of an embedded scene, where its files are
    still at hand (a mesh that is gone is said so, not an error: the trajectory holds the atoms)."""
    if not scene_text or "shape" not in scene_text:
        return {}
    try:
        scene = scenefile.loads(scene_text, check_stability=False)
    except PrevisError:
        return {}
    out = {}
    for name, c in scene.components.items():
        try:
            out[name] = S.fill_summary(c)
        except PrevisError:
            out[name] = "its geometry file is not at hand"
    return out


def cmd_info(args: argparse.Namespace) -> int:
    with Trajectory(args.trajectory) as t:
        r = t.rounds
        steps = np.unique(np.diff(r)) if len(r) > 1 else np.array([])
        every = ", ".join(map(str, steps[:4])) if len(steps) else "-"
        size = Path(args.trajectory).stat().st_size
        print(f"{t.path}: {size / 1e6:.2f} MB")
        name = ""
        if t.scene_text:
            try:  # an audit: code the embedded scene names is not imported for its name
                name = scenefile.loads(t.scene_text, trust=_trust.Trust.from_config(audit=True)).name
            except PrevisError:
                name = "(its scene no longer loads)"
        if name:
            print(f"  scene       {name}")
        print(f"  frames      {t.frames}, rounds {r[0]}..{r[-1]}, every {every}")
        print(f"  atoms       {t.n_atoms}, bonds {len(t.bonds)}" + (f", tau {t.tau:g}" if t.tau else ""))
        fills = _fills(t.scene_text, t.path)
        for g, n in enumerate(t.names):
            fill = fills.get(n, "")
            print(
                f"  component   {n:<12} {int((t.groups == g).sum()):6d} atoms"
                + (f"  ({fill})" if fill else "")
            )
        print(f"  exact state {'yes (float64 positions and velocities: can resume)' if t.exact else 'no'}")
        if t.checked:
            for i in range(t.frames):  # every frame against its checksum
                t.verify(i)
            print(f"  checksums   all {t.frames} frames match their state")
        else:
            print("  checksums   none (written before previs checked frames): corruption would go unseen")
    return 0


def cmd_export_xyz(args: argparse.Namespace) -> int:
    if args.every < 1:
        raise SceneError(f"--every must be >= 1, got {args.every}")
    src, out = Path(args.trajectory), Path(args.out)
    if out.exists() and src.exists() and out.samefile(src):
        raise TrajectoryError(f"{out} is the trajectory being exported; give another file to write")
    if out.exists() and out.suffix == ".gsd":
        raise TrajectoryError(f"{out} is an existing trajectory; export-xyz does not write over it")
    with Trajectory(args.trajectory) as t:
        n = export_xyz(t, args.out, range(0, t.frames, args.every))
    print(f"{args.out}: {n} frames")
    return 0
