"""Many jobs and clusters: ``surfels batch`` and parallel rendering on Dask's
``distributed`` (an optional extra: ``pip install 'surfels[batch]'``).

- ``jobs``: the jobs file (TOML or CSV), each job one CLI command with its own folder;
- ``execute``: one job on a worker, committed atomically with its ``record.json``;
- ``cluster``: the LocalCluster (one single-threaded worker per core) or a scheduler,
  and each worker's numba share of its host's cores;
- ``runner``: ``run_batch``, the progress bar and the summary (table and CSV);
- ``frames``: animation frames rendered on the workers through one fitted camera.
"""

from .jobs import KINDS, Job, load_jobs
from .runner import BatchResult, run_batch, summary_table

__all__ = ["KINDS", "BatchResult", "Job", "load_jobs", "run_batch", "summary_table"]
