"""ParaView output: a .pvd time series of binary .vtu files (one per frame), via meshio."""

from pathlib import Path

import meshio
import numpy as np

from .provenance import atomic_path, write_text


def frame_mesh(pos, vel, press):
    """Particles as VTK vertices with velocity (m/s) and pressure (Pa) point data
    (2D positions get z = 0; 3D ones are written as they are)."""
    n = len(pos)
    pad = [np.zeros(n)] if np.shape(pos)[1] == 2 else []
    points = np.column_stack([pos, *pad])
    return meshio.Mesh(points, [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
                       point_data={"velocity_m_s": np.column_stack([vel, *pad]),
                                   "pressure_pa": np.asarray(press, float)})


class VTKSeries:
    """Collects frames into DIR/frame_NNNNN.vtu (binary, zlib) and DIR/series.pvd."""

    def __init__(self, directory):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        # an earlier run's series in the same directory would outlive this one's shorter one
        # (ParaView opening a directory of frames sees them all): remove only our own names
        for old in (*self.dir.glob("frame_[0-9][0-9][0-9][0-9][0-9].vtu"), self.dir / "series.pvd"):
            old.unlink(missing_ok=True)
        self.entries = []

    def frame(self, sim, time_s):
        name = f"frame_{len(self.entries):05d}.vtu"
        path = self.dir / name
        tmp = atomic_path(path)
        try:
            meshio.vtu.write(tmp, frame_mesh(sim.pos[:sim.n], sim.vel[:sim.n], sim.press[:sim.n]),
                             binary=True, compression="zlib")
            tmp.replace(path)
        finally:
            if tmp.exists():
                tmp.unlink()
        self.entries.append((time_s, name))

    def close(self):
        # meshio writes single meshes; the .pvd collection that names them is a few lines of XML
        items = "\n".join(f'<DataSet timestep="{t:.6g}" group="" part="0" file="{f}"/>'
                          for t, f in self.entries)
        write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   f"<Collection>\n{items}\n</Collection>\n</VTKFile>\n", self.dir / "series.pvd")
