"""Where a sweep's runs execute: one by one here, a local process pool, or Ray.

Each backend takes :class:`~previs.sweep.worker.Task` s (or plain
:class:`~previs.sweep.worker.Call` s) and yields their rows as they finish
(``submit`` then iterate ``results()``), runs each through the same
:func:`~previs.sweep.worker.run_one`, and so gives the same measures, bit for bit, whichever it
is and however many workers it has. A worker that dies (killed, out of memory) is replaced and its
run retried ``retries`` times; after that the run's row has ``status = "lost"`` and the error names
how the worker died. ``close()`` stops every worker (also on Ctrl-C).

- :class:`Serial`: in this process, one run after another (``workers = 1``, no pool).
- :class:`LocalPool`: ``workers`` processes of this machine (nothing beyond previs), each started
  once and fed one run at a time over a pipe, so a dead worker is known by its run.
- :class:`RayPool`: Ray tasks (the ``ray`` extra): a local Ray started on the loopback address,
  or an existing cluster at ``address``; each task asks Ray for ``threads`` CPUs.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
from collections import deque
from collections.abc import Iterator
from multiprocessing.connection import wait
from multiprocessing.context import BaseContext
from typing import Any

from ..errors import PrevisError
from .worker import Call, Task, run_one

__all__ = ["Backend", "Serial", "LocalPool", "RayPool", "make", "cores", "BackendError", "map_calls"]


class BackendError(PrevisError, RuntimeError):
    """A backend cannot start: not installed, a bad address, more threads than cores."""


def cores() -> int:
    """CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _lost(task: Task | Call, how: str, tries: int) -> dict[str, Any]:
    error = f"WorkerDied: the worker {how} while running it ({tries} tries)"
    nan = float("nan")
    return {"index": task.index, "key": task.key, "status": "lost", "rounds": 0, "wall_s": nan, "cpu_s": nan,
            "worker": "", "error": error}  # fmt: skip


class Backend:
    name = ""
    workers = 1

    def submit(self, task: Task | Call) -> None:
        raise NotImplementedError

    def results(self) -> Iterator[dict[str, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class Serial(Backend):
    """Runs each task in this process when its row is asked for."""

    name = "serial"

    def __init__(self) -> None:
        self.queue: deque[Task | Call] = deque()

    def submit(self, task: Task | Call) -> None:
        self.queue.append(task)

    def results(self) -> Iterator[dict[str, Any]]:
        while self.queue:
            yield run_one(self.queue.popleft())


def _serve(conn: Any) -> None:
    """A pool worker: run tasks from the pipe until it closes. Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        conn.send(run_one(task))


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.task: Task | Call | None = None

    def died(self) -> str:
        code = self.proc.exitcode
        if code is not None and code < 0:
            try:
                return f"(pid {self.proc.pid}) was killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"(pid {self.proc.pid}) was killed by signal {-code}"
        return f"(pid {self.proc.pid}) exited with code {code}"

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


class LocalPool(Backend):
    """``workers`` processes on this machine, forked from a fresh server process that has imported
    previs (``forkserver``: no state of this process inherited, and a replaced worker starts in
    milliseconds)."""

    name = "local"

    def __init__(self, workers: int, retries: int = 1) -> None:
        self.workers = workers
        self.retries = retries
        self.ctx: BaseContext
        if "forkserver" in mp.get_all_start_methods():  # workers forked from a clean process
            self.ctx = mp.get_context("forkserver")  # that has imported previs once
            self.ctx.set_forkserver_preload(["previs.sweep.worker"])
        else:  # pragma: no cover - not Linux
            self.ctx = mp.get_context("spawn")
        self.pool = [_Worker(self.ctx) for _ in range(workers)]
        self.queue: deque[Task | Call] = deque()
        self.tries: dict[int, int] = {}

    def submit(self, task: Task | Call) -> None:
        self.queue.append(task)

    def _feed(self) -> None:
        for w in self.pool:
            if w.task is None and self.queue:
                w.task = self.queue.popleft()
                self.tries[w.task.index] = self.tries.get(w.task.index, 0) + 1
                w.conn.send(w.task)

    def results(self) -> Iterator[dict[str, Any]]:
        self._feed()
        while any(w.task is not None for w in self.pool):
            busy = [w for w in self.pool if w.task is not None]
            ready = wait([w.conn for w in busy] + [w.proc.sentinel for w in busy])
            for w in busy:
                if w.conn in ready:
                    try:
                        row = w.conn.recv()
                    except (EOFError, OSError):
                        row = None
                    if row is not None:
                        w.task = None
                        self._feed()
                        yield row
                        continue
                if w.proc.sentinel in ready or not w.proc.is_alive():
                    w.proc.join()
                    task, how = w.task, w.died()
                    w.conn.close()
                    self.pool[self.pool.index(w)] = _Worker(self.ctx)
                    assert task is not None
                    if self.tries[task.index] <= self.retries:
                        self.queue.appendleft(task)
                    else:
                        yield _lost(task, how, self.tries[task.index])
                    self._feed()

    def close(self) -> None:
        for w in self.pool:
            if w.task is not None and w.proc.is_alive():
                w.proc.kill()  # a run in progress: stop it now
            w.stop()
        self.pool = []


def _reachable(address: str, timeout: float = 5.0) -> None:
    """Refuse at once a cluster address nothing answers at (Ray itself retries for minutes)."""
    import socket

    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise BackendError(f"cannot reach a Ray cluster at {address}: {e.strerror or e}") from None


class RayPool(Backend):
    """Ray tasks: ``address`` None starts a local Ray on 127.0.0.1 (stopped by :meth:`close`);
    else it joins that cluster ("auto", "HOST:PORT" or "ray://HOST:PORT")."""

    name = "ray"

    def __init__(self, workers: int | None, threads: int, retries: int = 1, address: str | None = None,
                 runtime_env: dict | None = None) -> None:  # fmt: skip
        try:
            import ray
        except ImportError:
            raise BackendError(
                "the ray backend needs Ray, which is not installed: pip install 'previs[ray]'"
            ) from None
        self.ray = ray
        self.started = False
        t0 = time.perf_counter()
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        if runtime_env:
            kw["runtime_env"] = runtime_env
        n = workers * threads if workers else cores()
        if address is None and not ray.is_initialized() and n > cores():
            raise BackendError(
                f"{workers} workers x {threads} engine threads is more than this machine's {cores()} cores"
            )
        if address is not None:
            _reachable(address)
        if not ray.is_initialized():
            try:
                if address is None:
                    ray.init(num_cpus=n, _node_ip_address="127.0.0.1", **kw)
                else:
                    ray.init(address=address, **kw)
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise BackendError(f"cannot start or reach Ray at {address or 'this machine'}: {e}") from None
            self.started = True
        self.startup_s = time.perf_counter() - t0
        total = int(ray.cluster_resources().get("CPU", 1))
        if threads > total:
            raise BackendError(
                f"{threads} engine threads per run is more than the Ray cluster's {total} CPUs"
            )
        self.workers = workers or max(1, total // threads)
        self.threads = threads
        self.remote = ray.remote(num_cpus=threads, max_retries=retries)(run_one)
        self.pending: dict[Any, Task | Call] = {}
        self.queue: deque[Task | Call] = deque()
        self.retries = retries

    def submit(self, task: Task | Call) -> None:
        self.queue.append(task)

    def _feed(self) -> None:
        while self.queue and len(self.pending) < self.workers:
            t = self.queue.popleft()
            self.pending[self.remote.remote(t)] = t

    def results(self) -> Iterator[dict[str, Any]]:
        ray = self.ray
        self._feed()
        while self.pending:
            done, _ = ray.wait(list(self.pending), num_returns=1)
            for ref in done:
                task = self.pending.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as e:  # the worker died, after Ray's retries
                    first = str(e).strip().splitlines()[0] if str(e).strip() else ""
                    row = _lost(task, f"died ({type(e).__name__}: {first[:160]})", self.retries + 1)
                self._feed()
                yield row

    def close(self) -> None:
        for ref in list(self.pending):
            try:
                self.ray.cancel(ref, force=True)
            except Exception:  # noqa: S110 - already finished or gone
                pass
        self.pending.clear()
        if self.started:
            self.ray.shutdown()
            self.started = False


def make(name: str, workers: int | None, threads: int, *, retries: int = 1, address: str | None = None,
         runtime_env: dict | None = None) -> Backend:  # fmt: skip
    """A backend by name ("local", "serial", "ray"), checking workers x threads against the cores."""
    if threads < 1:
        raise BackendError(f"threads must be >= 1, got {threads}")
    if workers is not None and workers < 1:
        raise BackendError(f"workers must be >= 1, got {workers}")
    if name == "ray":
        return RayPool(workers, threads, retries, address, runtime_env)
    if address is not None:
        raise BackendError("--address is for the ray backend (use --backend ray)")
    n = cores()
    if workers is None:
        workers = max(1, n // threads)
    if workers * threads > n:
        raise BackendError(
            f"{workers} workers x {threads} engine threads is more than this machine's {n} cores"
        )
    if name == "serial":
        return Serial()
    if name == "local":
        return LocalPool(workers, retries)
    raise BackendError(f"unknown backend {name!r} (backends: local, serial, ray)")


def map_calls(backend: Backend, fn: Any, args: list[tuple]) -> list[Any]:
    """``[fn(*a) for a in args]`` on an open backend, in parallel, in order. A call that raises or
    whose worker is lost raises :class:`BackendError` naming it (the controller search's batches)."""
    for i, a in enumerate(args):
        backend.submit(Call(i, str(i), fn, tuple(a)))
    rows = {r["index"]: r for r in backend.results()}
    out = []
    for i in range(len(args)):
        r = rows[i]
        if r["status"] != "done":
            name = getattr(fn, "__name__", "the function")
            raise BackendError(f"{name} call {i} of {len(args)} {r['status']}: {r['error']}")
        out.append(r["value"])
    return out
