# dask config for the workers of a robustpiezo paving (DASK_CONFIG=examples/dask dask worker ...).
# dask workers hand freed memory above 64 kB back to the system at once; the paving's
# short-lived arrays then cost page faults (measured: 0.27 s of system time on a 0.4 s
# task of the 4-D benchmark query, 0.05-0.13 s with this threshold).
# Setting the trim threshold also freezes glibc's mmap threshold at 128 kB (in a plain
# process it adapts), so every larger temporary array is mapped and unmapped again: it is
# fixed at its 32 MB ceiling (4-D query, 2 workers: 0.15-0.23 s of system time and
# 0.34-0.38e5 minor faults per worker, against 0.62-0.64 s and 3.1-3.3e5 without).
# The statistical profiler samples the worker's threads every 10 ms; on the 4-D query
# (2 workers, loaded machine) the workers spent 13.5 s of CPU with it and 10.6 s
# without, for 9-10 s of the tasks' own CPU: off.
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: 1073741824
      MALLOC_MMAP_THRESHOLD_: 33554432
  worker:
    profile:
      enabled: false
