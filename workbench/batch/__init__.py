"""Batches on Dask distributed: many videos, or long ones, on one machine or a cluster (docs/batch.md).

:func:`run` takes :class:`Job` s (from :func:`load_manifest` or :func:`fit_jobs`) and runs each as a
Dask future (:func:`~workbench.batch.tasks.run_job`), skipping jobs whose outputs are up to date,
and returns a :class:`BatchReport`. ``workbench batch fit`` / ``workbench batch edit`` are the same
from the command line. Needs the ``batch`` extra (``dask[distributed]``).
"""

from workbench.batch.manifest import Job, fit_jobs, load_manifest
from workbench.batch.tasks import is_done, run_job


def __getattr__(name):
    # The engine imports Dask; the manifest and the tasks do not (a worker imports only those).
    if name in ("run", "BatchReport", "local_cluster"):
        from workbench.batch import engine

        return getattr(engine, name)
    raise AttributeError(f"module 'workbench.batch' has no attribute {name!r}")


__all__ = ["Job", "fit_jobs", "load_manifest", "is_done", "run_job", "run", "BatchReport", "local_cluster"]
