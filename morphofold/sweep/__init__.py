"""Parameter sweeps: a base scenario, the keys to vary, every case run on dask.distributed.

>>> from morphofold.sweep import load_sweep, run_sweep
>>> spec = load_sweep("demos/sweep_drag.toml")  # doctest: +SKIP
>>> result = run_sweep(spec, "outputs/sweep_drag", workers=2)  # doctest: +SKIP
>>> result.counts  # doctest: +SKIP
{'done': 4, 'failed': 0, 'running': 0, 'pending': 0}

Sweep-file syntax and the output folder: ``docs/sweeps.md``; clusters: ``docs/cluster.md``.
"""

from morphofold.sweep.runner import SweepProgress, SweepResult, run_sweep, start_local_cluster
from morphofold.sweep.spec import SweepCase, SweepError, SweepSpec, case_id, load_sweep, sweep_from_dict
from morphofold.sweep.table import CaseRow, read_cases_csv
from morphofold.sweep.worker import THREAD_ENV, default_analyzer, run_case

__all__ = [
    "SweepError",
    "SweepSpec",
    "SweepCase",
    "SweepProgress",
    "SweepResult",
    "CaseRow",
    "THREAD_ENV",
    "case_id",
    "load_sweep",
    "sweep_from_dict",
    "run_sweep",
    "run_case",
    "start_local_cluster",
    "default_analyzer",
    "read_cases_csv",
]
