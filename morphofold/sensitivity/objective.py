"""What a gradient is taken of: an objective on the final node positions of a run.

An ``Objective`` has ``value_and_gradient(positions_um)`` on the final positions ((N, 3) µm in
the input node order; the gradient (N, 3)) and optionally ``parameter_term(values)``, a term that
depends on the parameters directly (a regularisation). ``TargetPositions`` is the plain one:
J = ½ Σ_i w_i |x_i − x_i^target|² (µm², no alignment; ``morphofold.fitting.objectives`` has the
rigidly aligned one, the midline profile and the fold positions). ``objective_from_spec`` reads
the one spec this module knows, ``positions:RUN_DIR``: TargetPositions against the final
positions of a directory written by ``morphofold run``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Objective", "TargetPositions", "ObjectiveSpecError", "objective_from_spec", "final_positions_of_run"]


@runtime_checkable
class Objective(Protocol):
    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        """J and dJ/dx (N, 3) at the final positions (N, 3) µm."""
        ...


class ObjectiveSpecError(ValueError):
    """An objective spec that names no objective (or a target that cannot be read)."""


class TargetPositions:
    """J = ½ Σ_i w_i |x_i − x_i^target|² (µm²); ``weights`` (N,) default 1."""

    def __init__(self, target_um: np.ndarray, weights: np.ndarray | None = None):
        self.target_um = np.asarray(target_um, float).reshape(-1, 3)
        n = self.target_um.shape[0]
        self.weights = np.ones(n) if weights is None else np.broadcast_to(np.asarray(weights, float), (n,)).copy()

    def value_and_gradient(self, positions_um: np.ndarray) -> tuple[float, np.ndarray]:
        x = np.asarray(positions_um, float).reshape(-1, 3)
        if x.shape != self.target_um.shape:
            raise ValueError(f"positions {x.shape} do not match the target {self.target_um.shape}")
        d = x - self.target_um
        return 0.5 * float(np.sum(self.weights[:, None] * d * d)), self.weights[:, None] * d


def final_positions_of_run(run_dir: str | Path) -> np.ndarray:
    """(N, 3) µm: the last frame's node positions of a run directory (input node order)."""
    from morphofold.io.series import INPUT_NODE_ID, PVD_NAME, read_pvd
    from morphofold.io.vtk import read_vtu

    run_dir = Path(run_dir)
    if not (run_dir / PVD_NAME).is_file():
        raise ObjectiveSpecError(f"{run_dir}: no {PVD_NAME} (not a directory written by morphofold run)")
    try:
        frames = read_pvd(run_dir / PVD_NAME)
        positions, _, point_data, _ = read_vtu(run_dir / frames[-1].file)
    except (OSError, IndexError, ValueError) as exc:
        raise ObjectiveSpecError(f"{run_dir}: cannot read the run's final positions ({exc})") from None
    ids = point_data.get(INPUT_NODE_ID)
    if ids is None:
        return np.asarray(positions, float)
    out = np.empty_like(np.asarray(positions, float))
    out[np.asarray(ids, np.int64)] = positions  # back to the input node order
    return out


def objective_from_spec(spec: str, scene=None) -> Objective:
    """The objective a spec names: ``positions:RUN_DIR`` (TargetPositions against the run's
    final positions)."""
    kind, _, arg = spec.partition(":")
    if kind == "positions" and arg:
        return TargetPositions(final_positions_of_run(arg))
    raise ObjectiveSpecError(f"objective {spec!r}: unknown spec (this build knows 'positions:RUN_DIR')")
