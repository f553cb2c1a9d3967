import numpy as np

from rgbd_mcl.datasets.base import Dataset
from rgbd_mcl.geometry import planar_from_matrix
from rgbd_mcl.sim.dataset import SimulatedApartment


def test_simulated_apartment_is_a_dataset(apartment):
    ds = SimulatedApartment("quick", seed=0, scene=apartment, stride=8)
    assert isinstance(ds, Dataset)
    n = len(ds)
    assert (
        ds.timestamps().shape == (n,)
        and ds.groundtruth().shape == (n, 4, 4)
        and ds.odometry().shape == (n, 4, 4)
    )
    np.testing.assert_allclose(ds.odometry()[0], ds.groundtruth()[0])
    np.testing.assert_allclose(planar_from_matrix(ds.groundtruth()), ds.route.poses, atol=1e-12)
    frames = list(ds.frames())
    assert len(frames) == n
    assert frames[0].depth.shape == (ds.intrinsics.height, ds.intrinsics.width) == (60, 80)
    np.testing.assert_allclose([f.timestamp for f in frames], ds.timestamps())
    again = ds.frame(7)
    np.testing.assert_array_equal(again.depth, frames[7].depth)
    np.testing.assert_array_equal(again.rgb, frames[7].rgb)
    assert ds.T_base_camera.shape == (4, 4)
