"""Where a campaign's runs fly: one small interface, named backends.

An :class:`Executor` maps a picklable module-level function over tasks and yields the results
**as they finish** (not in order), holding only a bounded number in flight, so a campaign of
thousands of runs never keeps them all in memory and its results reach the disk as they
arrive. Backends: ``serial`` (in this process; tests, debugging), ``local`` (a process pool on
every core; the default, no extra dependency) and ``ray`` (a Ray cluster by address or
``auto``; ``pip install 'uav-formation-supervisor[ray]'``; ray is imported only here, only
when asked). Every run is a deterministic lock-step flight from its own scenario file, so the
same seeds give the same results on every backend.
"""

from __future__ import annotations

import logging
import math
import os
import socket
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any, TypeVar

from hil.errors import ExecutorError

T = TypeVar("T")
R = TypeVar("R")
#: called with a task and the exception when the backend itself failed it (a worker died)
OnError = Callable[[Any, BaseException], Any]
BACKENDS = ("serial", "local", "ray")


class Executor(ABC):
    """Runs ``fn`` over tasks; ``fn`` should catch its own errors and return a record."""

    name = "?"
    workers = 1

    @abstractmethod
    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T],
                      on_error: Callable[[T, BaseException], R]) -> Iterator[R]:
        """``fn(task)`` for every task, yielded as each finishes; a task the backend could
        not run yields ``on_error(task, exc)`` instead."""

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to release
        """Release workers or the cluster connection."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class SerialExecutor(Executor):
    """Every task in this process, one after the other."""

    name = "serial"

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T],
                      on_error: Callable[[T, BaseException], R]) -> Iterator[R]:
        for t in tasks:
            try:
                yield fn(t)
            except Exception as exc:  # recorded, the campaign goes on
                yield on_error(t, exc)


class LocalPoolExecutor(Executor):
    """A process per core (or ``workers``), at most two tasks per worker in flight. A worker
    that dies (a crash in the flight model) fails the runs then in flight, which are
    recorded as such; the pool is replaced and the campaign goes on."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._pool = ProcessPoolExecutor(max_workers=self.workers)

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T],
                      on_error: Callable[[T, BaseException], R]) -> Iterator[R]:
        todo = iter(tasks)
        running: dict[Future[R], T] = {}

        def fill() -> None:
            while len(running) < 2 * self.workers:
                t = next(todo, None)
                if t is None:
                    return
                try:
                    fut = self._pool.submit(fn, t)
                except BrokenProcessPool:  # a worker died: the next runs get a new pool
                    self._pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = ProcessPoolExecutor(max_workers=self.workers)
                    fut = self._pool.submit(fn, t)
                running[fut] = t

        fill()
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                t = running.pop(fut)
                exc = fut.exception()
                yield on_error(t, exc) if exc is not None else fut.result()
            fill()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def _run_batch(fn: Callable[[Any], Any], tasks: list[Any]) -> Iterator[Any]:
    """A Ray task: several runs, so the per-task cost (scheduling, a worker lease, the
    function's transfer) is paid once per batch; a generator (a Ray streaming task), so each
    run's result reaches the driver, and the disk, as soon as it is flown, not when the
    whole batch is."""
    for t in tasks:
        yield fn(t)


def import_ray() -> ModuleType:
    """The ``ray`` module, or a one-line :class:`ExecutorError` saying how to get it."""
    try:
        import ray
    except ImportError:
        raise ExecutorError("--ray: ray is not installed (pip install "
                            "'uav-formation-supervisor[ray]', or use the local pool)") from None
    return ray


#: seconds to wait for a cluster's port to accept a connection before calling it unreachable
PROBE_TIMEOUT_S = 3.0
#: the port of a ``ray://`` (Ray Client) address that names none
RAY_CLIENT_PORT = 10001


def check_address(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """Refuse, in one line, a Ray address nothing listens on.

    ``ray.init`` retries an unreachable cluster for minutes, logging as it goes, so a
    mistyped ``--ray`` would hang the campaign before it starts; a TCP connect to the
    cluster's port (its GCS, or its Ray Client server for ``ray://``) tells in at most
    ``timeout_s``. ``auto`` is probed only when ``RAY_ADDRESS`` names a cluster (else it
    connects to the cluster ``ray start`` runs on this machine, or starts one here)."""
    target, label = address, address
    if address == "auto":
        target = os.environ.get("RAY_ADDRESS", "")
        if target in ("", "auto", "local"):
            return
        label = f"auto (RAY_ADDRESS={target})"
    rest = target.removeprefix("ray://")
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        host, port_text = rest, str(RAY_CLIENT_PORT) if rest != target else ""
    host = host.strip("[]")
    try:
        port = int(port_text)
        if not host or not 0 < port < 65536:
            raise ValueError
    except ValueError:
        raise ExecutorError(f"--ray {label}: not auto nor HOST:PORT") from None
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ExecutorError(f"--ray {label}: cannot connect to a Ray cluster (nothing "
                            f"answers on {host}:{port}: {reason})") from None


def code_runtime_env() -> dict[str, Any]:
    """The Ray runtime environment that gives every worker this driver's ``hil`` and
    ``supervisor`` packages (uploaded to the cluster as ``py_modules``, package data
    included), so a cluster runs the code the campaign was started with, not whatever
    version its nodes have installed (or none). Their third-party dependencies (JSBSim,
    clipspy, ...) must be installed on every node."""
    import hil
    import supervisor

    return {"py_modules": [str(Path(m.__file__).resolve().parent)  # type: ignore[arg-type]
                           for m in (hil, supervisor)],
            "excludes": ["__pycache__", "*.pyc"]}


class RayExecutor(Executor):
    """Batches of tasks as Ray tasks on a cluster, collected with ``ray.wait`` as they finish.

    ``address``: ``auto`` (the cluster ``ray start`` runs on this machine or that
    ``RAY_ADDRESS`` names, else a Ray instance started here for the campaign) or
    ``HOST:PORT`` (probed first: :func:`check_address`). Workers get this driver's code
    (:func:`code_runtime_env`); run files are read and written at the driver's absolute
    paths, so on a cluster of several machines the campaign directory must be on a
    filesystem they share. ``batch``: tasks per Ray task (0: enough batches for four per
    cluster CPU, at most 16 runs each). At most two batches per CPU are in flight and each
    run's result is handed on as soon as it is flown (:func:`_run_batch` streams them), so
    memory holds at most those and an interruption loses only the runs in flight.
    ``ray_module`` and ``probe`` replace the real module and the address check (tests)."""

    name = "ray"

    def __init__(self, address: str, batch: int = 0, ray_module: Any = None,
                 probe: Callable[[str], None] = check_address,
                 runtime_env: dict[str, Any] | None = None) -> None:
        self._ray = ray_module if ray_module is not None else import_ray()
        probe(address)
        try:
            self._ray.init(address=None if address == "auto" else address,
                           runtime_env=code_runtime_env() if runtime_env is None
                           else runtime_env,
                           ignore_reinit_error=True, log_to_driver=False,
                           logging_level=logging.WARNING)
        except Exception as exc:  # ray raises ConnectionError and others
            first = (str(exc).splitlines() or [type(exc).__name__])[0]
            raise ExecutorError(f"--ray {address}: cannot connect to a Ray cluster "
                                f"({first})") from None
        cpus = self._ray.cluster_resources().get("CPU", 1)
        self.workers = max(1, int(cpus))
        self.batch = batch
        self._remote = self._ray.remote(num_returns="streaming")(_run_batch)

    def batch_size(self, n: int) -> int:
        """Tasks per Ray task for ``n`` tasks."""
        if self.batch > 0:
            return self.batch
        return max(1, min(16, math.ceil(n / (4 * self.workers))))

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T],
                      on_error: Callable[[T, BaseException], R]) -> Iterator[R]:
        size = self.batch_size(len(tasks))
        batches = (list(tasks[i:i + size]) for i in range(0, len(tasks), size))
        running: dict[Any, list[T]] = {}  # a batch's result generator: its runs not yet back

        def fill() -> None:
            while len(running) < 2 * self.workers:
                b = next(batches, None)
                if b is None:
                    return
                running[self._remote.remote(fn, b)] = b

        fill()
        while running:
            ready, _ = self._ray.wait(list(running), num_returns=1)
            for gen in ready:  # its next result is there, or it has ended
                left = running.pop(gen)
                try:
                    result = self._ray.get(next(gen))
                except StopIteration:
                    continue
                except Exception as exc:  # its worker failed: the runs it had not flown
                    for t in left:
                        yield on_error(t, exc)
                    continue
                running[gen] = left[1:]
                yield result
            fill()

    def close(self) -> None:
        self._ray.shutdown()


def make_executor(backend: str = "local", *, workers: int | None = None,
                  ray_address: str | None = None, batch: int = 0) -> Executor:
    """The named backend (``ray`` needs ``ray_address``)."""
    if backend == "serial":
        return SerialExecutor()
    if backend == "local":
        return LocalPoolExecutor(workers)
    if backend == "ray":
        if not ray_address:
            raise ExecutorError("--ray: give auto or a cluster ADDRESS")
        return RayExecutor(ray_address, batch)
    raise ExecutorError(f"executor {backend!r} is not one of {', '.join(BACKENDS)}")


__all__ = ["BACKENDS", "Executor", "LocalPoolExecutor", "RayExecutor", "SerialExecutor",
           "check_address", "code_runtime_env", "import_ray", "make_executor"]
