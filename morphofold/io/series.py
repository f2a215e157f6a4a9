"""Time series output during a run: one VTU per frame plus a ParaView ``series.pvd`` index.

Layout inside the run's output folder::

    series.pvd                  ParaView collection (open this one); times in seconds
    frames/frame_000000.vtu     one complete prism mesh per output frame
    frames/frame_000001.vtu
    ...
    series.xdmf + series.h5     optional single-file copy of all frames (:func:`export_xdmf`)

Crash safety: every frame is written atomically, then ``series.pvd`` is rewritten atomically
listing it. A run killed at any moment leaves a valid ``series.pvd`` listing only complete frames
(at worst one complete frame file that the index does not list yet). A resumed run opens the
series with ``SeriesWriter(out_dir, resume=True)``, removes such unlisted files, and calls
:meth:`SeriesWriter.truncate_after` with the checkpoint's time so the frames the first run wrote
after that checkpoint are dropped rather than duplicated.

Why the PVD is written by hand: meshio writes single VTU files but no PVD collections. A PVD file
is a ten-line XML index (``<VTKFile type="Collection">`` with one ``<DataSet timestep file>`` per
frame), written here with ``xml.etree``.

Time unit: the PVD ``timestep`` values are simulation time in **seconds** (s), the unit of
morphofold's time integration, stated in an XML comment and in the ``time_unit="s"`` attribute of the
``<Collection>`` element (ParaView ignores both). Divide by 3600 for hours.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from types import TracebackType

import meshio.xdmf
import numpy as np

from morphofold.io.atomic import _fsync_dir, _fsync_file, atomic_write_bytes
from morphofold.io.vtk import file_wedge_order, read_vtu, write_vtu

__all__ = [
    "Frame",
    "InputNumbering",
    "with_input_numbering",
    "INPUT_NODE_ID",
    "INPUT_CELL_ID",
    "SeriesWriter",
    "read_pvd",
    "export_xdmf",
    "PVD_NAME",
    "FRAMES_DIR",
    "XDMF_NAME",
    "TIME_UNIT",
]

PVD_NAME = "series.pvd"
FRAMES_DIR = "frames"
XDMF_NAME = "series.xdmf"
TIME_UNIT = "s"

_FRAME_RE = re.compile(r"^frame_(\d{6,})\.vtu$")

#: Point / cell data of every frame: each node's and each element's index in the input mesh.
INPUT_NODE_ID = "input_node_id"
INPUT_CELL_ID = "input_cell_id"


@dataclass(frozen=True)
class InputNumbering:
    """Where each written node and element comes from in the input mesh (0-based, mesh file order).

    The bespoke engine writes the input mesh as it is (:meth:`identity`); an engine that
    renumbers or distributes the mesh (FEniCSx: DOLFINx reorders nodes and cells, and each MPI
    rank holds a part) passes its map, so frames can be compared node by node with
    TissueFolding and between runs whatever the engine or rank count.
    """

    node_ids: np.ndarray  # (N,) int: input index of written node k
    cell_ids: np.ndarray  # (E,) int: input index of written element k

    @classmethod
    def identity(cls, num_nodes: int, num_elements: int) -> "InputNumbering":
        return cls(np.arange(num_nodes, dtype=np.int64), np.arange(num_elements, dtype=np.int64))


@dataclass(frozen=True)
class Frame:
    """One output frame of a series.

    Attributes
    ----------
    index:
        Frame number (the ``{index:06d}`` in the file name), 0, 1, 2, ... in time order.
    time_s:
        Simulation time in seconds.
    file:
        Path relative to the output folder, POSIX separators (``frames/frame_000003.vtu``).
    """

    index: int
    time_s: float
    file: str


def _frame_file(index: int) -> str:
    return f"{FRAMES_DIR}/frame_{index:06d}.vtu"


def read_pvd(path: str | os.PathLike[str]) -> list[Frame]:
    """Frames listed in a ``series.pvd`` written by :class:`SeriesWriter`, in file order.

    Raises
    ------
    ValueError
        The file is not valid XML, not a VTK collection, or states a time unit other than s.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ValueError(f"{path}: not a valid PVD (XML) file: {err}") from None
    collection = root.find("Collection")
    if root.tag != "VTKFile" or root.get("type") != "Collection" or collection is None:
        raise ValueError(f"{path}: not a VTK collection (<VTKFile type='Collection'>) file")
    unit = collection.get("time_unit", TIME_UNIT)
    if unit != TIME_UNIT:
        raise ValueError(f"{path}: time_unit is {unit!r}; morphofold series store seconds ('s')")
    frames = []
    for ds in collection.iter("DataSet"):
        file = ds.get("file", "")
        m = _FRAME_RE.match(PurePosixPath(file).name)
        if m is None or ds.get("timestep") is None:
            entry = ET.tostring(ds, encoding="unicode").strip()
            raise ValueError(f"{path}: unexpected DataSet entry {entry}")
        frames.append(Frame(index=int(m.group(1)), time_s=float(ds.get("timestep")), file=file))
    return frames


def _pvd_bytes(frames: list[Frame]) -> bytes:
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    root.append(
        ET.Comment(
            " morphofold time series: timestep = simulation time in seconds (s); "
            "hours = timestep / 3600 "
        )
    )
    coll = ET.SubElement(root, "Collection", time_unit=TIME_UNIT)
    for f in frames:
        # repr(float) is the shortest text that parses back to the same double, so a resumed
        # run compares times exactly.
        ET.SubElement(
            coll, "DataSet", timestep=repr(float(f.time_s)), group="", part="0", file=f.file
        )
    ET.indent(root)
    return b'<?xml version="1.0"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def with_input_numbering(
    point_data: dict[str, np.ndarray] | None,
    cell_data: dict[str, np.ndarray] | None,
    numbering: InputNumbering | None,
    num_nodes: int,
    num_elements: int,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The data with ``input_node_id`` / ``input_cell_id`` from ``numbering``; without one, the
    ids already in the data are kept and missing ones are the identity."""
    point_data, cell_data = dict(point_data or {}), dict(cell_data or {})
    if numbering is None:
        numbering = InputNumbering(
            point_data.get(INPUT_NODE_ID, np.arange(num_nodes)), cell_data.get(INPUT_CELL_ID, np.arange(num_elements))
        )
    point_data[INPUT_NODE_ID] = np.asarray(numbering.node_ids, np.int64)
    cell_data[INPUT_CELL_ID] = np.asarray(numbering.cell_ids, np.int64)
    return point_data, cell_data


class SeriesWriter:
    """Writes the frames of one run and keeps ``series.pvd`` up to date after each one.

    Parameters
    ----------
    out_dir:
        The run's output folder (must exist); frames go to ``out_dir/frames/``.
    resume:
        False: start a new series (refused if ``series.pvd`` already exists).
        True: continue the series in ``out_dir`` (an absent ``series.pvd`` means no frame was
        written yet). Frame files that ``series.pvd`` does not list, left by a run killed between
        writing a frame and updating the index, are removed.

    Examples
    --------
    >>> with SeriesWriter(out, resume=False) as series:            # doctest: +SKIP
    ...     series.write_frame(0.0, mesh.positions_um, mesh.elements,
    ...                        cell_data={"layer": mesh.element_layer})

    Resuming from a checkpoint taken at ``t_s``:

    >>> with SeriesWriter(out, resume=True) as series:             # doctest: +SKIP
    ...     series.truncate_after(t_s)
    ...     ...  # continue writing frames with times > t_s
    """

    def __init__(self, out_dir: str | os.PathLike[str], *, resume: bool) -> None:
        self.out_dir = Path(out_dir)
        if not self.out_dir.is_dir():
            raise FileNotFoundError(f"output folder {self.out_dir} does not exist")
        self.pvd_path = self.out_dir / PVD_NAME
        self.frames_dir = self.out_dir / FRAMES_DIR
        self._closed = False
        if resume:
            self._frames = read_pvd(self.pvd_path) if self.pvd_path.exists() else []
            self._remove_unlisted_files()
        else:
            if self.pvd_path.exists():
                raise FileExistsError(
                    f"{self.pvd_path} already exists: open it with resume=True to continue that "
                    f"series, or start in an empty output folder"
                )
            self._frames = []
        self.frames_dir.mkdir(exist_ok=True)

    # --- context manager -------------------------------------------------------------------
    def __enter__(self) -> "SeriesWriter":
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Finish the series. Nothing is buffered (the index is current after every frame)."""
        self._closed = True

    # --- state -----------------------------------------------------------------------------
    @property
    def frames(self) -> list[Frame]:
        """The frames listed in ``series.pvd``, in time order (a copy)."""
        return list(self._frames)

    @property
    def last_time_s(self) -> float | None:
        """Time of the last frame in seconds, or None for an empty series."""
        return self._frames[-1].time_s if self._frames else None

    # --- writing ---------------------------------------------------------------------------
    def write_frame(
        self,
        time_s: float,
        positions_um: np.ndarray,
        elements: np.ndarray,
        point_data: dict[str, np.ndarray] | None = None,
        cell_data: dict[str, np.ndarray] | None = None,
        *,
        input_numbering: InputNumbering | None = None,
    ) -> Frame:
        """Write the next frame and list it in ``series.pvd``.

        Parameters
        ----------
        time_s:
            Simulation time in seconds; must be later than the last frame's.
        positions_um, elements, point_data, cell_data:
            As for ``morphofold.io.vtk.write_vtu`` (morphofold prism order).
        input_numbering:
            Each node's and element's index in the input mesh, written as point data
            ``input_node_id`` and cell data ``input_cell_id``; None: the identity (the nodes
            and elements are the input mesh's, in its order).

        Returns
        -------
        Frame
            The new frame.
        """
        if self._closed:
            raise RuntimeError(f"series in {self.out_dir} is closed")
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise ValueError(f"frame time must be finite, got {time_s}")
        if self._frames and time_s <= self._frames[-1].time_s:
            raise ValueError(
                f"frame time {time_s!r} s is not after the last frame's "
                f"{self._frames[-1].time_s!r} s (after a resume, call truncate_after first)"
            )
        index = self._frames[-1].index + 1 if self._frames else 0
        frame = Frame(index=index, time_s=time_s, file=_frame_file(index))
        point_data, cell_data = with_input_numbering(point_data, cell_data, input_numbering,
                                                     len(positions_um), len(elements))
        write_vtu(self.out_dir / frame.file, positions_um, elements, point_data, cell_data)
        self._frames.append(frame)
        self._write_pvd()
        return frame

    def truncate_after(self, time_s: float) -> list[Frame]:
        """Drop the frames later than ``time_s`` (seconds) from the index and delete their files.

        The index is rewritten before the files are deleted, so an interruption leaves at worst
        unlisted files (removed at the next resume), never an index naming missing files.

        Returns
        -------
        list[Frame]
            The dropped frames.
        """
        time_s = float(time_s)
        keep = [f for f in self._frames if f.time_s <= time_s]
        dropped = self._frames[len(keep) :]
        if dropped:
            self._frames = keep
            self._write_pvd()
            for f in dropped:
                (self.out_dir / f.file).unlink(missing_ok=True)
        return dropped

    # --- internals -------------------------------------------------------------------------
    def _write_pvd(self) -> None:
        atomic_write_bytes(self.pvd_path, _pvd_bytes(self._frames))

    def _remove_unlisted_files(self) -> None:
        if not self.frames_dir.is_dir():
            return
        listed = {PurePosixPath(f.file).name for f in self._frames}
        for entry in self.frames_dir.iterdir():
            stale_frame = _FRAME_RE.match(entry.name) and entry.name not in listed
            # Hidden temporaries of an interrupted atomic write (".frame_000007.vtu.<hex>.tmp.vtu").
            stale_tmp = entry.name.startswith(".frame_") and ".tmp" in entry.name
            if entry.is_file() and (stale_frame or stale_tmp):
                entry.unlink()


class _XdmfSeriesWriter(meshio.xdmf.TimeSeriesWriter):
    """meshio's XDMF time-series writer with two changes needed for a moving tissue.

    * meshio 5.3 opens the HDF5 file as ``<stem>.h5`` in the *current working folder*, not next
      to the XDMF file; here it is opened next to the XDMF file (no ``os.chdir`` needed).
    * meshio writes one geometry for all time steps; a growing tissue moves, so each time step
      gets its own ``<Geometry>`` and shares only the ``<Topology>`` by XInclude. meshio's
      TimeSeriesReader skips the per-step geometry (it returns the first frame's points), which
      is why :func:`export_xdmf` also stores the positions as node data ``positions_um``.
    """

    def __enter__(self) -> "_XdmfSeriesWriter":
        import h5py

        self.h5_filename = str(self.filename.with_suffix(".h5"))
        self.h5_file = h5py.File(self.h5_filename, "w")
        return self

    def write_step(
        self,
        t: float,
        points: np.ndarray,
        point_data: dict[str, np.ndarray],
        cell_data: dict[str, list[np.ndarray]],
    ) -> None:
        if not self.has_mesh:
            raise RuntimeError("write_points_cells must come first")
        grid = ET.SubElement(self.collection, "Grid")
        ptr = f'xpointer(//Grid[@Name="{self.mesh_name}"]/*[self::Topology])'
        ET.SubElement(grid, "{http://www.w3.org/2003/XInclude}include", xpointer=ptr)
        self.points(grid, np.asarray(points))
        ET.SubElement(grid, "Time", Value=repr(float(t)))
        if point_data:
            self.point_data(point_data, grid)
        if cell_data:
            self.cell_data(cell_data, grid)


def export_xdmf(out_dir: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Convert all frames listed in ``out_dir/series.pvd`` into ``series.xdmf`` + ``series.h5``.

    One XDMF 3 temporal collection over one HDF5 file, the form ParaView and meshio's
    ``meshio.xdmf.TimeSeriesReader`` read; times in seconds. Each step has its own geometry (the
    deformed positions), one shared topology, and the frames' node and element data; the node
    data also holds ``positions_um`` (for meshio readers, which see only the first geometry).

    Node order: the topology is stored in the **VTK wedge order** of
    :func:`morphofold.io.vtk.file_wedge_order` (``$MORPHOFOLD_VTK_WEDGE_ORDER``; default
    ``elements[:, VTK_WEDGE_ORDER]``, ParaView 5.11-6.1's), because ParaView's XDMF reader passes
    wedge connectivity to VTK unchanged (meshio permutes wedges for VTU but not for XDMF). XDMF
    has no place for the permutation: cells read back with meshio are ``elements[:, order]``
    (the default order is its own inverse).

    Both files are written under a temporary folder in ``out_dir`` and then moved in with
    ``os.replace`` (HDF5 first), so an interrupted export never leaves a truncated file under the
    final names. An existing export is replaced.

    Returns
    -------
    (Path, Path)
        The ``series.xdmf`` and ``series.h5`` paths.

    Raises
    ------
    ValueError
        No frames, or the frames do not share one connectivity (XDMF stores one topology).
    """
    out_dir = Path(out_dir)
    frames = read_pvd(out_dir / PVD_NAME)
    if not frames:
        raise ValueError(f"{out_dir / PVD_NAME} lists no frames: nothing to export")
    xdmf_path = out_dir / XDMF_NAME
    h5_path = xdmf_path.with_suffix(".h5")
    tmp_dir = Path(tempfile.mkdtemp(prefix=".xdmf-export-", dir=out_dir))
    try:
        tmp_xdmf = tmp_dir / XDMF_NAME
        with _XdmfSeriesWriter(tmp_xdmf) as writer:
            elements0 = None
            for frame in frames:
                points, elements, point_data, cell_data = read_vtu(out_dir / frame.file)
                if elements0 is None:
                    elements0 = elements
                    writer.write_points_cells(points, [("wedge", elements[:, file_wedge_order()])])
                elif elements.shape != elements0.shape or not np.array_equal(elements, elements0):
                    raise ValueError(
                        f"{frame.file}: connectivity differs from {frames[0].file}; an XDMF "
                        f"series holds one topology (open series.pvd instead)"
                    )
                node_data = {**point_data, "positions_um": points}
                writer.write_step(
                    frame.time_s, points, node_data, {k: [v] for k, v in cell_data.items()}
                )
        tmp_h5 = tmp_xdmf.with_suffix(".h5")
        for tmp, final in ((tmp_h5, h5_path), (tmp_xdmf, xdmf_path)):
            _fsync_file(tmp)
            os.replace(tmp, final)
        _fsync_dir(out_dir)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return xdmf_path, h5_path
