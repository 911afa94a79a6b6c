# Dask settings for workers of a cluster of your own that run fipp (`fipp run --scheduler ADDRESS`):
#   DASK_CONFIG=configs/dask dask worker tcp://HOST:8786 --nthreads 1
# The same as fipp's local cluster (fipp_cli/pipeline/distributed.py QUIET; a test checks they agree).
# - MALLOC_TRIM_THRESHOLD_ unset: Dask sets it in its workers, and set at all it turns off glibc's
#   adaptive mmap threshold (a leave-one-out took 18 % more CPU in such a worker).
# - the stack profiler off and the housekeeping ticks slower: 11 % of a core on an idle cluster.
# See docs/flow-model.md, "One recording on several cores".
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
  worker:
    profile:
      enabled: false
    memory:
      monitor-interval: 500ms
  admin:
    tick:
      interval: 1s
    system-monitor:
      interval: 2s
      gil:
        enabled: false
