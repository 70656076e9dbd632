"""The droplet scene's observables, compiled: what a droplet run records between blocks.

The time step (mps/timestep.py) knows nothing of what a scene measures; this is
the droplet's part (the flow scene's is mps/scenes/flow_compiled.py). `sample`
reduces the particles to the main cluster's (clusters within re, as
mps/clusters.py) mean velocity, centroid and wall contact, once per output
interval, in compiled code beside the step loop (Simulation.sample calls it).
"""

from numba import njit

from ..clusters import label_clusters
from ..forces import wall_geometry
from ..timestep import _ensure_list

CONTACT_DISTANCE_L0 = 1.5  # a particle closer than this to the wall is "in contact"
# What `sample` writes, in its slots' order
SAMPLE_FIELDS = ["vx", "vy", "cx", "cy", "contact_fraction", "n_main", "n_detached", "max_speed"]
# A 3D run has two more slots: the mean z-velocity and the centroid's z (the wall normal is
# z; vy and cy are then across the slope)
SAMPLE_FIELDS_3D = SAMPLE_FIELDS + ["vz", "cz"]


@njit(cache=True)
def sample(cfg, segments, pos, vel, n, ws, lists, out):
    """Droplet observables of the main cluster into out[:] (SAMPLE_FIELDS):

    0 mean vx, 1 mean vy, 2 centroid x, 3 centroid y, 4 wall-contact fraction,
    5 particles in the main cluster, 6 detached particles, 7 max speed (all); in 3D
    (positions (n, 3), out of len(SAMPLE_FIELDS_3D)) 8 mean vz, 9 centroid z. vy is the mean
    velocity along y in both: down the wall's normal in 2D, across the slope in 3D.
    Returns the lists (timestep.Lists), rebuilt here when stale.
    """
    lists = _ensure_list(cfg, pos, n, ws, lists)
    main = label_clusters(pos, n, ws.order, ws.start, lists.nbr, cfg.re * cfg.l0, ws.parent,
                          ws.size)
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on)
    su = 0.0
    sv = 0.0
    sx = 0.0
    sy = 0.0
    contact = 0
    m = 0
    vmax = 0.0
    cdist = cfg.contact_distance * cfg.l0
    three = pos.shape[1] == 3
    sw = 0.0
    sz = 0.0
    for i in range(n):
        v2 = vel[i, 0] ** 2 + vel[i, 1] ** 2
        if three:
            v2 += vel[i, 2] ** 2
        sp = v2 ** 0.5
        if sp > vmax:
            vmax = sp
        if ws.parent[i] != main:
            continue
        m += 1
        su += vel[i, 0]
        sv += vel[i, 1]
        sx += pos[i, 0]
        sy += pos[i, 1]
        if three:
            sw += vel[i, 2]
            sz += pos[i, 2]
        if ws.wall_on[i] and ws.wall_d[i] < cdist:
            contact += 1
    if m > 0:
        out[0] = su / m
        out[1] = sv / m
        out[2] = sx / m
        out[3] = sy / m
        out[4] = contact / m
        if three:
            out[8] = sw / m
            out[9] = sz / m
    out[5] = m
    out[6] = n - m
    out[7] = vmax
    return lists
