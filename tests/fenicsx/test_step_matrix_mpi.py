"""K_step (morphofold.fenicsx.step_matrix) on two ranks when a block's new nonzeros lie on one
rank's rows only: the pattern grows on both ranks (a collective re-preallocation), so the run
goes on instead of one rank waiting in the next collective while the other re-preallocates
(the hang of a 2-rank Fig. 5G run at 63.5 h, before the ranks agreed), and K_step = K_r + C."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))
from morphofold.mpi_launch import mpirun_command, mpirun_environment  # noqa: E402


def test_k_step_grows_on_both_ranks_when_new_nonzeros_are_on_one_rank_s_rows(tmp_path):
    out = tmp_path / "step.npz"
    env = mpirun_environment(python_path=[HERE.parents[1]])
    # a hang is the failure this test is for: the timeout turns it into one
    subprocess.run([*mpirun_command(2), sys.executable, str(HERE / "mpi_step_matrix.py"), str(out)],
                   check=True, env=env, timeout=120, capture_output=True)
    saved = np.load(out)
    for name in ("rank0_rows", "rank1_rows", "plain"):
        np.testing.assert_array_equal(saved[name], saved[name + "_expected"])
    assert list(saved["versions"]) == [3, 3]  # K_r's pattern, then grown once for each block set
