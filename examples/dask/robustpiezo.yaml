# dask config for a robustpiezo paving: DASK_CONFIG=examples/dask for the scheduler and the
# workers (`dask scheduler`, `dask worker ...`); benchmarks/bench_sivia.py loads this file
# for its LocalCluster. A paving is a batch of CPU-bound tasks: every setting below stops
# periodic work that such a batch does not need, or that costs the tasks page faults.
# Idle costs are from `benchmarks/bench_dask_overhead.py idle` (percent of a core, one
# 15-20 s sample per setting, on the shared 2-core machine at load 5-9, so +-1 %; "driver":
# the process holding a LocalCluster's scheduler, its two nannies and the client). With
# dask's defaults (profiler off) the driver spent 4.3-6.3 % and each worker 2.1-3.3 %; with
# this whole file 0.9-1.3 % and 0.4-0.5 %. Results gathered straight from the workers (as
# robustpiezo does when it can reach them) cost 1.0 ms of driver CPU and 0.5 ms of worker
# CPU per MB, against 4.3 and 3.1 ms through the scheduler (`... transfer`, load 8.5).
distributed:
  admin:
    # Every server (scheduler, each nanny, each worker) checks its event loop's health
    # every 20 ms; the check only serves a warning when the loop was blocked longer than
    # the tick limit (3 s), which a 1 s check still gives. Idle: driver 4.3 -> 2.4 % and
    # 6.3 -> 3.3 % (two runs), each worker 2.2 -> 1.0 % and 3.2 -> 1.2 %.
    tick:
      interval: 1s
    # Every server samples CPU, memory, network and disk counters (psutil) every 500 ms
    # for the dashboard and the heartbeats' metrics; the memory limits read the process
    # memory themselves. Idle: driver 4.3 -> 3.0 %, each worker 2.2 -> 1.9 % (at 10 s:
    # within the noise).
    system-monitor:
      interval: 60s
  scheduler:
    # The active memory manager runs every 2 s and drops "extra" replicas: among them the
    # copies of the query each worker fetched once, so that no task has to fetch it
    # again. Off (its idle cost is within the noise: driver 4.3 -> 3.4 % in one
    # run, 6.3 -> 7.5 % in another).
    active-memory-manager:
      start: false
    # Work stealing is left on: it rebalances queued tasks when a worker runs dry (no
    # measurable idle cost).
  nanny:
    # dask workers hand freed memory above 64 kB back to the system at once; the paving's
    # short-lived arrays then cost page faults (measured: 0.27 s of system time on a 0.4 s
    # task of the 4-D benchmark query, 0.05-0.13 s with this threshold).
    # Setting the trim threshold also freezes glibc's mmap threshold at 128 kB (in a plain
    # process it adapts), so every larger temporary array is mapped and unmapped again: it
    # is fixed at its 32 MB ceiling (4-D query, 2 workers: 0.15-0.23 s of system time and
    # 0.34-0.38e5 minor faults per worker, against 0.62-0.64 s and 3.1-3.3e5 without).
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: 1073741824
      MALLOC_MMAP_THRESHOLD_: 33554432
  worker:
    memory:
      # The worker (spill, pause) and its nanny (terminate) read the worker's memory every
      # 100 ms; every 1 s still acts on a paving's memory in time (pave refuses beforehand
      # a query whose estimated boxes would not fit). Idle: driver 4.3 -> 3.9 % and
    # 6.3 -> 5.8 %, each worker 3.2 -> 2.6 % (second run).
      monitor-interval: 1s
    # The statistical profiler samples the worker's threads every 10 ms; on the 4-D query
    # (2 workers, loaded machine) the workers spent 13.5 s of CPU with it and 10.6 s
    # without, for 9-10 s of the tasks' own CPU: off.
    profile:
      enabled: false
