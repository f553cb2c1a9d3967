"""The indexes' compiled interface for kernels in other packages (the filter's likelihood, the GPU
backend): what they may call or type-check from numba code, so nothing outside ``map/`` imports a
private ``_*kernels`` module. The compiled code itself stays in those modules, whose sources key the
numba cache (rgbd_mcl._cache.kernel_source_hash)."""

from rgbd_mcl.map._field_kernels import RECORD, U32, FieldArrays, record_cost, record_of, voxel_of
from rgbd_mcl.map._find import best_match
from rgbd_mcl.map._grid_kernels import NEAR_SPLIT, PAD, GridArrays
from rgbd_mcl.map._lookup_kernels import LookupArrays
from rgbd_mcl.map._search_kernels import scalar_load, search_r2, source_stamp, stack_array

__all__ = [
           "NEAR_SPLIT",
           "PAD",
           "RECORD",
           "U32",
           "FieldArrays",
           "GridArrays",
           "LookupArrays",
           "best_match",
           "record_cost",
           "record_of",
           "scalar_load",
           "search_r2",
           "source_stamp",
           "stack_array",
           "voxel_of",
]
