# Dask settings for kinid grids on a batch system: copy to ~/.config/dask/jobqueue.yaml (the
# workers read it too: a home directory the compute nodes share) and fill in your site's
# queue/account. Then `SLURMCluster()` (or `PBSCluster()`) needs no arguments, and
# examples/slurm_grid.py only overrides what you pass on its command line.
#
# One batch job = one Dask worker = one process with one thread on one core: an identification
# run is single-threaded, a grid is parallel across runs. One run of a 7-joint hand needs about
# 1 GiB; 4 GiB leaves room for large recordings.
jobqueue:
  slurm:
    name: kinid-worker
    cores: 1                    # threads per job (one run at a time)
    processes: 1                # worker processes per job
    memory: "4GiB"              # per job; SLURM gets --mem from it
    walltime: "02:00:00"        # a worker lost to the walltime has its run rescheduled
    queue: null                 # your partition, e.g. "short"
    account: null               # your account, e.g. "myproject"
    interface: null             # e.g. ib0 when the nodes talk over InfiniBand
    local-directory: "$TMPDIR"  # node-local scratch for Dask's own files
    log-directory: "dask-logs"  # the jobs' stdout/stderr
    death-timeout: 120          # seconds a worker waits for the scheduler before exiting
    job-script-prologue:        # shell lines run before the worker starts
      - "export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1"
      # - "module load python/3.11"
      # - "source /path/to/kinid/.venv/bin/activate"
    job-extra-directives: []    # more #SBATCH lines, e.g. ["--constraint=cpu"]

  pbs:
    name: kinid-worker
    cores: 1
    processes: 1
    memory: "4GiB"
    walltime: "02:00:00"
    queue: null
    account: null
    interface: null
    resource-spec: "select=1:ncpus=1:mem=4GB"
    local-directory: "$TMPDIR"
    log-directory: "dask-logs"
    death-timeout: 120
    job-script-prologue:
      - "export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1"
    job-extra-directives: []

# The workers' own settings (kinid.tools.grid_executors.WORKER_CONFIG, what kinid's
# --cluster local:N uses): Dask's nanny sets MALLOC_TRIM_THRESHOLD_, which also fixes glibc's
# mmap threshold so that torch maps and unmaps its larger tensors on every allocation (a third
# more CPU time per run on the hand); and the workers' profiler samples each task every 10 ms.
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null   # null unsets it (Dask's own convention)
  worker:
    profile:
      enabled: false
