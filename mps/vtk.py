"""ParaView output: a .pvd time series with one .vtu (unstructured points) per frame."""

from pathlib import Path

import numpy as np

from .provenance import write_text


def _array(name, values, components):
    flat = " ".join(f"{v:.9g}" for v in np.asarray(values).ravel())
    return (f'<DataArray type="Float64" Name="{name}" NumberOfComponents="{components}" '
            f'format="ascii">{flat}</DataArray>')


def vtu_text(pos, vel, press):
    n = len(pos)
    pts3 = np.column_stack([pos, np.zeros(n)])
    vel3 = np.column_stack([vel, np.zeros(n)])
    conn = " ".join(str(i) for i in range(n))
    offs = " ".join(str(i + 1) for i in range(n))
    types = " ".join("1" for _ in range(n))  # VTK_VERTEX
    return (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="UnstructuredGrid" version="0.1" byte_order="LittleEndian">\n'
        f'<UnstructuredGrid><Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
        f'<Points>{_array("position_m", pts3, 3)}</Points>\n'
        '<PointData Vectors="velocity_m_s" Scalars="pressure_pa">\n'
        f'{_array("velocity_m_s", vel3, 3)}\n{_array("pressure_pa", press, 1)}\n'
        '</PointData>\n'
        '<Cells>\n'
        f'<DataArray type="Int64" Name="connectivity" format="ascii">{conn}</DataArray>\n'
        f'<DataArray type="Int64" Name="offsets" format="ascii">{offs}</DataArray>\n'
        f'<DataArray type="UInt8" Name="types" format="ascii">{types}</DataArray>\n'
        '</Cells>\n</Piece></UnstructuredGrid>\n</VTKFile>\n'
    )


class VTKSeries:
    """Collects frames into DIR/frame_NNNNN.vtu and DIR/series.pvd."""

    def __init__(self, directory):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.entries = []

    def frame(self, sim, time_s):
        name = f"frame_{len(self.entries):05d}.vtu"
        write_text(vtu_text(sim.pos[:sim.n], sim.vel[:sim.n], sim.press[:sim.n]), self.dir / name)
        self.entries.append((time_s, name))

    def close(self):
        items = "\n".join(f'<DataSet timestep="{t:.6g}" group="" part="0" file="{f}"/>'
                          for t, f in self.entries)
        write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   f"<Collection>\n{items}\n</Collection>\n</VTKFile>\n", self.dir / "series.pvd")
