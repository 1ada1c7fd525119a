"""Where sub-pavings run: the same paving in this process, on local worker processes and on
a dask cluster; lost workers, unpicklable constraints, unreachable schedulers, and no
worker process outliving a killed driver.

A paving is a function of the query and its options only: every executor must give the
same box arrays, in the same order (the driver merges the tasks by index).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from paving_checks import assert_same_paving, xy

from robustpiezo import design
from robustpiezo.paving import ClusterError, Constraint, Problem, Uncertain, executors, pave
from robustpiezo.paving import execution as execution_module

ROOT = Path(__file__).resolve().parents[1]
#: the default design query at a resolution that keeps two workers busy for over 10 s
# fine enough that the driver is still at work when it is signalled (session 6: the
# 0.002e-3 / 0.01e-6 grid now completes in under 3 s, this one runs for over 10 s)
FINE_QUERY = ("--eps", "L=0.0005e-3", "--eps", "h=0.0025e-6")
#: split the frontier early, into a few tasks, so that small queries run as tasks
SPLIT = {"parallel_threshold": 256, "tasks": 4}


def ring(p):
    """r^2 = x^2 + y^2 (module level: pickles by reference)."""
    return p["x"] ** 2 + p["y"] ** 2


def tilted(p):
    """x + q y with an uncertain slope q."""
    return p["x"] + p["q"] * p["y"]


def _ring_problem(eps: float = 0.01) -> Problem:
    return Problem(xy(eps=eps), (Constraint("r2", ring, lo=0.25, hi=1.0),))


def _robust_problem() -> Problem:
    c = Constraint("g", tilted, lo=-1.0, hi=1.0)
    return Problem(xy(eps=0.01), (c,), (Uncertain("q", 0.5, 1.5),), {}, {"q": 2})


def _assert_identical(a, b) -> None:
    """Same boxes, same order, same margins, same completeness."""
    assert a.complete and b.complete, (a.stop_reason, b.stop_reason)
    for key in ("inside", "boundary", "outside", "inside_margin", "nominal_inside", "nominal_boundary"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert np.array_equal(x, y), key
    assert_same_paving(a, b)


@pytest.fixture
def splits(monkeypatch):
    """Counts the frontier splits of the driver (so a test knows the tasks did run)."""
    seen: list[int] = []
    original = execution_module._split

    def spy(part, tasks, options):
        out = original(part, tasks, options)
        seen.append(len(out))
        return out

    monkeypatch.setattr(execution_module, "_split", spy)
    return seen


@pytest.mark.parametrize("make", [_ring_problem, _robust_problem])
def test_local_processes_give_the_in_process_paving(make, splits):
    one = pave(make(), workers=1, **SPLIT)
    two = pave(make(), workers=2, **SPLIT)
    assert splits and all(n > 1 for n in splits)  # both ran as several tasks
    _assert_identical(one, two)


def test_small_query_starts_no_process(monkeypatch):
    started = []
    monkeypatch.setattr(executors.LocalProcesses, "_start", lambda self: started.append(1))
    pv = pave(Problem(xy(eps=0.2), (Constraint("r2", ring, hi=1.0),)), workers=2)
    assert pv.complete and not started


def test_workers_capped_at_the_cores(monkeypatch, splits):
    asked = []
    original = executors.LocalProcesses.__init__

    def spy(self, problems, workers):
        asked.append(workers)
        original(self, problems, workers)

    monkeypatch.setattr(executors.LocalProcesses, "__init__", spy)
    pave(_ring_problem(), workers=1000, **SPLIT, nominal=False)
    assert asked == [min(1000, executors.available_cores())]


class DiesOnce:
    """r^2, but the first worker process (not the driver) that evaluates it dies, once
    per paving (a flag file): a lost worker in the middle of a run."""

    def __init__(self, flag: str, driver: int) -> None:
        self.flag, self.driver = flag, driver

    def __call__(self, p):
        if os.getpid() != self.driver:
            try:
                fd = os.open(self.flag, os.O_CREAT | os.O_EXCL)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                os._exit(3)  # killed mid-task, as by the OOM killer
        return ring(p)


def test_lost_local_worker_is_retried(tmp_path, splits):
    c = Constraint("r2", DiesOnce(str(tmp_path / "died"), os.getpid()), lo=0.25, hi=1.0)
    prob = Problem(xy(eps=0.01), (c,))
    pv = pave(prob, workers=2, **SPLIT, nominal=False)
    assert (tmp_path / "died").exists()  # a worker did die
    _assert_identical(pv, pave(_ring_problem(), workers=1, **SPLIT, nominal=False))


def test_worker_lost_for_good_reports_its_boxes_as_boundary(monkeypatch, splits):
    # the runner cannot restart: the task of the lost worker is reported as boundary,
    # the other tasks as they came; nothing is dropped
    class Flaky(executors.InProcess):
        def submit(self, which, task):
            import concurrent.futures as cf

            if task.index == 1:
                fut: cf.Future = cf.Future()
                fut.set_exception(RuntimeError("worker lost"))
                return fut
            return super().submit(which, task)

        def lost(self, exc):
            return "worker lost" in str(exc)

    full = pave(_ring_problem(), workers=1, **SPLIT, nominal=False)
    monkeypatch.setattr(executors, "InProcess", Flaky)
    pv = pave(_ring_problem(), workers=1, **SPLIT, nominal=False)
    assert not pv.complete and "worker lost" in pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    assert pv.boundary_volume > full.boundary_volume
    # what the other tasks decided is what they decide in the full run
    for key in ("inside", "outside"):
        got = {tuple(b.ravel()) for b in getattr(pv, key)}
        assert got <= {tuple(b.ravel()) for b in getattr(full, key)}, key


def test_unpicklable_constraint_refused_before_the_run():
    lock = threading.Lock()
    called = []

    def holds_a_lock(p):
        called.append(1)
        with lock:
            return ring(p)

    prob = Problem(xy(eps=0.01), (Constraint("locked", holds_a_lock, hi=1.0),))
    with pytest.raises(ValueError, match=r"constraint locked.*cannot be sent"):
        executors.check_serialisable([prob], __import__("pickle").dumps)
    pytest.importorskip("cloudpickle")
    with pytest.raises(ValueError, match="constraint locked"):
        executors.check_serialisable([prob], __import__("cloudpickle").dumps)
    assert not called


def test_model_quantities_pickle():
    import pickle

    prob = design.load(None).problem()
    back = pickle.loads(pickle.dumps(prob))
    box = {**prob.fixed, **{u.name: u.nominal for u in prob.uncertain}, "L": 0.02, "h": 150e-6}
    for c, c2 in zip(prob.constraints, back.constraints, strict=True):
        a, b = c.func(box), c2.func(box)
        assert (a.lo, a.hi) == (b.lo, b.hi)


def test_executor_that_is_not_a_dask_client_is_refused():
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool, pytest.raises(TypeError, match=r"must be a distributed\.Client"):
        pave(_ring_problem(), executor=pool)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["notanaddress", "", "tcp://host", "tcp://host:8786/path", "http://host:8786"])
def test_malformed_scheduler_address_is_refused_at_once(address, monkeypatch):
    # dask's Client would raise only after half-building itself (and then block the
    # interpreter's exit for 10 s): the address is checked first, so no Client is built
    distributed = pytest.importorskip("distributed")

    def no_client(*args, **kwargs):
        raise AssertionError(f"a Client was built for the malformed address {address!r}")

    monkeypatch.setattr(distributed, "Client", no_client)
    with pytest.raises(ClusterError, match="not an address of the form tcp://HOST:PORT"):
        executors.connect(address, timeout=1.0)


def test_scheduler_that_does_not_answer_is_named(tmp_path, monkeypatch):
    # named at once: the socket probe fails, so no dask Client is built (its connection
    # attempts would wait out the timeout and then block the exit for 10 s)
    distributed = pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    built = []

    class NoClient:
        def __init__(self, *args, **kwargs):
            built.append(args)
            raise AssertionError(f"a Client was built for {address}, where nothing listens")

    monkeypatch.setattr(distributed, "Client", NoClient)
    with pytest.raises(ClusterError, match=address):
        executors.connect(address, timeout=1.0)
    assert built == []
    r = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", "design", "--scheduler", address, "--json", str(tmp_path / "o.json")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,  # a hang guard only: a refusal takes the interpreter's start-up
    )
    assert r.returncode == 2 and address in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.json").exists()


def test_missing_distributed_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(ClusterError, match=r"robustpiezo\[distributed\]"):
        executors.connect("tcp://127.0.0.1:1")


class AlwaysDies:
    """r^2, but every worker process (not the driver) that evaluates it dies."""

    def __init__(self, driver: int) -> None:
        self.driver = driver

    def __call__(self, p):
        if os.getpid() != self.driver:
            os._exit(3)
        return ring(p)


def test_workers_that_always_die_leave_boundary_not_holes():
    # the pool is restarted twice, then the tasks are given up: every one of their boxes
    # is reported as boundary, the run is marked partial, nothing is dropped
    from paving_checks import in_boxes

    c = Constraint("r2", AlwaysDies(os.getpid()), lo=0.25, hi=1.0)
    pv = pave(Problem(xy(eps=0.01), (c,)), workers=2, nominal=False, **SPLIT)
    assert not pv.complete and "worker lost" in pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    pts = np.random.default_rng(2).uniform(-2, 2, (4000, 2))
    r2 = (pts**2).sum(axis=1)
    assert in_boxes(pts[(r2 >= 0.25) & (r2 <= 1.0)], np.concatenate([pv.inside, pv.boundary])).all()
    corners = np.stack([pv.inside[:, :, 0], pv.inside[:, :, 1]])  # (2, n, d): the driver's inside boxes
    far = np.max(corners**2, axis=0).sum(axis=1)
    assert np.all(far <= 1.0)


def test_spawn_start_gives_the_same_paving(monkeypatch, splits):
    # where fork is missing (macOS, Windows) the problem reaches the workers pickled
    # (cloudpickle): a closure still runs, and the paving is the same
    monkeypatch.setattr(executors.mp, "get_all_start_methods", lambda: ["spawn"])
    methods = []
    start = executors.LocalProcesses._start

    def spy(self):
        methods.append(self.context.get_start_method())
        return start(self)

    monkeypatch.setattr(executors.LocalProcesses, "_start", spy)
    inner = ring

    def local_ring(p):  # a closure: the standard pickle refuses it
        return inner(p)

    with pytest.raises(AttributeError):
        __import__("pickle").dumps(local_ring)
    prob = Problem(xy(eps=0.01), (Constraint("r2", local_ring, lo=0.25, hi=1.0),))
    there = pave(prob, workers=2, nominal=False, **SPLIT)
    assert methods and set(methods) == {"spawn"}
    _assert_identical(pave(_ring_problem(), workers=1, nominal=False, **SPLIT), there)


# ---------------------------------------------------------------------- dask cluster
@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, protocol="tcp"
        ) as lc,
        distributed.Client(lc) as client,
    ):
        yield client


@pytest.mark.parametrize("make", [_ring_problem, _robust_problem])
def test_dask_cluster_gives_the_in_process_paving(cluster, make, splits):
    here = pave(make(), workers=1, **SPLIT)
    there = pave(make(), executor=cluster, **SPLIT)
    assert splits and all(n > 1 for n in splits)
    _assert_identical(here, there)


def test_dask_cluster_paves_a_design_spec(cluster):
    spec = design.load(None)
    here = design.solve(spec, workers=1, **SPLIT)
    there = design.solve(spec, executor=cluster, **SPLIT)
    _assert_identical(here, there)


def test_dask_scheduler_address(cluster, splits):
    address = cluster.scheduler.address
    there = pave(_ring_problem(), scheduler=address, **SPLIT, nominal=False)
    _assert_identical(pave(_ring_problem(), workers=1, **SPLIT, nominal=False), there)


def test_dask_worker_killed_mid_run(cluster, tmp_path, splits):
    # a worker process dies in the middle of a task: its nanny restarts it, the
    # scheduler runs the task again, and the paving is the same
    c = Constraint("r2", DiesOnce(str(tmp_path / "died"), os.getpid()), lo=0.25, hi=1.0)
    pv = pave(Problem(xy(eps=0.01), (c,)), executor=cluster, **SPLIT, nominal=False)
    assert (tmp_path / "died").exists()
    _assert_identical(pv, pave(_ring_problem(), workers=1, **SPLIT, nominal=False))


def test_dask_results_come_straight_from_reachable_workers(cluster):
    # the fixture's workers answer this process: results skip the scheduler; a client
    # that says otherwise is obeyed; an address where no worker listens is not reachable
    distributed = pytest.importorskip("distributed")
    assert executors.gathers_direct(cluster)
    with distributed.Client(cluster.scheduler.address, direct_to_workers=False) as via_scheduler:
        assert not executors.gathers_direct(via_scheduler)
        there = pave(_ring_problem(), executor=via_scheduler, **SPLIT, nominal=False)
    _assert_identical(pave(_ring_problem(), workers=1, **SPLIT, nominal=False), there)
    assert not cluster.sync(executors._workers_answer, [f"tcp://127.0.0.1:{_free_port()}"], 0.5)


def sleeps(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_dask_cancelled_task_is_cancelled_on_the_cluster(cluster, monkeypatch):
    # the driver gives up a task (a stop, Ctrl-C, the time limit): cancelling its future
    # cancels the dask task, and the runner keeps no reference to it
    monkeypatch.setattr(execution_module, "subpave", lambda problem, task: sleeps(task))
    runner = executors.Cluster([_ring_problem()], cluster)
    try:
        fut = runner.submit(0, 30.0)
        (remote,) = runner.pending
        assert fut.cancel()
        t = time.perf_counter()
        while remote.status != "cancelled" and time.perf_counter() - t < 120:  # a hang guard only
            time.sleep(0.05)
        assert remote.status == "cancelled" and not runner.pending
    finally:
        runner.close()


def test_dask_problem_lost_with_its_workers_is_recomputed(cluster, monkeypatch):
    # every worker holding the problem is restarted (as a lost worker): its data is gone.
    # A computed problem is computed again for the next task; a scattered one had no
    # recipe, so the task depending on it was cancelled (FutureCancelledError: the fault
    # test failed so under load)
    monkeypatch.setattr(execution_module, "subpave", lambda problem, task: (len(problem.constraints), task))
    runner = executors.Cluster([_ring_problem()], cluster)
    try:
        (ref,) = runner.refs
        cluster.wait_for_workers(2)
        first = runner.submit(0, 1).result(timeout=120)
        holders = list(cluster.who_has([ref])[ref.key])
        assert holders
        with contextlib.suppress(Exception):  # killed, as by the OOM killer: no reply comes
            cluster.run(os._exit, 1, workers=holders)
        assert runner.submit(0, 2).result(timeout=120) == (first[0], 2)
    finally:
        runner.close()
        cluster.wait_for_workers(2, timeout=120)  # the nannies have restarted them, for the next tests


def test_merge_holds_each_piece_once():
    # the driver's part first, then the tasks in order (an unfinished task as boundary);
    # each task's arrays released once copied
    rng = np.random.default_rng(1)

    def boxes(n):
        return rng.random((n, 2, 2))

    first = {"inside": boxes(2), "boundary": boxes(1), "outside": boxes(0), "margin": rng.random(2)}
    subs = [
        execution_module.SubPaving(boxes(3), boxes(2), boxes(1), rng.random(3), 1, 1, 1, True, ""),
        None,
        execution_module.SubPaving(boxes(0), boxes(4), boxes(2), rng.random(0), 1, 1, 1, True, ""),
    ]
    unfinished = boxes(5)
    shares = [execution_module.Task(i, unfinished[:, :, 0], unfinished[:, :, 1], None, None) for i in range(3)]
    expect = {
        key: np.concatenate([first[key]] + [getattr(r, key) for r in subs if r is not None])
        for key in ("inside", "outside", "margin")
    }
    expect["boundary"] = np.concatenate([first["boundary"], subs[0].boundary, unfinished, subs[2].boundary])
    results = list(subs)
    merged = execution_module._merge(dict(first), shares, results)
    assert results == [None, None, None]
    for key, want in expect.items():
        assert merged[key].shape == want.shape and np.array_equal(merged[key], want), key


@pytest.mark.skipif(not hasattr(os, "memfd_create"), reason="needs memfd_create (Linux)")
def test_result_through_a_memory_file_is_the_same():
    # a worker writes its result's arrays into the driver's memory file; the driver maps
    # them back: the same values and shapes, empty arrays included
    rng = np.random.default_rng(2)
    sub = execution_module.SubPaving(
        rng.random((5, 3, 2)), np.zeros((0, 3, 2)), rng.random((2, 3, 2)), rng.random(5), 7, 8, 9, True, "r"
    )
    fd = os.memfd_create("test")
    try:
        sunk = executors._sink(sub, os.getpid(), fd)
        assert all(isinstance(getattr(sunk, k), tuple) for k in executors._SUNK)  # no arrays left in it
        back = executors._unsink(sunk, fd)
    finally:
        os.close(fd)
    for key in executors._SUNK:
        a, b = getattr(sub, key), getattr(back, key)
        assert a.shape == b.shape and np.array_equal(a, b), key
    assert (back.evals, back.processed, back.levels, back.reason) == (7, 8, 9, "r")


def _fixed_result(which, task, sink=None):  # stands for a task's run in a worker process
    sub = execution_module.SubPaving(
        np.ones((1000, 2, 2)), np.ones((3, 2, 2)), np.zeros((0, 2, 2)), np.ones(1000), 1, 1, 1, True, ""
    )
    return sub if sink is None else executors._sink(sub, *sink)


def test_received_result_is_freed_once_dropped(monkeypatch):
    # the merge frees each result once copied (test_merge_holds_each_piece_once): nothing
    # of the executor may keep it alive, not even a reference cycle until the next
    # collection (the parent's peak memory of the 5-D benchmark query rose by 330 MB)
    import gc
    import weakref

    monkeypatch.setattr(executors, "_run_installed", _fixed_result)  # the forked worker inherits it
    pool = executors.LocalProcesses([], 1)
    gc.disable()
    try:
        fut = pool.submit(0, None)
        result = fut.result(timeout=60)
        assert np.array_equal(result.inside, np.ones((1000, 2, 2)))
        ref = weakref.ref(result)
        del fut, result
        # the pool's thread may still be returning from the callback that handed it over
        # (its frame holds it until then): a guard against a hang, not a timing
        give_up = time.monotonic() + 30
        while ref() is not None and time.monotonic() < give_up:
            time.sleep(0.01)
        assert ref() is None
    finally:
        gc.enable()
        pool.close()


def test_result_through_the_pipe_where_no_memory_file_opens(monkeypatch, splits):
    # no memory file (another platform): the results come through the pool's pipe, and the
    # paving is the same
    monkeypatch.setattr(executors, "_memory_file", lambda task: None)
    _assert_identical(pave(_ring_problem(), workers=1, **SPLIT), pave(_ring_problem(), workers=2, **SPLIT))
    rng = np.random.default_rng(3)
    sub = execution_module.SubPaving(
        rng.random((1, 2, 2)), rng.random((1, 2, 2)), rng.random((0, 2, 2)), rng.random(1), 1, 1, 1, True, ""
    )
    assert executors._sink(sub, os.getpid(), 10**6) is sub  # /proc/PID/fd/N does not open: kept as it is


# ------------------------------------------------------------ no orphan processes
def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                status = (entry / "status").read_text()
            except OSError:
                continue
            fields = dict(line.split(":\t", 1) for line in status.splitlines() if ":\t" in line)
            if fields.get("PPid", "").strip() == str(pid):
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (not reaped by a container's init) is dead
        return "\nState:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT])
def test_no_worker_outlives_a_killed_driver(sig):
    driver = subprocess.Popen(
        [sys.executable, "-m", "robustpiezo.cli", "design", *FINE_QUERY, "--workers", "2"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        workers: list[int] = []
        # the waits below are hang guards, generous for a machine at load 10: only a
        # driver that never starts its workers, never ends, or leaves one behind fails
        t = time.perf_counter()
        while time.perf_counter() - t < 120 and len(workers) < 2 and driver.poll() is None:
            time.sleep(0.05)
            workers = _children(driver.pid)
        assert workers, "the driver started no worker process"
        time.sleep(0.5)  # the workers at work (a Ctrl-C during the fork is held until after it)
        driver.send_signal(sig)
        driver.wait(timeout=120)  # SIGINT: the partial result is printed, no nominal paving
        t = time.perf_counter()
        while time.perf_counter() - t < 60 and any(_alive(w) for w in workers):
            time.sleep(0.05)
        assert not any(_alive(w) for w in workers), "a worker outlived its driver"
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
