"""Automata snapshots for ParaView: VTU point clouds (meshio) and a ``.pvd`` time collection.

Each snapshot is one ``.vtu`` file: the automata centres as points (one ``vertex`` cell
each) with point arrays. Arrays of shape (n,) and (n, 3) are written as they are (units:
the caller's, SI). A tensor array ``name`` of shape (n, 3, 3), such as the automaton stress
σ (Pa, tension +, mca.diagnostics.stress), is written

- as ``name``: 9 components, row-major ``xx xy xz yx yy yz zx zy zz`` (ParaView's tensor
  order). Not 6-component Voigt: the automaton stress is not symmetric (row = bond
  direction, column = force component), and a symmetric form would hide its skew part;
- as ``name_von_mises`` (n,): √(3/2 s:s), s the deviator of the symmetric part (Pa);
- as ``name_mean`` (n,): tr σ / 3 (Pa; the pressure is −mean).

The snapshot time (s) is stored in the file's FieldData as ``TimeValue`` and in the
``.pvd`` collection, which ParaView opens as one time series.

The FEM field goes through dolfinx (``fem.output``, so not written here): a scene run
keeps one XDMF file (+ its HDF5) per snapshot, ``continuum_0000.xdmf`` …
(:class:`ContinuumSnapshots`), each with the mesh and u, v, stress stamped with the
snapshot's time, which ParaView opens as one file series beside the automata's ``.pvd``.
One file per snapshot rather than one appended file so that a resumed run can drop what
the interrupted run wrote after its checkpoint. A long continuous run can use
``fem.output.XDMFSeries`` (one file, appended in place).
"""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mca.errors import InputError
from hybrid.results.folder import atomic_write

_STEM = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def von_mises(sigma) -> np.ndarray:
    """(n,) von Mises stress √(3/2 s:s) of ``sigma (n, 3, 3)``, s = dev(sym σ) (Pa)."""
    sym = 0.5 * (sigma + np.swapaxes(sigma, 1, 2))
    dev = sym - mean_stress(sym)[:, None, None] * np.eye(3)
    return np.sqrt(1.5 * np.einsum("nij,nij->n", dev, dev))


def mean_stress(sigma) -> np.ndarray:
    """(n,) mean stress tr σ / 3 of ``sigma (n, 3, 3)`` (Pa, tension +)."""
    return np.trace(sigma, axis1=1, axis2=2) / 3.0


def _vtu_arrays(point_data: dict, n: int, path) -> dict[str, np.ndarray]:
    """The point arrays as written: tensors expanded (see module), bools as uint8."""
    out = {}
    for name, value in point_data.items():
        arr = np.asarray(value)
        if arr.shape not in ((n,), (n, 3), (n, 3, 3)):
            raise InputError(f"{path}: point_data[{name!r}] must have shape ({n},), ({n}, 3) "
                             f"or ({n}, 3, 3), got {arr.shape}")
        if arr.dtype == bool:
            arr = arr.astype(np.uint8)
        if not np.issubdtype(arr.dtype, np.number):
            raise InputError(f"{path}: point_data[{name!r}] must be numeric, got {arr.dtype}")
        if arr.ndim == 3:
            arr = arr.astype(np.float64)
            derived = {name: arr.reshape(n, 9), f"{name}_von_mises": von_mises(arr),
                       f"{name}_mean": mean_stress(arr)}
        else:
            derived = {name: arr}
        clash = (set(derived) & set(out)) | ((set(derived) - {name}) & set(point_data))
        if clash:
            raise InputError(f"{path}: point_data names clash with derived arrays {sorted(clash)}")
        out.update(derived)
    return out


def write_automata(path, positions, point_data: dict, time: float) -> Path:
    """Write one snapshot of ``positions (n, 3)`` (m) with ``point_data`` at ``time`` (s).

    ``point_data``: ``{name: (n,) | (n, 3) | (n, 3, 3) array}`` (see the module for tensors).
    Refuses to overwrite; written atomically.
    """
    import meshio

    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise InputError(f"{path}: positions must be a finite (n, 3) array with n ≥ 1, "
                         f"got shape {pts.shape}")
    time = float(time)
    if not np.isfinite(time):
        raise InputError(f"{path}: time must be finite, got {time}")
    n = len(pts)
    mesh = meshio.Mesh(pts, [("vertex", np.arange(n).reshape(n, 1))],
                       point_data=_vtu_arrays(point_data, n, path))

    def write(tmp: Path) -> None:
        meshio.write(tmp, mesh, file_format="vtu")
        _add_time_value(tmp, time)

    return atomic_write(path, write)


def _add_time_value(path: Path, time: float) -> None:
    """Insert ``<FieldData>`` with ``TimeValue`` = ``time`` into a meshio VTU file."""
    grid = b"<UnstructuredGrid>"
    field = (b'<FieldData><DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" '
             b'format="ascii">' + f"{time:.17g}".encode() + b"</DataArray></FieldData>")
    text = path.read_bytes()
    if text.count(grid) != 1:
        raise RuntimeError(f"{path}: unexpected VTU layout from meshio (no single {grid!r})")
    path.write_bytes(text.replace(grid, grid + field))


class SnapshotSeries:
    """Snapshots ``folder/stem_0000.vtu``, ``stem_0001.vtu`` … and ``folder/stem.pvd``.

    The ``.pvd`` collection (``<DataSet timestep=t file=...>``, t in s) is rewritten
    atomically after every snapshot, so ParaView can open the series at any moment.
    Refuses to start over an existing ``stem.pvd`` (use :meth:`from_state` to continue).
    """

    def __init__(self, folder, stem: str, *, _times=None):
        if not isinstance(stem, str) or not _STEM.fullmatch(stem):
            raise InputError(f"stem: {stem!r} must be a plain file name (letters, digits, _.-)")
        self.folder, self.stem = Path(folder), stem
        self.times: list[float] = [] if _times is None else list(_times)
        if _times is None and self.pvd_path.exists():
            raise InputError(f"{self.pvd_path}: exists already; refusing to overwrite a result")

    @property
    def pvd_path(self) -> Path:
        return self.folder / f"{self.stem}.pvd"

    def file_name(self, k: int) -> str:
        """The name of snapshot ``k`` (in ``folder``)."""
        return f"{self.stem}_{k:04d}.vtu"

    def write(self, positions, point_data: dict, time: float) -> Path:
        """Write the next snapshot (see :func:`write_automata`) and update the ``.pvd``.

        ``time`` (s) must be later than the previous snapshot's.
        """
        if self.times and not float(time) > self.times[-1]:
            raise InputError(f"time: snapshot times must increase, got {time} after "
                             f"{self.times[-1]} s")
        path = write_automata(self.folder / self.file_name(len(self.times)), positions,
                              point_data, time)
        self.times.append(float(time))
        self._write_pvd()
        return path

    def _write_pvd(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="0.1",
                          byte_order="LittleEndian")
        collection = ET.SubElement(root, "Collection")
        for k, t in enumerate(self.times):
            ET.SubElement(collection, "DataSet", timestep=f"{t:.17g}", group="", part="0",
                          file=self.file_name(k))
        ET.indent(root)
        text = b'<?xml version="1.0"?>\n' + ET.tostring(root) + b"\n"
        atomic_write(self.pvd_path, lambda tmp: tmp.write_bytes(text), overwrite=True)

    def state(self) -> dict[str, np.ndarray]:
        """The series as numpy arrays only, for a checkpoint: ``{"times": (k,) s}``."""
        return {"times": np.array(self.times, dtype=np.float64)}

    @classmethod
    def from_state(cls, folder, stem: str, state) -> "SnapshotSeries":
        """Continue the series of a checkpoint in ``folder``: the ``.pvd`` is rewritten with
        the checkpoint's snapshots, and this series' later snapshot files (written after
        the checkpoint by the interrupted run) are removed, so they are written again."""
        times = [float(t) for t in np.asarray(state["times"], dtype=np.float64).reshape(-1)]
        series = cls(folder, stem, _times=times)
        for k, name in _snapshot_files(series):
            if k >= len(series.times):
                (series.folder / name).unlink()
        series._write_pvd()
        return series


def _snapshot_files(series: SnapshotSeries) -> list[tuple[int, str]]:
    """``(k, name)`` of the files in the folder named like snapshot k of ``series``."""
    pattern = re.compile(re.escape(series.stem) + r"_([0-9]{4,})\.vtu")
    found = (pattern.fullmatch(p.name) for p in series.folder.iterdir())
    return sorted((int(m.group(1)), m.group(0)) for m in found if m)


class ContinuumSnapshots:
    """The continuum's snapshots ``folder/stem_0000.xdmf`` (+ ``.h5``) … of a run, written
    through ``fem.output.write_fields`` (module docstring). Refuses to start over an
    existing first snapshot (use :meth:`from_state` to continue)."""

    def __init__(self, folder, stem: str = "continuum", *, _times=None):
        if not isinstance(stem, str) or not _STEM.fullmatch(stem):
            raise InputError(f"stem: {stem!r} must be a plain file name (letters, digits, _.-)")
        self.folder, self.stem = Path(folder), stem
        self.times: list[float] = [] if _times is None else list(_times)
        if _times is None and (self.folder / self.file_name(0)).exists():
            raise InputError(f"{self.folder / self.file_name(0)}: exists already; refusing "
                             "to overwrite a result")

    def file_name(self, k: int) -> str:
        return f"{self.stem}_{k:04d}.xdmf"

    def write(self, solver, time: float) -> Path:
        """Write the next snapshot of ``solver`` (an ``fem`` explicit solver) at ``time`` (s,
        later than the previous one's)."""
        from fem.output import write_fields

        if self.times and not float(time) > self.times[-1]:
            raise InputError(f"time: snapshot times must increase, got {time} after "
                             f"{self.times[-1]} s")
        path = self.folder / self.file_name(len(self.times))
        write_fields(solver, path, float(time))
        self.times.append(float(time))
        return path

    def files(self) -> list[str]:
        """Names of the written snapshots' XDMF files."""
        return [self.file_name(k) for k in range(len(self.times))]

    def state(self) -> dict[str, np.ndarray]:
        return {"times": np.array(self.times, dtype=np.float64)}

    @classmethod
    def from_state(cls, folder, stem: str, state) -> "ContinuumSnapshots":
        """Continue a checkpoint's series: later snapshots (XDMF and HDF5 files written
        after the checkpoint by the interrupted run) are removed, to be written again."""
        times = [float(t) for t in np.asarray(state["times"], dtype=np.float64).reshape(-1)]
        series = cls(folder, stem, _times=times)
        pattern = re.compile(re.escape(stem) + r"_([0-9]{4,})\.(xdmf|h5)")
        for p in series.folder.iterdir():
            m = pattern.fullmatch(p.name)
            if m and int(m.group(1)) >= len(times):
                p.unlink()
        return series
