"""HDF5 store of a 3D run (filament.dimension = 3), written like the 2D store (temporary file, fsync,
rename, a sha256 per dataset: ``store.durable_replace``, ``store.add_checksums``).

Layout: /t (n_times), /tau (n_times), /grid, /nodes (runs, n_times, N+1, 3) node positions,
/frames_d1 (runs, n_times, N, 3) the material frame vector d1 of each link (twist follows from d1
and the tangents), /quaternions (runs, n_times, N, 4) (w, x, y, z) of P_i = R_i R_0^T,
/forces (runs, n_times, 6) = (f_0, f_N) when output.forces, /status, /status_message, /newton_max,
/initial_quaternions (runs, N, 4), /settle_nodes (runs, N+1, 3) the nodes at the settle time
(attribute 'tau': ``classify.SETTLE_TAU``), /class (runs,) and /features/* of the 3D final-shape
classes (``store.write_classes`` with the settle and final nodes: ``topology.classify``) plus /features/twist (the final
shape's twist Tw of the open ribbon (nodes, d1), turns), /scene attributes, root attributes
(dimension = 3, versions, device, scheme, wall time: ``store.write_run_info``).  Dimension scales
and units as in 2D stores (``store.describe``).
"""
from __future__ import annotations

import h5py

from .atomic import writing
from .store import add_checksums, describe, write_classes, write_run_info, write_settle


def write(path, scene, result, initial_p, *, overwrite: bool = False):
    """Write the 3D store atomically and durably (``atomic.writing``: a temporary name unique to this
    process); refuses an existing path unless overwrite, and keeps a store another process wrote
    meanwhile (FileExistsError)."""
    from .engine3d import STATUS_MESSAGES3D as STATUS_MESSAGES
    from .validate import output_file

    path = output_file(path, overwrite=overwrite)
    keep = slice(None) if scene.output_keep == "all" else slice(-1, None)
    with writing(path, no_clobber=not overwrite, fault="store") as tmp, h5py.File(tmp, "w") as f:
        f["t"] = result.t[0][keep]
        f["tau"] = result.tau[keep]
        f["nodes"] = result.nodes[:, keep]
        f["frames_d1"] = result.d1[:, keep]
        f["quaternions"] = result.p[:, keep]
        if scene.output_forces:
            f["forces"] = result.forces[:, keep]
            f["forces"].attrs["components"] = "f_0x f_0y f_0z f_Nx f_Ny f_Nz"
        f["initial_quaternions"] = initial_p
        write_settle(f, result)
        write_run_info(f, scene, result, STATUS_MESSAGES)
        f.attrs.update({"dimension": 3, "solver": result.info["solver"], "twist_bc": result.info["twist_bc"]})
        write_classes(f, result.tau, None, result.status, nodes=result.nodes, d1=result.d1,
                      settle_nodes=getattr(result, "settle_nodes", None), settle_tau=getattr(result, "settle_tau", None))
        describe(f, ("run",), scene.n_segments)          # dimension scales and units, as 2D stores
        add_checksums(f)
    return path
