"""A small deterministic stand-in for morphofold.analysis.analyze_run, computed from a case's final
state, so that the sweep tests check real numbers in the analysis columns of cases.csv."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def apical_height_analysis(case_dir: Path, experimental_positions=None) -> dict:
    """The RunAnalysis.to_dict() shape: 'fold' = the highest node; score = its height (µm) × 10."""
    from morphofold.io.vtk import read_vtu

    positions, _, _, _ = read_vtu(Path(case_dir) / "final.vtu")  # (N, 3) µm
    z = positions[:, 2]
    x = positions[:, 0]
    top = int(np.argmax(z))
    relative = float((x[top] - x.min()) / (x.max() - x.min()))
    offset = 0.0 if not experimental_positions else float(experimental_positions[0])
    return {
        "times_h": [],
        "final": {
            "time_h": 0.0,
            "fold_count": int(np.sum(z > z.mean())),
            "fold_relative_positions": [relative, relative / 2],
            "score_percent": float(z.max()) * 10.0 + offset,
        },
    }


def xla_work_threads() -> tuple[int, list[int]]:
    """(threads of this process that did at least a quarter of the work of a jitted matrix
    product, the CPUs it may use)."""
    import os

    import jax
    import jax.numpy as jnp
    import psutil

    a = jnp.ones((800, 800), dtype=jnp.float32)
    f = jax.jit(lambda x: (x @ x).sum())
    f(a).block_until_ready()
    p = psutil.Process()
    before = {t.id: t.user_time + t.system_time for t in p.threads()}
    for _ in range(20):
        f(a).block_until_ready()
    after = {t.id: t.user_time + t.system_time for t in p.threads()}
    used = [after[i] - before.get(i, 0.0) for i in after]
    total = sum(used)
    return sum(u > 0.25 * total for u in used), sorted(os.sched_getaffinity(0))


def missing_analysis(case_dir: Path, experimental_positions=None) -> dict:
    """What the default analysis does where morphofold.analysis.analyze_run is not there."""
    raise ImportError("cannot import name 'analyze_run' from 'morphofold.analysis'")
