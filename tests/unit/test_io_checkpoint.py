"""Checkpoints: bit-exact round trip, corrupt files, latest valid one, pruning."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from morphofold.io.checkpoint import (
    CheckpointError,
    CheckpointStore,
    CorruptCheckpointError,
    CorruptCheckpointWarning,
    checkpoint_path,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    prune_checkpoints,
    save_checkpoint,
)


def awkward_state(seed=0):
    """Arrays that a lossy or text round trip would change."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(40, 3)) * 10.0 ** rng.integers(-300, 300, size=(40, 3))
    x[0] = [np.nan, np.inf, -np.inf]
    x[1] = [-0.0, 5e-324, np.nextafter(1.0, 2.0)]  # signed zero, smallest subnormal, 1 + ulp
    payload_nan = np.array([0x7FF8DEADBEEF0001], dtype=np.uint64).view(np.float64)
    return {
        "positions_um": x,
        "growth_Fg": rng.normal(size=(7, 6, 3, 3)),  # (E, Q, 3, 3)
        "fortran_order": np.asfortranarray(rng.normal(size=(5, 4))),
        "big_endian": rng.normal(size=6).astype(">f8"),
        "nan_payload": payload_nan,
        "node_fixed": rng.integers(0, 2, 40).astype(bool),
        "step_count": np.int64(123456789012),
        "empty": np.zeros((0, 3)),
        "float32": rng.normal(size=4).astype(np.float32),
    }


def assert_bit_identical(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()


def test_round_trip_is_bit_exact(tmp_path):
    arrays = awkward_state()
    metadata = {
        "time_s": 0.1 + 0.2,
        "dt_s": 1.0 / 3.0 * 60.0,
        "step": 120,
        "scenario_hash": "sha256:abc",
        "rng": {"bit_generator": "PCG64", "state": 2**127 + 12345},
        "layers": ["basal_ecm", "columnar"],
    }
    path = save_checkpoint(checkpoint_path(tmp_path, 120), arrays=arrays, metadata=metadata)
    assert path.name == "step_00000120.npz"
    loaded, meta = load_checkpoint(path)
    assert meta == metadata and meta["time_s"] == 0.1 + 0.2
    assert set(loaded) == set(arrays)
    for name, value in arrays.items():
        assert_bit_identical(loaded[name], np.asarray(value))
    assert [p.name for p in tmp_path.iterdir()] == ["step_00000120.npz"]


def test_refuses_objects_bad_names_and_unserialisable_metadata(tmp_path):
    p = tmp_path / "c.npz"
    with pytest.raises(CheckpointError, match="not numeric"):
        save_checkpoint(p, arrays={"x": np.array([object()])}, metadata={})
    with pytest.raises(CheckpointError, match="array name"):
        save_checkpoint(p, arrays={"__morphofold_checkpoint__": np.zeros(1)}, metadata={})
    with pytest.raises(CheckpointError, match="JSON"):
        save_checkpoint(p, arrays={}, metadata={"time_s": float("nan")})
    assert not p.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "damage",
    ["truncate_half", "truncate_tail", "flip_byte", "empty", "text", "plain_npy", "foreign_npz"],
)
def test_corrupt_checkpoint_raises_clear_error_naming_the_file(tmp_path, damage):
    path = save_checkpoint(
        tmp_path / "step_00000007.npz",
        arrays={"u": np.arange(5000, dtype=np.float64)},
        metadata={"step": 7},
    )
    data = path.read_bytes()
    if damage == "truncate_half":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "truncate_tail":
        path.write_bytes(data[:-10])
    elif damage == "flip_byte":
        i = data.index(np.float64(2500.0).tobytes())  # inside the array member's data
        path.write_bytes(data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1 :])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "text":
        path.write_text("not a checkpoint")
    elif damage == "plain_npy":
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))
    elif damage == "foreign_npz":
        with open(path, "wb") as f:
            np.savez(f, u=np.zeros(3))
    with pytest.raises(CorruptCheckpointError) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value) and "corrupt" in str(info.value)


def test_missing_checkpoint_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "step_00000001.npz")


def test_latest_checkpoint_picks_newest_valid_and_warns_on_corrupt(tmp_path):
    assert latest_checkpoint(tmp_path / "checkpoints") is None  # no folder yet
    for step in (10, 20, 30):
        save_checkpoint(
            checkpoint_path(tmp_path, step), arrays={"t": np.array(float(step))}, metadata={}
        )
    assert latest_checkpoint(tmp_path).name == "step_00000030.npz"
    # Step 100 sorts after 30 numerically (and as text), step 9 before.
    save_checkpoint(checkpoint_path(tmp_path, 100), arrays={}, metadata={})
    save_checkpoint(checkpoint_path(tmp_path, 9), arrays={}, metadata={})
    assert latest_checkpoint(tmp_path).name == "step_00000100.npz"
    # The newest is cut short by a crash (e.g. copied off a full disk): fall back to 30.
    newest = checkpoint_path(tmp_path, 100)
    newest.write_bytes(newest.read_bytes()[:50])
    with pytest.warns(CorruptCheckpointWarning, match="step_00000100.npz"):
        assert latest_checkpoint(tmp_path).name == "step_00000030.npz"
    # Files not named step_NNNNNNNN.npz are ignored.
    (tmp_path / "step_00000200.npz.bak").write_bytes(b"")
    (tmp_path / ".step_00000300.npz.0a1b.tmp.npz").write_bytes(b"")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CorruptCheckpointWarning)
        assert latest_checkpoint(tmp_path).name == "step_00000030.npz"


def test_latest_checkpoint_none_when_all_corrupt(tmp_path):
    (tmp_path / "step_00000001.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.warns(CorruptCheckpointWarning):
        assert latest_checkpoint(tmp_path) is None


def test_store_keeps_last_k_and_resumes_from_latest(tmp_path):
    store = CheckpointStore(tmp_path / "checkpoints", keep=3)
    for step in range(0, 60, 10):
        store.save(step, arrays={"x": np.full(3, step / 7.0)}, metadata={"time_s": step * 60.0})
    assert [s for s, _ in list_checkpoints(store.checkpoint_dir)] == [30, 40, 50]
    path, arrays, meta = store.load_latest()
    assert path.name == "step_00000050.npz"
    assert meta == {"time_s": 3000.0, "step": 50}
    assert_bit_identical(arrays["x"], np.full(3, 50 / 7.0))


def test_default_keep_is_three_and_prune_removes_stale_temporaries(tmp_path):
    store = CheckpointStore(tmp_path)
    assert store.keep == 3
    for step in range(5):
        save_checkpoint(checkpoint_path(tmp_path, step), arrays={}, metadata={})
    stale = tmp_path / ".step_00000005.npz.abcdef.tmp.npz"
    stale.write_bytes(b"partial")
    removed = prune_checkpoints(tmp_path, keep=2)
    assert sorted(p.name for p in removed) == sorted(
        ["step_00000000.npz", "step_00000001.npz", "step_00000002.npz", stale.name]
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["step_00000003.npz", "step_00000004.npz"]
    with pytest.raises(ValueError):
        CheckpointStore(tmp_path, keep=0)


def test_resumed_state_reproduces_uninterrupted_run(tmp_path):
    """A toy nonlinear time stepper: stop, checkpoint, reload, continue == never stopped."""

    def step(x, v, dt):
        a = -np.sin(x) - 0.1 * v**3
        return x + dt * v, v + dt * a

    x0 = np.linspace(0.0, 3.0, 50)
    v0 = np.zeros(50)
    x, v = x0.copy(), v0.copy()
    for _ in range(2000):
        x, v = step(x, v, 1e-2)
    reference = (x, v)

    store = CheckpointStore(tmp_path)
    x, v = x0.copy(), v0.copy()
    for n in range(1, 1001):
        x, v = step(x, v, 1e-2)
    store.save(1000, arrays={"x": x, "v": v}, metadata={"time_s": 1000 * 1e-2})
    del x, v
    _, arrays, meta = store.load_latest()
    x, v = arrays["x"], arrays["v"]
    for _ in range(1000):
        x, v = step(x, v, 1e-2)
    np.testing.assert_allclose(x, reference[0], rtol=0, atol=1e-10)
    assert np.array_equal(x, reference[0]) and np.array_equal(v, reference[1])
