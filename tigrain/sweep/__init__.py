"""Sweeps: many runs of one base scene, planned and checked up front, run in parallel, resumable.

The stages, a module each:

* :mod:`~tigrain.sweep.spec`: :func:`load_sweep` reads and checks a sweep file
  (``docs/sweeps.md``); :func:`expand` lays it out as runs with stable ids;
* :mod:`~tigrain.sweep.plan`: :func:`plan` validates every run's scene and reads what the
  output folder already holds, through a :class:`Reader` of recordings;
* :mod:`~tigrain.sweep.dispatch`: :func:`dispatch` runs the runs still to do on a Dask
  cluster or one after another; :mod:`~tigrain.sweep.worker` is what a worker does with
  them; :mod:`~tigrain.sweep.cluster` reaches an existing cluster, checks its workers run
  this code and watches them come and go; :mod:`~tigrain.sweep.progress` reports them;
* :mod:`~tigrain.sweep.table`: :func:`result_row`, :func:`write_tables` and
  :func:`format_rows` make the table, one row per run.
"""

from .cluster import ClusterError, check_workers, code_identity, connect
from .dispatch import batches, default_workers, dispatch
from .plan import Reader, RunSpec, check_recording, plan, recording_state
from .progress import SweepProgress
from .spec import ID_NAMES, PROCESS_KEYS, Sweep, SweepError, check_key, expand, load_sweep, run_id
from .table import (PROVENANCE_COLUMNS, ROW_COLUMNS, SUMMARY_COLUMNS, format_rows, result_row,
                    short_error, skipped_rows, write_tables)
from .worker import SETUPS_FOLDER, WORKER_ENV, execute_batch, make_task

__all__ = [
    "SweepError", "Sweep", "Reader", "RunSpec", "load_sweep", "check_key", "expand", "plan",
    "run_id", "check_recording", "recording_state", "result_row", "skipped_rows", "ROW_COLUMNS",
    "SUMMARY_COLUMNS", "PROVENANCE_COLUMNS", "write_tables", "format_rows", "execute_batch",
    "make_task", "batches", "dispatch", "SweepProgress", "WORKER_ENV", "SETUPS_FOLDER",
    "default_workers", "short_error", "ID_NAMES", "PROCESS_KEYS", "ClusterError", "connect",
    "code_identity", "check_workers",
]
