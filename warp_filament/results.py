"""What ``api.run`` returns besides the records: the final-shape classes and features of every run,
computed exactly as the stores compute them (``store.class_datasets``), so that a Python user gets
what the CLI stores.

``with_classes(result, scene)`` adds to a batch result (``engine.BatchResult`` or
``engine3d.BatchResult3D``):

* ``classes`` (runs,) int codes of ``classify.CLASS_CODES`` (the store's /class);
* ``class_names`` (runs,) the same as names ('flip', 'loop', ...);
* ``features`` {name: (runs,) array} (the store's /features/*).
"""
from __future__ import annotations

import numpy as np


def class_arrays(result, scene) -> dict:
    """{'class': codes, 'features/<name>': values} of a batch result of ``scene``, as its store has
    them (2D: from the settle state and the final record with the scene's contact range; 3D: from the
    nodes and frames)."""
    from .store import class_datasets

    if getattr(scene, "dimension", 2) == 3:
        return class_datasets(result.tau, None, result.status, nodes=result.nodes, d1=result.d1,
                              settle_nodes=getattr(result, "settle_nodes", None),
                              settle_tau=getattr(result, "settle_tau", None))
    return class_datasets(result.tau, result.q, result.status, scene.contact,
                          settle_q=getattr(result, "settle_q", None), settle_tau=getattr(result, "settle_tau", None))


def code_names(codes) -> np.ndarray:
    """(runs,) class names of class codes (``classify.CLASS_CODES``)."""
    from .classify import CLASS_CODES

    by_code = {v: k for k, v in CLASS_CODES.items()}
    return np.array([by_code[int(c)] for c in np.asarray(codes).ravel()], dtype=object).reshape(np.shape(codes))


def with_classes(result, scene):
    """``result`` with ``classes``, ``class_names`` and ``features`` set (module docstring)."""
    arrays = class_arrays(result, scene)
    result.classes = np.asarray(arrays.pop("class"))
    result.class_names = code_names(result.classes)
    result.features = {k.split("/", 1)[1]: np.asarray(v) for k, v in arrays.items()}
    return result
