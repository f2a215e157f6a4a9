"""Run a scenario and stop it after step K as Ctrl-C would, on every rank after the same step
(rank 0 writes OUT, the other ranks a scratch folder, as `morphofold run` does under mpirun).

    [mpirun -n 2] python tests/fenicsx/interrupted_run.py SCENE OUT K
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from morphofold.simulation.runner import run_to_directory


def main() -> None:
    scene, out, stop_step = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
    rank = int(os.environ.get("OMPI_COMM_WORLD_RANK", "0"))
    target = out if rank == 0 else Path(tempfile.mkdtemp(prefix=f"interrupted-rank{rank}-")) / "out"

    def stop_after(progress) -> None:
        if progress.event == "step" and progress.step_index >= stop_step:
            raise KeyboardInterrupt  # what the SIGINT handler raises: the runner writes a checkpoint

    try:
        run_to_directory(scene, target, progress=stop_after)
    except KeyboardInterrupt:
        return
    raise SystemExit("the run was not interrupted")


if __name__ == "__main__":
    main()
