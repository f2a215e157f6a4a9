"""Where Newton starts a sub-step (``[solver] first_iterate``), the same on both engines.

"previous": at x_{n-1}. "extrapolated": at x0 = x_{n-1} + (dt_n / dt_{n-1}) (x_{n-1} - x_{n-2}),
the last converged sub-step's velocity carried over dt_n, with the constraints of this sub-step
applied to the increment (fixed DOFs stay, a slave moves with its master: spec 2.6.2, eq.
27-30). The engine uses x0 only when every element keeps det Fe > 0 there and the problem's
parts allow the whole step x_{n-1} -> x0 (a barrier's collision-free fraction, packing's step
limit); else it starts at x_{n-1}. The first iterate is only where Newton starts: the sub-step's
solution, to the Newton tolerance (``morphofold.convergence``), does not depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphofold.constraints import ReducedDofs

__all__ = ["FIRST_ITERATES", "StepHistory", "check_first_iterate"]

#: the values of ``[solver] first_iterate``
FIRST_ITERATES = ("previous", "extrapolated")


def check_first_iterate(name: str) -> str:
    if name not in FIRST_ITERATES:
        raise ValueError(f"first_iterate must be one of {', '.join(FIRST_ITERATES)}, not {name!r}")
    return name


@dataclass
class StepHistory:
    """The last converged sub-step (x_{n-2} -> x_{n-1} over dt_{n-1}), for the extrapolated first
    iterate of the next one."""

    start_um: np.ndarray | None = None  # (3 N,) x_{n-2}
    end_um: np.ndarray | None = None  # (3 N,) x_{n-1}
    dt_s: float = 0.0

    def remember(self, start_flat: np.ndarray, end_flat: np.ndarray, dt_s: float) -> None:
        self.start_um, self.end_um, self.dt_s = np.array(start_flat, float), np.array(end_flat, float), float(dt_s)

    def extrapolated(self, previous_flat: np.ndarray, dt_s: float,
                     reduced: ReducedDofs | None = None) -> np.ndarray | None:
        """(3 N,) x0 (µm) for a sub-step of dt_s (s) from ``previous_flat``, or None when the
        last converged sub-step did not end there (a state updater moved the nodes between
        steps, a resumed run, the first step): then Newton starts from x_{n-1}. ``reduced``:
        this sub-step's constraints, applied to the increment."""
        previous_flat = np.asarray(previous_flat, float).reshape(-1)
        if self.end_um is None or self.dt_s <= 0 or not np.array_equal(self.end_um, previous_flat):
            return None
        increment = (dt_s / self.dt_s) * (previous_flat - self.start_um)
        if reduced is not None:
            increment[reduced.fixed_dofs] = 0.0
            increment[reduced.slave_dofs] = increment[reduced.master_dofs]
        return previous_flat + increment
