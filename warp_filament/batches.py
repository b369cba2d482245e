"""What a sweep's batch file must prove before a resume trusts it.

Every batch file records (root attributes, ``proof``): the sweep definition's digest
(``sweep_digest``), its batch index (``batch``), the batch size and runs per point it was cut with
(``batch_runs``, ``runs_per_point``) and its range of flattened (point, run) pairs
(``pair_start``, ``pair_stop``: pairs ``point * runs_per_point + run`` in [start, stop)); and a
``sha256`` on every dataset (``store.add_checksums``).  ``problem`` checks all of it against the
sweep and the file's name: a batch file of another sweep definition is refused (``SceneError``:
use another --out), one that does not prove what it holds (damaged, a dataset without checksum,
another batch's file copied under this name, a file of an earlier version without the proof or,
without the settle state that the classes need, /settle_q (2D) or /settle_nodes (3D)) is
reported and computed again.  ``foreign`` scans a folder for batch files of another definition, so
that ``--check`` refuses what the real command refuses.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .scene import SceneError

PROOF_KEYS = ("sweep_digest", "batch", "batch_runs", "runs_per_point", "pair_start", "pair_stop")


def proof(sweep, b: int) -> dict:
    """The root attributes that tie batch file ``b`` to ``sweep`` (``PROOF_KEYS``)."""
    total = len(sweep.points) * sweep.runs_per_point
    start = b * sweep.batch_runs
    return {"sweep_digest": sweep.digest, "batch": int(b), "batch_runs": int(sweep.batch_runs),
            "runs_per_point": int(sweep.runs_per_point), "pair_start": int(start),
            "pair_stop": int(min(start + sweep.batch_runs, total))}


def _text(v):
    return v.decode() if isinstance(v, bytes) else v


def foreign_digest(f) -> str | None:
    """The sweep digest recorded in batch file ``f``; None when it cannot be read."""
    import h5py

    try:
        with h5py.File(f, "r") as h:
            d = h.attrs.get("sweep_digest")
    except Exception:                     # damaged: the resume reports it and computes it again
        return None
    return None if d is None else str(_text(d))


def refuse_foreign(f, sweep) -> None:
    """SceneError when batch file ``f`` records another sweep definition than ``sweep``'s."""
    d = foreign_digest(f)
    if d is not None and d != sweep.digest:
        raise SceneError(f"{f} belongs to a different sweep definition (digest {d}, this one {sweep.digest}); "
                         "use another --out")


def foreign(out_dir, sweep) -> None:
    """Refuse (SceneError) when ``out_dir/batches`` holds a batch file of another sweep definition."""
    folder = Path(out_dir) / "batches"
    if folder.is_dir():
        for f in sorted(folder.glob("batch_*.h5")):
            refuse_foreign(f, sweep)


def problem(f, sweep, b: int) -> str | None:
    """None when batch file ``f`` is batch ``b`` of ``sweep``, sound and proven; else a one-line
    reason to compute it again.  Raises SceneError for a file of another sweep definition."""
    import h5py

    from .store import verify

    refuse_foreign(f, sweep)
    damage = verify(f, require=True)              # a dataset without checksum is not trusted
    if damage is not None:
        return damage
    from .sweep import _batch_pairs

    want = proof(sweep, b)
    rec = ("q", "settle_q") if sweep.scene.dimension == 2 else ("quaternions", "nodes", "frames_d1", "settle_nodes")
    with h5py.File(f, "r") as h:
        missing = [k for k in ("point", "run", *rec, "forces", "status", "newton_max") if k not in h]
        if missing:
            return f"no /{', /'.join(missing)}"
        got = {k: _text(h.attrs.get(k)) for k in PROOF_KEYS}
        bad = [k for k in PROOF_KEYS if got[k] is None or str(got[k]) != str(want[k])]
        if bad:
            return "does not prove it is this batch (" + ", ".join(f"{k} = {got[k]!r}, expected {want[k]!r}"
                                                                    for k in bad) + ")"
        pi, ri = _batch_pairs(sweep, b)
        if not (np.array_equal(h["point"][()], pi) and np.array_equal(h["run"][()], ri)):
            return "its /point and /run are not this batch's"
        if any(h[k].shape[0] != len(pi) for k in (*rec, "forces", "status", "newton_max")):
            return "its datasets do not hold this batch's runs"
    return None
