"""End to end: a run killed mid-way and resumed leaves the same outputs as an uninterrupted one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from morphofold.io.atomic import prepare_output_dir
from morphofold.io.checkpoint import CheckpointStore
from morphofold.io.series import SeriesWriter, export_xdmf, read_pvd
from morphofold.io.summary import RunLog, RunSummary

_XY = np.array([[x, y] for x in (0.0, 10.0, 20.0) for y in (0.0, 9.0)])
_TRIS = np.array([[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])
REF = np.concatenate([np.column_stack([_XY, np.full(6, z)]) for z in (0.0, 5.0)])
ELEMENTS = np.column_stack([_TRIS, _TRIS + 6])
DT_S = 600.0
N_STEPS = 12
FRAME_EVERY = 3
CHECKPOINT_EVERY = 4


class Killed(Exception):
    """Stands in for SIGKILL / a node failure."""


def advance(x: np.ndarray) -> np.ndarray:
    # Nonlinear, so any loss of bits in the checkpoint would show in later frames.
    return x + DT_S * 1e-4 * np.tanh(np.sin(x[:, [1, 2, 0]]) * x)


def run(out, *, kill_before_step=None, resume=False):
    if not resume:
        prepare_output_dir(out, overwrite=False)
    store = CheckpointStore(out / "checkpoints", keep=2)
    if resume:
        _, arrays, meta = store.load_latest()
        x, step, t = arrays["x"], meta["step"], meta["time_s"]
        series = SeriesWriter(out, resume=True)
        series.truncate_after(t)
        summary = RunSummary.from_json(
            out / "summary.json", scenario_hash="h", resume_from_time_s=t
        )
    else:
        x, step, t = REF.copy(), 0, 0.0
        series = SeriesWriter(out, resume=False)
        summary = RunSummary(scenario_hash="h")
        series.write_frame(t, x, ELEMENTS, {"u_um": x - REF})
        store.save(step, arrays={"x": x}, metadata={"time_s": t})
        summary.to_json(out / "summary.json")
    with series, RunLog(out / "log.txt") as log:
        log.write(f"{'resumed' if resume else 'started'} at step {step}, t = {t} s")
        while step < N_STEPS:
            if step == kill_before_step:
                raise Killed
            x = advance(x)
            step += 1
            t = step * DT_S
            summary.record_step(
                time_s=t, dt_s=DT_S, newton_iterations=3, final_residual=1e-12, wall_s=0.01
            )
            if step % FRAME_EVERY == 0:
                series.write_frame(t, x, ELEMENTS, {"u_um": x - REF})
            if step % CHECKPOINT_EVERY == 0:
                store.save(step, arrays={"x": x}, metadata={"time_s": t})
                summary.to_json(out / "summary.json")
    summary.finish()
    summary.to_json(out / "summary.json")
    export_xdmf(out)


def test_killed_and_resumed_run_matches_uninterrupted_run(tmp_path):
    ref, res = tmp_path / "uninterrupted", tmp_path / "resumed"
    run(ref)
    with pytest.raises(Killed):
        run(res, kill_before_step=10)  # frames 0, 3, 6, 9 written; checkpoints 4 and 8 kept
    assert [f.time_s for f in read_pvd(res / "series.pvd")] == [0.0, 1800.0, 3600.0, 5400.0]
    run(res, resume=True)  # from step 8: frame 9 is dropped and written again

    assert (res / "series.pvd").read_bytes() == (ref / "series.pvd").read_bytes()
    frames = sorted(p.name for p in (ref / "frames").iterdir())
    assert frames == sorted(p.name for p in (res / "frames").iterdir())
    assert len(frames) == N_STEPS // FRAME_EVERY + 1
    for name in frames:  # zlib-compressed binary VTU of bit-identical arrays: same bytes
        assert (res / "frames" / name).read_bytes() == (ref / "frames" / name).read_bytes()
    assert sorted(p.name for p in (res / "checkpoints").iterdir()) == [
        "step_00000008.npz", "step_00000012.npz"
    ]

    doc_ref = json.loads((ref / "summary.json").read_text())
    doc_res = json.loads((res / "summary.json").read_text())
    assert [s["time_s"] for s in doc_res["steps"]] == [s["time_s"] for s in doc_ref["steps"]]
    assert [s["step"] for s in doc_res["steps"]] == list(range(1, N_STEPS + 1))
    assert doc_res["status"] == "completed" and len(doc_res["segments"]) == 2

    log = (res / "log.txt").read_text().splitlines()
    assert log[0].endswith("started at step 0, t = 0.0 s")
    assert log[1].endswith("resumed at step 8, t = 4800.0 s")
