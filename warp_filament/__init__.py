"""warp_filament: ensembles of elastic filaments buckling in Stokes flow, on Warp (CUDA or CPU).

Data path: scene (``scene``) -> kernel specialisation (``kernels.builder.build``) -> time
stepping (``engine``, ``schemes``, ``grid``) -> diagnostics (``diagnostics``) -> store (``store``).
"""
__version__ = "0.2.0"

from .api import run, run_to_store  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402
from .store import open_xarray  # noqa: E402
from .summary import summarise  # noqa: E402
from .tables import to_dataframe  # noqa: E402

__all__ = ["Scene", "SceneError", "load_scene", "open_xarray", "run", "run_to_store", "summarise",
           "to_dataframe", "__version__"]
