"""ParaView output: a .pvd time series of binary .vtu files (one per frame), via meshio."""

import os
import shutil
import tempfile
from pathlib import Path

import meshio
import numpy as np

from .provenance import write_text


def frame_mesh(pos, vel, press):
    """Particles as VTK vertices with velocity (m/s) and pressure (Pa) point data
    (2D positions get z = 0; 3D ones are written as they are)."""
    n = len(pos)
    pad = [np.zeros(n)] if np.shape(pos)[1] == 2 else []
    points = np.column_stack([pos, *pad])
    return meshio.Mesh(points, [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))],
                       point_data={"velocity_m_s": np.column_stack([vel, *pad]),
                                   "pressure_pa": np.asarray(press, float)})


FRAME_GLOB = "frame_[0-9][0-9][0-9][0-9][0-9].vtu"


class VTKSeries:
    """Collects frames into DIR/frame_NNNNN.vtu (binary, zlib) and DIR/series.pvd.

    The frames are written into a hidden folder in DIR while the run goes on and moved
    into DIR by `close()` when it ended; `discard()` (an error, Ctrl-C) removes them, so
    an unfinished run leaves DIR as it found it, an earlier series included, and no DIR
    (nor parent) that the run made and left empty."""

    def __init__(self, directory):
        self.dir = Path(directory)
        # the directories this series makes, deepest first: discard() removes them if empty
        self.made = []
        d = self.dir.absolute()
        while not d.exists() and d != d.parent:
            self.made.append(d)
            d = d.parent
        self.dir.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(prefix=".series-", suffix=".tmp", dir=self.dir))
        self.entries = []

    def frame(self, sim, time_s):
        name = f"frame_{len(self.entries):05d}.vtu"
        meshio.vtu.write(self.staging / name,
                         frame_mesh(sim.pos[:sim.n], sim.vel[:sim.n], sim.press[:sim.n]),
                         binary=True, compression="zlib")
        self.entries.append((time_s, name))

    def close(self):
        """The run ended: its frames replace an earlier run's series (only our own names:
        a shorter series would otherwise leave the earlier one's last frames behind, and
        ParaView opening the directory sees them all), then the .pvd that names them."""
        for old in (*self.dir.glob(FRAME_GLOB), self.dir / "series.pvd"):
            old.unlink(missing_ok=True)
        for _t, name in self.entries:
            os.replace(self.staging / name, self.dir / name)
        shutil.rmtree(self.staging, ignore_errors=True)
        # meshio writes single meshes; the .pvd collection that names them is a few lines of XML
        items = "\n".join(f'<DataSet timestep="{t:.6g}" group="" part="0" file="{f}"/>'
                          for t, f in self.entries)
        write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
                   f"<Collection>\n{items}\n</Collection>\n</VTKFile>\n", self.dir / "series.pvd")

    def discard(self):
        """The run did not end: its frames go, DIR keeps what it held before (or goes, if
        this series made it and nothing else was put there)."""
        shutil.rmtree(self.staging, ignore_errors=True)
        for d in self.made:
            try:
                d.rmdir()           # only an empty directory: another's files stay
            except OSError:
                break
