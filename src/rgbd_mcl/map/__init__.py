"""Coloured point maps, their neighbour-search indexes, map building and file I/O."""

from rgbd_mcl.map.index import INDEX_NAMES, NeighbourIndex, Neighbours, build_index
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["INDEX_NAMES", "ColorPointMap", "NeighbourIndex", "Neighbours", "build_index"]
