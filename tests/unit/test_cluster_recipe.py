"""docs/cluster.md's dask-jobqueue recipe is real code: run it up to the cluster (no job is
submitted: dask-jobqueue only writes the batch script until the cluster is scaled) and check
the SLURM script asks for what the text says - one single-threaded worker process per CPU, the
thread limits exported before the workers start."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "cluster.md"


def recipe() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    (slurm,) = [b for b in blocks if "SLURMCluster(" in b]
    # everything before the cluster is scaled or used
    return slurm.split("cluster.adapt")[0]


def test_the_slurm_recipe_builds_one_single_threaded_worker_per_cpu():
    namespace: dict = {}
    exec(compile(recipe(), str(DOC), "exec"), namespace)
    cluster = namespace["cluster"]
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH -p compute" in script and "#SBATCH -A my-project" in script
    assert script.count("--cpus-per-task=16") == 1 and "#SBATCH -t 04:00:00" in script
    (worker,) = [line for line in script.splitlines() if "tcp://" in line]  # the worker command
    assert "--nthreads 1" in worker and "--nworkers 16" in worker
    # the thread limits come before the worker command
    lines = script.splitlines()
    assert lines.index(worker) > max(i for i, line in enumerate(lines) if line.startswith("export XLA_FLAGS="))
    assert any(line.startswith("export OMP_NUM_THREADS=1") for line in lines)
