"""Where the sub-paving tasks run: this process, local worker processes, or a dask cluster.

A runner takes tasks ``(which problem, task)`` and returns ``concurrent.futures`` futures
of :class:`~robustpiezo.paving.execution.SubPaving` results. The driver
(:func:`robustpiezo.paving.execution.pave`) decides which tasks exist; the runner only
decides where they run, so the paving holds the same boxes whatever runs it.

* :class:`InProcess`: each task runs at submission, in this process (no process start).
* :class:`LocalProcesses`: the standard library's ``ProcessPoolExecutor`` (fork where the
  platform has it, so the problem reaches the workers without being pickled; spawn
  elsewhere, the problem sent as cloudpickle bytes). At most ``workers`` processes,
  ``pave`` caps them at the available cores. A worker never outlives the driver: on
  Linux the kernel kills it when the driver dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``);
  elsewhere a watchdog thread in the worker exits when its parent changes (polled every
  0.5 s). A lost worker breaks the pool: the tasks in flight run again in a new pool
  (twice at most per paving), then their boxes are reported as boundary.
* :class:`Cluster`: a ``dask.distributed`` cluster (a ``Client``, or a scheduler address).
  The problem is a task of its own (it returns the problem), computed once and fetched
  by the workers that run its sub-pavings; each task is a ``Client.submit`` whose
  result is gathered straight from its worker where the driver can reach the workers
  (:func:`gathers_direct`). The scheduler re-runs the task of a lost worker on another
  one (its ``allowed-failures``); past that the task's sub-box is reported as boundary.
  A problem sent to a cluster must pickle (cloudpickle, as dask does): a constraint's
  ``func`` must be a module-level function, a :class:`~robustpiezo.paving.ModelQuantity`,
  or a closure over picklable data whose code the workers can import.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing as mp
import os
import pickle
import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..errors import RobustPiezoError
from .problem import Problem

__all__ = [
    "Cluster",
    "ClusterError",
    "InProcess",
    "LocalProcesses",
    "available_cores",
    "check_address",
    "check_serialisable",
]


class ClusterError(RobustPiezoError):
    """A dask cluster that cannot be used: ``distributed`` missing, or no scheduler answering."""


def available_cores() -> int:
    """The cores this process may run on (a container or ``taskset`` may allow fewer)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def check_serialisable(problems: Sequence[Problem], dumps: Callable[[Any], bytes]) -> None:
    """Refuse, before any work, a problem whose constraints do not pickle with ``dumps``.

    The message names the constraint and says what a remote constraint must be.
    """
    for problem in problems:
        for c in problem.constraints:
            for what, obj in (("func", c.func), ("gradient", c.gradient)):
                try:
                    dumps(obj)
                except Exception as exc:
                    raise ValueError(
                        f"constraint {c.name}: its {what} {obj!r} cannot be sent to worker processes ({exc}); "
                        "a remote constraint must be a module-level function, a ModelQuantity, or a closure "
                        "over picklable data (or run with workers=1)"
                    ) from None
        try:
            dumps(problem)
        except Exception as exc:
            raise ValueError(f"{problem.name}: the problem cannot be sent to worker processes ({exc})") from None


# ------------------------------------------------------------------------- in process
class InProcess:
    """Run each task when it is submitted, in this process."""

    slots = 1  # tasks in flight: the driver checks its stops between tasks

    def __init__(self, problems: Sequence[Problem], should_stop: Callable[[], bool] | None = None) -> None:
        self.problems = list(problems)
        self.should_stop = should_stop  # checked between the levels of a task too

    def submit(self, which: int, task: Any) -> cf.Future:
        from .execution import subpave

        fut: cf.Future = cf.Future()
        fut.set_result(subpave(self.problems[which], task, self.should_stop))  # KeyboardInterrupt propagates
        return fut

    def lost(self, exc: BaseException) -> bool:
        return False

    def restart(self) -> bool:
        return False

    def abandon(self) -> None:
        pass

    def close(self) -> None:
        pass


# -------------------------------------------------------------------- local processes
_INSTALLED: list[Problem] = []  # the problems of this worker process (set by _worker_start)


def _die_with_parent(parent: int) -> None:
    """Make this worker process end when ``parent`` (the driver) does.

    Linux: the kernel sends SIGKILL when the parent dies (prctl PR_SET_PDEATHSIG = 1);
    the parent may have died before the call, hence the check of getppid after it.
    Elsewhere: a daemon thread polls getppid every 0.5 s and exits the process when the
    parent has changed (the worker is then re-parented).
    """
    armed = False
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0
    if os.getppid() != parent:
        os._exit(1)
    if armed:
        return

    def watch() -> None:
        import time

        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="robustpiezo-parent-watch", daemon=True).start()


def _worker_start(problems: Sequence[Problem] | bytes, parent: int) -> None:
    """Initialiser of a local worker process: die with the driver, ignore Ctrl-C (the
    driver handles it and reports the tasks in flight as boundary), keep the problems
    (inherited through fork, or pickled bytes under spawn)."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _INSTALLED[:] = list(pickle.loads(problems) if isinstance(problems, bytes) else problems)


def _run_installed(which: int, task: Any, sink: tuple[int, int] | None = None) -> Any:
    from .execution import subpave

    result = subpave(_INSTALLED[which], task)
    return result if sink is None else _sink(result, *sink)


#: the box arrays of a sub-paving, in the order they are written to a sink
_SUNK = ("inside", "boundary", "outside", "margin")


def _sink(result: Any, parent: int, fd: int) -> Any:
    """Write the box arrays of ``result`` (a SubPaving) into the driver's memory file
    ``fd`` (a ``memfd`` of process ``parent``, opened here through ``/proc``) and return
    the result with each array replaced by its place there, ``(offset, shape)``.

    Through the pool's pipe, a result is pickled (a copy), written and read in pieces,
    gathered into one buffer and unpickled (two more copies in the driver): measured
    3 ms of driver CPU per MB (a 400 MB result, one worker), about 1.6 s of the driver's
    CPU on the 5-D benchmark query's 540 MB of results, while both cores run the tasks.
    Written here, the bytes are copied once (into the file's pages) and the driver maps
    them. Where the file cannot be opened (no ``/proc``), the result goes through the
    pipe as before.
    """
    import dataclasses

    import numpy as np

    try:
        out = os.open(f"/proc/{parent}/fd/{fd}", os.O_WRONLY | os.O_TRUNC | os.O_CLOEXEC)
    except OSError:
        return result
    places = {}
    try:
        at = 0
        for key in _SUNK:
            arr = np.ascontiguousarray(getattr(result, key), dtype=np.float64)
            places[key] = (at, arr.shape)
            view = memoryview(arr.reshape(-1)).cast("B") if arr.nbytes else b""
            while view:
                view = view[os.write(out, view) :]
            at += arr.nbytes
    except OSError:  # e.g. no memory left for the file's pages: the pipe, as without one
        return result
    finally:
        os.close(out)
    return dataclasses.replace(result, **places)


def _unsink(result: Any, fd: int) -> Any:
    """The result of :func:`_sink` with its arrays back: read-only views of the memory
    file ``fd`` mapped (the mapping lives as long as the arrays; ``fd`` is closed by the
    caller). A result that came through the pipe is returned as it is."""
    import dataclasses
    import mmap

    import numpy as np

    if not isinstance(result.inside, tuple):
        return result
    size = max(off + 8 * int(np.prod(shape)) for off, shape in (getattr(result, k) for k in _SUNK))
    if size == 0:
        return dataclasses.replace(result, **{k: np.zeros(getattr(result, k)[1]) for k in _SUNK})
    flags = mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0)  # the pages mapped at once, not one fault each
    mem = mmap.mmap(fd, size, flags=flags, prot=mmap.PROT_READ)
    arrays = {}
    for key in _SUNK:
        off, shape = getattr(result, key)
        n = int(np.prod(shape))
        arrays[key] = np.frombuffer(mem, dtype=np.float64, count=n, offset=off).reshape(shape)
    return dataclasses.replace(result, **arrays)


def _memory_file(task: Any) -> int | None:
    """A memory file (Linux ``memfd``: no name, freed when its last user closes it) for
    the result of ``task`` (:func:`_sink`), or None where there is none."""
    if not hasattr(os, "memfd_create") or not os.path.isdir(f"/proc/{os.getpid()}/fd"):
        return None
    try:
        return os.memfd_create(f"robustpiezo-task-{getattr(task, 'index', 0)}", os.MFD_CLOEXEC)
    except OSError:
        return None


def _received(inner: cf.Future, fd: int) -> cf.Future:
    """A future of the result of ``inner`` with its arrays read back from ``fd``
    (:func:`_unsink`); ``fd`` is closed once the result is mapped, or the task failed or
    was cancelled. Cancelling the returned future cancels ``inner``."""
    out: cf.Future = cf.Future()
    # each future reaches the other only through these lists, emptied once ``inner`` is
    # done: neither a reference cycle nor the pool's own reference to ``inner`` (kept
    # until its next result) keeps ``out``, and the result it holds, alive once the
    # driver has dropped it, so that the merge frees each result when it has copied it
    held, target = [inner], [out]

    def done(f: cf.Future) -> None:
        to = target.pop()
        held.clear()
        try:
            if f.cancelled():
                to.cancel()
                return
            exc = f.exception()
            if exc is not None:
                with contextlib.suppress(cf.InvalidStateError):
                    to.set_exception(exc)
                return
            try:
                result = _unsink(f.result(), fd)
            except Exception as err:  # the result could not be read back: the task failed
                with contextlib.suppress(cf.InvalidStateError):
                    to.set_exception(err)
                return
            with contextlib.suppress(cf.InvalidStateError):  # cancelled by the driver meanwhile
                to.set_result(result)
        finally:
            os.close(fd)

    def cancel_inner(f: cf.Future) -> None:
        if f.cancelled() and held:
            held[0].cancel()

    out.add_done_callback(cancel_inner)
    inner.add_done_callback(done)
    return out


class LocalProcesses:
    """A ``ProcessPoolExecutor`` of ``workers`` processes, started at the first task."""

    def __init__(self, problems: Sequence[Problem], workers: int) -> None:
        self.problems = list(problems)
        self.workers = workers
        self.slots = 2 * workers  # one queued behind each running task
        methods = mp.get_all_start_methods()
        # fork: the workers inherit the problem (closures need not pickle); elsewhere the
        # problem goes through the initialiser's arguments as bytes, pickled with
        # cloudpickle where it is installed (it takes closures, as for dask)
        self.context = mp.get_context("fork" if "fork" in methods else "spawn")
        self.payload: Sequence[Problem] | bytes = self.problems
        if self.context.get_start_method() != "fork":
            try:
                from cloudpickle import dumps
            except ImportError:
                dumps = pickle.dumps
            check_serialisable(self.problems, dumps)
            self.payload = dumps(self.problems)
        self.pool: cf.ProcessPoolExecutor | None = None
        self.restarts = 0

    def _start(self) -> cf.ProcessPoolExecutor:
        if self.pool is None:
            self.pool = cf.ProcessPoolExecutor(
                self.workers, mp_context=self.context, initializer=_worker_start, initargs=(self.payload, os.getpid())
            )
        return self.pool

    def submit(self, which: int, task: Any) -> cf.Future:
        from .execution import _deferred_interrupt

        # the first submission forks the workers: a Ctrl-C that lands in an at-fork hook
        # (logging has one) would be printed and ignored, so it is held until after
        with _deferred_interrupt():
            try:
                pool = self._start()
            except BrokenProcessPool as exc:  # lost for good (no restart left): as a lost task
                fut: cf.Future = cf.Future()
                fut.set_exception(exc)
                return fut
            fd = _memory_file(task)
            try:
                inner = pool.submit(_run_installed, which, task, None if fd is None else (os.getpid(), fd))
            except BrokenProcessPool as exc:
                if fd is not None:
                    os.close(fd)
                fut = cf.Future()
                fut.set_exception(exc)
                return fut
        if fd is None:
            return inner
        return _received(inner, fd)

    def lost(self, exc: BaseException) -> bool:
        return isinstance(exc, BrokenProcessPool)

    def restart(self) -> bool:
        """A new pool after a lost worker (at most twice per paving)."""
        if self.restarts >= 2:
            return False
        self.restarts += 1
        self.abandon()
        return True

    def abandon(self) -> None:
        """Give up the tasks in flight: end the worker processes now (a new pool starts
        at the next task)."""
        pool, self.pool = self.pool, None
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())  # private, stable since 3.8
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(2.0)

    def close(self) -> None:
        pool, self.pool = self.pool, None
        if pool is not None:
            pool.shutdown(wait=True)


# ------------------------------------------------------------------------ dask cluster
#: a scheduler address: PROTOCOL://HOST:PORT, HOST a name, an IPv4 or a [bracketed] IPv6
_ADDRESS = re.compile(r"(tcp|tls|ws|wss|ucx)://(\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]]+):(\d{1,5})/?")


def check_address(scheduler: Any) -> tuple[str, int]:
    """``(host, port)`` of a scheduler address ``PROTOCOL://HOST:PORT`` (port 1-65535), or
    :class:`ClusterError` naming it (checked before anything is imported or connected)."""
    m = _ADDRESS.fullmatch(scheduler) if isinstance(scheduler, str) and len(scheduler) <= 300 else None
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        shown = scheduler if not isinstance(scheduler, str) or len(scheduler) <= 60 else scheduler[:60] + "..."
        raise ClusterError(f"--scheduler = {shown!r}: not an address of the form tcp://HOST:PORT (PORT in 1-65535)")
    return m.group(2).strip("[]"), int(m.group(3))



def connect(scheduler: str, timeout: float = 5.0) -> Any:
    """A ``distributed.Client`` of the scheduler at ``scheduler`` (e.g. ``tcp://host:8786``).

    Raises :class:`ClusterError` naming the extra when ``distributed`` is not
    installed, and naming the address when no scheduler answers within ``timeout`` s.
    """
    # a malformed or unreachable address is refused here: dask's Client raises for it only
    # after half-building itself, and that half-built client then blocks the exit for 10 s
    # (and prints a traceback from its __del__) while it gives up on the connection
    host, port = check_address(scheduler)  # before the (slow) import of distributed
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError(
            f"scheduler {scheduler}: dask.distributed is not installed (pip install 'robustpiezo[distributed]')"
        ) from None
    import socket

    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__)
        raise ClusterError(
            f"--scheduler = {scheduler}: nothing listens there ({reason}, waited at most {timeout:g} s)"
        ) from None
    made: list[Any] = []

    class _Client(Client):  # type: ignore[misc]
        """Client that can be dropped at once when its constructor fails (see _abandon)."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            made.append(self)
            super().__init__(*args, **kwargs)

    try:
        return _Client(scheduler, timeout=f"{timeout}s", set_as_default=False)
    except Exception as exc:  # whatever the peer sent (garbage can end in a MemoryError): no scheduler
        for client in made:
            _abandon(client)
        detail = " ".join(str(exc).split())[:160]
        raise ClusterError(
            f"--scheduler = {scheduler}: no dask scheduler answered within {timeout:g} s "
            f"({type(exc).__name__}: {detail})"
        ) from None


def _abandon(client: Any) -> None:
    """Drop a Client whose constructor failed: something accepted the connection but no
    scheduler answered. Left alone, its ``__del__`` waits 10 s at exit for the dead
    connection and then prints a traceback; here it is closed with a short timeout and
    marked closed, so that ``__del__`` has nothing left to do."""
    with contextlib.suppress(Exception):
        client.close(timeout=0.5)
    with contextlib.suppress(Exception):
        client.status = "closed"
    with contextlib.suppress(Exception):
        client._loop_runner.stop()


async def _workers_answer(addresses: Sequence[str], timeout: float) -> bool:
    """Whether a dask connection (with its handshake) to every worker address opens from
    here within ``timeout`` s (all tried at once, on the client's event loop)."""
    import asyncio

    from distributed.comm import connect as dask_connect

    async def answers(address: str) -> bool:
        try:
            comm = await dask_connect(address, timeout=timeout)
        except Exception:
            return False
        with contextlib.suppress(Exception):
            await comm.close()
        return True

    return all(await asyncio.gather(*(answers(a) for a in addresses)))


def gathers_direct(client: Any, timeout: float = 1.0) -> bool:
    """Whether results should come straight from the workers rather than through the scheduler.

    The client's own ``direct_to_workers`` when it was set (True/False); else True when every
    worker answers a connection from this process within ``timeout`` s (a ``LocalCluster``,
    or a cluster on a network the driver is part of). Through the scheduler, each result
    crosses the network twice and the scheduler's event loop relays every byte: measured
    on a ``LocalCluster`` (scheduler, nannies and client in the driver process;
    ``benchmarks/bench_dask_overhead.py transfer``, load 8.5), 1.0 ms of driver CPU and
    0.5 ms of worker CPU per MB of results gathered directly, against 4.3 and 3.1 ms
    through the scheduler. A worker that joins later and does not answer is
    no loss: dask then falls back to the scheduler for its keys.
    """
    setting = getattr(client, "direct_to_workers", None)
    if setting is not None:
        return bool(setting)
    workers = list(client.scheduler_info().get("workers", {}))
    if not workers:
        return False
    try:
        return bool(client.sync(_workers_answer, workers, timeout))
    except Exception:
        return False


def _held(problem: Problem) -> Problem:
    """The task whose result is ``problem`` on a dask worker (see :class:`Cluster`)."""
    return problem


class Cluster:
    """Tasks on a dask cluster; the problems held by the workers as computed data.

    Each problem is the result of a task that returns it (:func:`_held`), computed once
    and fetched by each worker that needs it (a few kB, once per worker), not scattered:
    scattered data has no recipe, so a worker lost mid-run took the only copy the
    scheduler knew of with it and every task depending on it was cancelled
    (``FutureCancelledError``, seen under load in the fault test), while a computed
    result the scheduler recomputes. Each task is one ``client.submit`` whose
    arguments are that future and the task's boxes; its result, a
    :class:`~robustpiezo.paving.execution.SubPaving` of a few contiguous arrays (pickled
    out of band: no copy into a pickle stream), is gathered once, straight from the
    worker when :func:`gathers_direct` allows, and handed to the driver through a
    ``concurrent.futures`` future. Cancelling that future cancels the dask task.
    """

    def __init__(self, problems: Sequence[Problem], client: Any, own: bool = False) -> None:
        import cloudpickle

        check_serialisable(problems, cloudpickle.dumps)
        self.client, self.own = client, own
        self.refs = [client.submit(_held, p, pure=False) for p in problems]
        self.direct = gathers_direct(client)
        self.pending: set[Any] = set()  # dask futures of the tasks not gathered yet
        workers = len(client.scheduler_info().get("workers", {})) or 1
        self.slots = 4 * workers

    def submit(self, which: int, task: Any) -> cf.Future:
        from .execution import subpave

        remote = self.client.submit(subpave, self.refs[which], task, pure=False)
        self.pending.add(remote)
        out: cf.Future = cf.Future()

        def cancel_remote(f: cf.Future) -> None:
            if f.cancelled():
                self.pending.discard(remote)
                remote.cancel()

        out.add_done_callback(cancel_remote)
        self.client.loop.add_callback(self._deliver, remote, out)
        return out

    async def _deliver(self, remote: Any, out: cf.Future) -> None:
        """On the client's event loop: wait for the task, gather its result, pass it on
        (the task's own exception, a ``KilledWorker`` included, passes on as it is)."""
        try:
            result = await self.client.gather(remote, direct=self.direct, asynchronous=True)
        except BaseException as exc:  # every outcome goes to the driver's future
            with contextlib.suppress(cf.InvalidStateError):
                out.set_exception(exc)
        else:
            with contextlib.suppress(cf.InvalidStateError):  # cancelled by the driver meanwhile
                out.set_result(result)
        finally:
            self.pending.discard(remote)  # once the driver drops its future, the worker frees the result

    def lost(self, exc: BaseException) -> bool:
        """A task the cluster lost: its worker died more often than the scheduler
        retries (``KilledWorker``), or it was cancelled by the cluster, not by the driver
        (a future the driver cancels never reaches :func:`_run_tasks` as a result);
        its sub-box is then reported as boundary."""
        try:
            from distributed.client import FutureCancelledError
            from distributed.scheduler import KilledWorker
        except ImportError:  # pragma: no cover - distributed is there when a Cluster is
            return False
        return isinstance(exc, KilledWorker | FutureCancelledError)

    def restart(self) -> bool:
        return False  # the scheduler has retried already

    def abandon(self) -> None:
        """Cancel every task not gathered yet (the driver has cancelled their futures)."""
        pending, self.pending = list(self.pending), set()
        if pending:
            with contextlib.suppress(Exception):
                self.client.cancel(pending)

    def close(self) -> None:
        self.abandon()
        with contextlib.suppress(Exception):
            self.client.cancel(self.refs)
        if self.own:
            with contextlib.suppress(Exception):
                self.client.close()
