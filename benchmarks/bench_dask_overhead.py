"""Benchmark: what a dask ``LocalCluster`` costs besides the tasks, in CPU seconds.

Run:  .venv/bin/python benchmarks/bench_dask_overhead.py [idle|transfer|all] [--seconds 20]

Needs ``robustpiezo[distributed]``. Every measurement is CPU time (user + system, from
``getrusage``) of the driver process (which holds a ``LocalCluster``'s scheduler, its
nannies and the client) and of each worker process, so it means something on a shared
machine where wall times do not.

* ``idle``: a cluster of 2 worker processes doing nothing for ``--seconds``: the periodic
  work of dask's servers, as percent of a core, with dask's defaults, with each setting
  of ``examples/dask/robustpiezo.yaml`` alone, and with the whole file.
* ``transfer``: 8 task results of 40 MB each (a ``SubPaving`` of random boxes) gathered
  through the scheduler (dask's default for a client) and straight from the workers
  (what ``robustpiezo.paving.executors.Cluster`` does when the workers answer): CPU
  milliseconds per MB in the driver and in the workers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
CONFIG = os.path.join(ROOT, "examples", "dask", "robustpiezo.yaml")


def _cpu() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def _flat(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys of the leaves of a nested config (a leaf: not a dict, or a dict of
    environment variables)."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and not key.endswith("pre-spawn-environ"):
            out.update(_flat(v, key))
        else:
            out[key] = v
    return out


def _project_config() -> dict[str, Any]:
    import yaml

    with open(CONFIG) as fh:
        return _flat(yaml.safe_load(fh))


def _cluster(config: dict[str, Any], direct: bool | None = None) -> tuple[Any, Any]:
    import dask
    from distributed import Client, LocalCluster

    dask.config.refresh()
    dask.config.set(config)
    lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, protocol="tcp")
    return lc, Client(lc, direct_to_workers=direct)


def idle(seconds: float) -> None:
    base = {"distributed.worker.profile.enabled": False}  # as in every row (its cost: see the yaml)
    project = _project_config()
    rows = [("dask defaults (profiler off)", base)]
    for key, value in project.items():
        if key.endswith("pre-spawn-environ") or key == "distributed.worker.profile.enabled":
            continue
        rows.append((f"{key} = {value}", {**base, key: value}))
    rows.append(("examples/dask/robustpiezo.yaml", project))
    print(f"idle LocalCluster of 2 workers for {seconds:g} s: CPU, % of a core")
    print(f"  {'setting':62s} {'driver':>7s} {'worker 1':>9s} {'worker 2':>9s}")
    for label, config in rows:
        lc, client = _cluster(config)
        try:
            time.sleep(2.0)  # past the start
            w0, d0 = client.run(_cpu), _cpu()
            time.sleep(seconds)
            w1, d1 = client.run(_cpu), _cpu()
        finally:
            client.close()
            lc.close()
        workers = [100 * (w1[k] - w0[k]) / seconds for k in sorted(w1)]
        print(f"  {label:62s} {100 * (d1 - d0) / seconds:7.2f} " + " ".join(f"{w:9.2f}" for w in workers))


def _result(mb: float, seed: int) -> Any:
    import numpy as np

    from robustpiezo.paving.execution import SubPaving

    n = int(mb * 2**20 / 88)  # a box (5 x 2 floats) and its margin
    rng = np.random.default_rng(seed)
    return SubPaving(rng.random((n, 5, 2)), np.zeros((0, 5, 2)), np.zeros((0, 5, 2)), rng.random(n), 1, 1, 1, True, "")


def transfer() -> None:
    from distributed import wait

    project = _project_config()
    print("8 results of 40 MB gathered one by one: CPU ms per MB of results")
    for label, direct in (("through the scheduler", False), ("straight from the workers", True)):
        lc, client = _cluster(project, direct)
        try:
            futures = [client.submit(_result, 40, i, pure=False) for i in range(8)]
            wait(futures)
            time.sleep(1.0)
            w0, d0, t0 = client.run(_cpu), _cpu(), time.perf_counter()
            total = 0.0
            for f in futures:
                r = f.result()
                total += (r.inside.nbytes + r.margin.nbytes) / 2**20
                del r
            wall = time.perf_counter() - t0
            w1, d1 = client.run(_cpu), _cpu()
        finally:
            client.close()
            lc.close()
        print(
            f"  {label:28s} driver {1000 * (d1 - d0) / total:6.2f}  workers "
            f"{1000 * sum(w1[k] - w0[k] for k in w1) / total:6.2f}  ({total:.0f} MB, wall {wall:.1f} s, "
            f"load {os.getloadavg()[0]:.1f})"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", nargs="?", choices=("idle", "transfer", "all"), default="all")
    ap.add_argument("--seconds", type=float, default=20.0, help="idle time per row")
    args = ap.parse_args()
    try:
        import distributed  # noqa: F401
    except ImportError:
        print("needs dask.distributed: pip install 'robustpiezo[distributed]'", file=sys.stderr)
        return 2
    print(json.dumps({"load": os.getloadavg()[0]}))
    if args.what in ("idle", "all"):
        idle(args.seconds)
    if args.what in ("transfer", "all"):
        transfer()
    return 0


if __name__ == "__main__":
    sys.exit(main())
