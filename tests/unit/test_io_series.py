"""Time series: VTU frames + series.pvd during a run, resume truncation, XDMF export."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import h5py
import meshio
import meshio.xdmf
import numpy as np
import pytest

from morphofold.io.series import SeriesWriter, export_xdmf, read_pvd
from morphofold.io.vtk import VTK_WEDGE_ORDER, read_vtu
from morphofold.mesh.prism_mesh import reference_jacobian_determinants

# One prism column per triangle of a 2 x 2 grid, two layers, morphofold order.
_XY = np.array([[x, y] for x in (0.0, 10.0, 20.0) for y in (0.0, 9.0, 18.0)])
_TRIS = np.array(
    [[0, 3, 4], [0, 4, 1], [1, 4, 5], [1, 5, 2], [3, 6, 7], [3, 7, 4], [4, 7, 8], [4, 8, 5]]
)
REF = np.concatenate([np.column_stack([_XY, np.full(9, z)]) for z in (0.0, 4.0, 8.0)])
ELEMENTS = np.concatenate([np.column_stack([_TRIS + 9 * k, _TRIS + 9 * (k + 1)]) for k in range(2)])
assert np.all(reference_jacobian_determinants(REF, ELEMENTS) > 0)

HOUR_S = 3600.0


def state(k: int):
    """Positions and data of frame k: the tissue grows and bends a little with k."""
    pos = REF * (1.0 + 0.05 * k)
    pos[:, 2] += 0.3 * k * np.sin(pos[:, 0] / 7.0)
    point_data = {"displacement_um": pos - REF, "node_id": np.arange(len(REF), dtype=np.int64)}
    cell_data = {
        "volume_ratio": np.full(len(ELEMENTS), 1.0 + 0.1 * k),
        "layer": np.arange(len(ELEMENTS)) % 2,
    }
    return pos, point_data, cell_data


def write_frames(out, times_s, *, resume=False):
    with SeriesWriter(out, resume=resume) as series:
        for k, t in enumerate(times_s):
            pos, pd, cd = state(k)
            series.write_frame(t, pos, ELEMENTS, pd, cd)
    return series


def pvd_datasets(out):
    root = ET.parse(out / "series.pvd").getroot()  # parses as XML
    assert root.tag == "VTKFile" and root.get("type") == "Collection"
    return [(float(ds.get("timestep")), ds.get("file")) for ds in root.iter("DataSet")]


def test_pvd_lists_frames_with_times_in_seconds(tmp_path):
    times = [0.0, 0.5 * HOUR_S, 1.0 * HOUR_S, 1.0 * HOUR_S + 0.1]
    write_frames(tmp_path, times)
    assert pvd_datasets(tmp_path) == [
        (t, f"frames/frame_{i:06d}.vtu") for i, t in enumerate(times)
    ]
    text = (tmp_path / "series.pvd").read_text()
    assert 'time_unit="s"' in text and "seconds" in text
    for i in range(len(times)):
        pos, el, pd, cd = read_vtu(tmp_path / f"frames/frame_{i:06d}.vtu")
        np.testing.assert_array_equal(pos, state(i)[0])
        np.testing.assert_array_equal(el, ELEMENTS)
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [
        f"frame_{i:06d}.vtu" for i in range(len(times))
    ]


def test_pvd_times_round_trip_exactly(tmp_path):
    times = [0.1, 0.1 + 0.2, 1.0 / 3.0 * HOUR_S]
    write_frames(tmp_path, times)
    assert [f.time_s for f in read_pvd(tmp_path / "series.pvd")] == times


def test_pvd_is_current_after_every_frame(tmp_path):
    with SeriesWriter(tmp_path, resume=False) as series:
        for k in range(3):
            pos, pd, cd = state(k)
            series.write_frame(60.0 * k, pos, ELEMENTS, pd, cd)
            # A crash right now would leave an index listing exactly the frames written.
            assert [t for t, _ in pvd_datasets(tmp_path)] == [60.0 * i for i in range(k + 1)]


def test_times_must_increase(tmp_path):
    with SeriesWriter(tmp_path, resume=False) as series:
        series.write_frame(10.0, REF, ELEMENTS)
        with pytest.raises(ValueError, match="truncate_after"):
            series.write_frame(10.0, REF, ELEMENTS)
    assert len(pvd_datasets(tmp_path)) == 1


def test_new_series_refuses_existing_pvd(tmp_path):
    write_frames(tmp_path, [0.0])
    with pytest.raises(FileExistsError, match="resume=True"):
        SeriesWriter(tmp_path, resume=False)


def test_resume_truncates_later_frames_and_continues_without_duplicates(tmp_path):
    # First run: frames every 100 s up to 400 s; its last checkpoint was at 200 s.
    write_frames(tmp_path, [0.0, 100.0, 200.0, 300.0, 400.0])
    with SeriesWriter(tmp_path, resume=True) as series:
        assert series.last_time_s == 400.0
        dropped = series.truncate_after(200.0)
        assert [f.time_s for f in dropped] == [300.0, 400.0]
        assert [t for t, _ in pvd_datasets(tmp_path)] == [0.0, 100.0, 200.0]
        assert not (tmp_path / "frames/frame_000003.vtu").exists()
        assert not (tmp_path / "frames/frame_000004.vtu").exists()
        # Resumed run writes the same times again, as the uninterrupted run would have.
        for k, t in ((3, 300.0), (4, 400.0), (5, 500.0)):
            pos, pd, cd = state(k)
            frame = series.write_frame(t, pos, ELEMENTS, pd, cd)
            assert frame.index == k
    assert pvd_datasets(tmp_path) == [
        (100.0 * i, f"frames/frame_{i:06d}.vtu") for i in range(6)
    ]
    np.testing.assert_array_equal(read_vtu(tmp_path / "frames/frame_000004.vtu")[0], state(4)[0])


def test_resume_removes_frame_files_the_index_never_listed(tmp_path):
    write_frames(tmp_path, [0.0, 100.0])
    # A run killed after writing frame 2 but before rewriting the index, plus a temporary.
    (tmp_path / "frames/frame_000002.vtu").write_text("complete but unlisted")
    (tmp_path / "frames/.frame_000003.vtu.abc123.tmp.vtu").write_text("partial")
    (tmp_path / "frames/notes.txt").write_text("user file")
    with SeriesWriter(tmp_path, resume=True) as series:
        assert [f.index for f in series.frames] == [0, 1]
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [
        "frame_000000.vtu", "frame_000001.vtu", "notes.txt"
    ]


def test_resume_without_any_frame_starts_empty(tmp_path):
    with SeriesWriter(tmp_path, resume=True) as series:
        assert series.frames == [] and series.last_time_s is None
        series.write_frame(5.0, REF, ELEMENTS)
    assert pvd_datasets(tmp_path) == [(5.0, "frames/frame_000000.vtu")]


def test_read_pvd_rejects_non_pvd(tmp_path):
    (tmp_path / "series.pvd").write_text("<VTKFile type='Collection'><Collection>")
    with pytest.raises(ValueError, match="not a valid PVD"):
        read_pvd(tmp_path / "series.pvd")


def test_xdmf_export_reads_back_with_meshio_time_series_reader(tmp_path, monkeypatch):
    times = [0.0, 1800.0, 3600.0]
    out = tmp_path / "run"
    out.mkdir()
    write_frames(out, times)
    # meshio's own writer would put the .h5 in the working folder: make that a different one.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    xdmf, h5 = export_xdmf(out)
    assert (xdmf.name, h5.name) == ("series.xdmf", "series.h5")
    assert list(elsewhere.iterdir()) == []
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frames", "series.h5", "series.pvd", "series.xdmf"]

    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == len(times)
        np.testing.assert_array_equal(points, state(0)[0])
        assert [c.type for c in cells] == ["wedge"]
        # Stored in VTK order (what ParaView's XDMF reader expects); the permutation undoes it.
        np.testing.assert_array_equal(cells[0].data, ELEMENTS[:, VTK_WEDGE_ORDER])
        np.testing.assert_array_equal(cells[0].data[:, VTK_WEDGE_ORDER], ELEMENTS)
        for k, t_expected in enumerate(times):
            t, point_data, cell_data = reader.read_data(k)
            pos, pd, cd = state(k)
            assert t == t_expected
            assert set(point_data) == set(pd) | {"positions_um", "input_node_id"}
            np.testing.assert_array_equal(point_data["positions_um"], pos)
            # every frame carries the input-mesh numbering (identity unless an engine passes one)
            np.testing.assert_array_equal(point_data["input_node_id"].ravel(), np.arange(len(pos)))
            np.testing.assert_array_equal(cell_data["input_cell_id"][0].ravel(), np.arange(len(ELEMENTS)))
            for name, value in pd.items():
                np.testing.assert_array_equal(point_data[name], value)
            assert set(cell_data) == set(cd) | {"input_cell_id"}
            for name, value in cd.items():
                np.testing.assert_array_equal(cell_data[name][0], value)


def test_xdmf_steps_carry_their_own_deformed_geometry(tmp_path):
    write_frames(tmp_path, [0.0, 60.0])
    xdmf, h5 = export_xdmf(tmp_path)
    root = ET.parse(xdmf).getroot()
    steps = root.find("Domain/Grid[@GridType='Collection']").findall("Grid")
    assert len(steps) == 2
    with h5py.File(h5, "r") as f:
        for k, grid in enumerate(steps):
            item = grid.find("Geometry/DataItem")
            file, dataset = item.text.strip().split(":")
            assert file == "series.h5"
            np.testing.assert_array_equal(f[dataset][()], state(k)[0])
            assert float(grid.find("Time").get("Value")) == 60.0 * k


def test_xdmf_export_refuses_changed_connectivity_and_keeps_previous_export(tmp_path):
    write_frames(tmp_path, [0.0])
    xdmf, _ = export_xdmf(tmp_path)
    before = xdmf.read_bytes()
    with SeriesWriter(tmp_path, resume=True) as series:
        series.write_frame(1.0, REF, ELEMENTS[::-1])
    with pytest.raises(ValueError, match="connectivity differs"):
        export_xdmf(tmp_path)
    assert xdmf.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
