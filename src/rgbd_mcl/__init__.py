"""rgbd-mcl: Monte Carlo localization in a coloured 3D point map from an RGBD camera."""

from rgbd_mcl._cache import configure_numba_cache

configure_numba_cache()  # before any kernel module is imported

from rgbd_mcl.errors import RgbdMclError
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["ColorPointMap", "RgbdMclError", "__version__"]
__version__ = "0.1.0"
