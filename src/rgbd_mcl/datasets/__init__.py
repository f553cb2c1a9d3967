"""RGBD datasets, one loader per format, all behind the ``Dataset`` protocol."""

from rgbd_mcl.datasets.base import Dataset, RGBDFrame

__all__ = ["Dataset", "RGBDFrame"]
