"""warp_filament: ensembles of elastic filaments buckling in Stokes flow, on Warp (CUDA or CPU).

Data path: scene (``scene``) -> kernel specialisation (``kernels.builder.build``, the device code in
the repository's top-level ``kernels/`` folder, installed as ``warp_filament.kernels``; the choice
among its variants: ``variants``) -> time stepping (``engine``, ``options``, ``schemes``, ``grid``)
-> diagnostics (``diagnostics``, ``classify``) -> store (``store``) -> statistics and plots
(``stats``, ``plots``).
"""
__version__ = "0.2.0"


def _source_kernels():
    """In a source checkout used without installing (PYTHONPATH), load ../kernels as
    warp_filament.kernels, which an install maps there (pyproject's package-dir); also where an
    editable install of another checkout would map it to that checkout's kernels."""
    import importlib.util
    import os
    import sys

    if "warp_filament.kernels" in sys.modules:
        return
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "kernels")
    found = importlib.util.find_spec(__name__ + ".kernels")
    if found is not None and found.origin is not None:     # installed (a stale __pycache__ folder is no package)
        here = os.path.dirname(os.path.dirname(os.path.abspath(found.origin)))
        mine = here in (os.path.dirname(os.path.abspath(__file__)), os.path.dirname(src))
        if mine or not os.path.isfile(os.path.join(src, "__init__.py")):
            return
        # an editable install of another checkout maps warp_filament.kernels there: this checkout's
        # package (on PYTHONPATH) takes its own ../kernels
    spec = importlib.util.spec_from_file_location(__name__ + ".kernels", os.path.join(src, "__init__.py"),
                                                  submodule_search_locations=[src])
    if spec is None:
        return
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    globals()["kernels"] = mod


_source_kernels()

from .api import run, run_to_store  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402
from .store import open_xarray  # noqa: E402
from .summary import summarise  # noqa: E402
from .tables import to_dataframe  # noqa: E402

__all__ = ["Scene", "SceneError", "load_scene", "open_xarray", "run", "run_to_store", "summarise",
           "to_dataframe", "__version__"]
