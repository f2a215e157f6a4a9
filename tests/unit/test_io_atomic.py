"""Atomic writes and output-folder preparation."""

from __future__ import annotations

import os
import stat

import pytest

from morphofold.io.atomic import (
    OutputDirError,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    prepare_output_dir,
)


def test_atomic_write_creates_and_replaces(tmp_path):
    target = tmp_path / "summary.json"
    atomic_write_text(target, "old\n")
    assert target.read_text() == "old\n"
    atomic_write_bytes(target, b"new\x00bytes")
    assert target.read_bytes() == b"new\x00bytes"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_atomic_path_temp_is_in_same_folder_and_keeps_suffix(tmp_path):
    target = tmp_path / "frame.vtu"
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".vtu" and tmp.name.startswith(".")
        assert tmp.exists() and not target.exists()
        tmp.write_text("content")
    assert target.read_text() == "content" and not tmp.exists()


def test_exception_inside_atomic_path_keeps_old_content_and_leaves_no_file(tmp_path):
    target = tmp_path / "series.pvd"
    target.write_text("complete old index")
    with pytest.raises(RuntimeError, match="killed mid-write"):
        with atomic_path(target) as tmp:
            tmp.write_text("half a new ind")
            raise RuntimeError("killed mid-write")
    assert target.read_text() == "complete old index"
    assert [p.name for p in tmp_path.iterdir()] == ["series.pvd"]


def test_exception_inside_atomic_path_creates_nothing_for_new_file(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(tmp_path / "new.npz") as tmp:
            tmp.write_bytes(b"partial")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_respects_umask_not_private_tempfile_mode(tmp_path):
    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "log.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_atomic_path_needs_existing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        with atomic_path(tmp_path / "missing" / "f.txt"):
            pass


def test_prepare_output_dir_creates_missing_and_accepts_empty(tmp_path):
    out = prepare_output_dir(tmp_path / "a" / "b", overwrite=False)
    assert out.is_dir() and out.is_absolute()
    assert prepare_output_dir(out, overwrite=False) == out


def test_prepare_output_dir_refuses_non_empty_without_overwrite(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with pytest.raises(OutputDirError) as info:
        prepare_output_dir(out, overwrite=False)
    message = str(info.value)
    assert str(out) in message and "--overwrite" in message and "\n" not in message
    assert (out / "summary.json").exists()


@pytest.mark.parametrize("marker", ["summary.json", "scenario.toml", "checkpoints"])
def test_prepare_output_dir_overwrite_clears_morphofold_folder(tmp_path, marker):
    out = tmp_path / "run"
    (out / "frames").mkdir(parents=True)
    (out / "frames" / "frame_000000.vtu").write_text("x")
    if marker == "checkpoints":
        (out / marker).mkdir()
    else:
        (out / marker).write_text("x")
    outside = tmp_path / "precious"
    outside.mkdir()
    (outside / "keep.txt").write_text("keep")
    (out / "link").symlink_to(outside, target_is_directory=True)
    assert prepare_output_dir(out, overwrite=True) == out
    assert out.is_dir() and list(out.iterdir()) == []
    # A symbolic link inside is removed, its target untouched.
    assert (outside / "keep.txt").read_text() == "keep"


def test_prepare_output_dir_overwrite_refuses_unrelated_folder(tmp_path):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("years of work")
    with pytest.raises(OutputDirError, match="does not look like a morphofold output folder"):
        prepare_output_dir(out, overwrite=True)
    assert (out / "chapter1.tex").read_text() == "years of work"


def test_prepare_output_dir_overwrite_refuses_working_folder_and_git(tmp_path, monkeypatch):
    project = tmp_path / "project"
    (project / "src").mkdir(parents=True)
    (project / "scenario.toml").write_text("# the user's own scenario")
    monkeypatch.chdir(project / "src")
    with pytest.raises(OutputDirError, match="working folder"):
        prepare_output_dir(project, overwrite=True)
    monkeypatch.chdir(tmp_path)
    (project / ".git").mkdir()
    with pytest.raises(OutputDirError, match="git checkout"):
        prepare_output_dir(project, overwrite=True)
    assert (project / "scenario.toml").exists() and (project / "src").is_dir()


def test_prepare_output_dir_refuses_a_file(tmp_path):
    f = tmp_path / "out"
    f.write_text("x")
    with pytest.raises(OutputDirError, match="not a folder"):
        prepare_output_dir(f, overwrite=True)
