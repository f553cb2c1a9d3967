import numpy as np
import pytest

from rgbd_mcl.camera import XTION
from rgbd_mcl.geometry import invert, transform_points
from rgbd_mcl.sim import CameraNoise, RGBDCamera, observe, subsampled
from rgbd_mcl.sim.camera import DEFAULT_HEIGHT, DEFAULT_TILT_DEG
from tests.builders import ORIGIN, level_camera, wall_scene

POSES = [np.array([1.5, 3.05, 0.0]), np.array([5.0, 3.55, 2.8]), np.array([2.6, 6.9, -0.4])]


@pytest.mark.parametrize("d", [0.8, 2.0, 3.4])
def test_facing_a_wall_every_pixel_sees_its_distance(d):
    frame = level_camera(wall_scene(d)).render(ORIGIN, np.random.default_rng(0))
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    np.testing.assert_allclose(frame.depth, d, rtol=1e-6)


def test_readings_out_of_range_are_zero():
    rng = np.random.default_rng(0)
    too_near = level_camera(wall_scene(0.4)).render(ORIGIN, rng)
    assert (too_near.depth == 0).all()
    too_far = level_camera(wall_scene(5.0)).render(ORIGIN, rng)
    assert (too_far.depth[:240] == 0).all()  # the upper half sees only the wall
    assert (too_far.depth[-1] > 0).all()  # the bottom rows see the floor within range


#: Kinect depth noise sigma(z) = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2, worked out by hand:
#: 1 m: 1.2 + 1.9 * 0.36 = 1.884 mm; 2.5 m: 1.2 + 1.9 * 4.41 = 9.579 mm; 3 m: 1.2 + 1.9 * 6.76 = 14.044 mm.
SIGMA_BY_HAND_M = {1.0: 0.001884, 2.5: 0.009579, 3.0: 0.014044}


def test_depth_noise_sigma_has_the_kinect_values():
    z = np.array(list(SIGMA_BY_HAND_M))
    np.testing.assert_allclose(CameraNoise().depth_sigma(z), list(SIGMA_BY_HAND_M.values()), rtol=1e-9)


def test_simulated_depth_noise_has_the_kinect_spread():
    sensor = CameraNoise(disparity_step=0.0, dropout=0.0)
    for d, sigma in SIGMA_BY_HAND_M.items():
        frame = level_camera(wall_scene(d), sensor).render(ORIGIN, np.random.default_rng(1), stride=2)
        wall = frame.depth[:120]  # rows above the horizon see only the wall
        error = wall[wall > 0] - d
        assert np.std(error) == pytest.approx(sigma, rel=0.1), d
        assert abs(np.mean(error)) < 0.1 * sigma, d


def test_disparity_quantisation_makes_steps_that_grow_with_distance():
    sensor = CameraNoise(dropout=0.0).noiseless()
    steps = []
    for d in (1.0, 3.0):
        z = level_camera(wall_scene(d), sensor).render(ORIGIN, np.random.default_rng(0), stride=4).depth
        fb = XTION.fx * sensor.baseline
        assert np.abs(z - d).max() <= d * d / fb * sensor.disparity_step  # within one step
        steps.append(d * d / fb * sensor.disparity_step)
    assert steps[1] == pytest.approx(9 * steps[0])


def test_depth_edges_and_grazing_floor_are_missing():
    cam = level_camera(wall_scene(3.0, blocker=True), height=0.6)
    frame = cam.render(ORIGIN, np.random.default_rng(0))
    row = frame.depth[200]
    # columns where the blocker's silhouette meets the wall behind it
    trace = cam.trace(ORIGIN, np.arange(640), np.full(640, 200))
    jumps = np.nonzero(np.abs(np.diff(trace.z)) > 0.5)[0]
    assert len(jumps) == 2
    for j in jumps:
        assert row[j] == 0 and row[j + 1] == 0
    assert row[jumps[0] - 3] > 0 and row[jumps[0] + 4] > 0


def test_grazing_floor_is_missing_though_in_range():
    cam = level_camera(wall_scene(10.0), height=0.6)
    frame = cam.render(ORIGIN, np.random.default_rng(0), stride=2)
    # rows 160-167 meet the floor 3.5-4.3 m away, under 10 degrees: more than 80 from its normal
    v = np.arange(160, 168)
    tr = cam.trace(ORIGIN, np.full(v.size, 160), v, cam.frame_intrinsics(2))
    assert (tr.z < 4.5).all() and (tr.cos < np.cos(np.radians(80))).all()
    assert (frame.depth[160:168] == 0).all()
    assert (frame.depth[180:] > 0).all()


def test_sparse_pixels_equal_the_full_render_without_noise(apartment):
    cam = RGBDCamera(apartment, noise=CameraNoise().noiseless())
    rng = np.random.default_rng(5)
    for pose in POSES:
        full = cam.render(pose, rng)
        u, v = rng.integers(0, 640, 3000), rng.integers(0, 480, 3000)
        u[:4], v[:4] = [0, 639, 0, 639], [0, 0, 479, 479]  # corners: neighbours outside the image
        depth, rgb = cam.render_pixels(pose, u, v, rng)
        np.testing.assert_array_equal(depth, full.depth[v, u])
        np.testing.assert_array_equal(rgb, full.rgb[v, u])
        assert (depth > 0).mean() > 0.5


def test_strided_render_is_the_subsampled_camera(camera):
    frame = camera.render(POSES[0], np.random.default_rng(0), stride=2)
    assert frame.depth.shape == (240, 320)
    K = camera.frame_intrinsics(2)
    assert K == subsampled(XTION, 2) and (K.width, K.height, K.fx) == (320, 240, XTION.fx / 2)


def test_same_generator_state_same_frame(camera):
    a = camera.render(POSES[1], np.random.default_rng(7), stride=4)
    b = camera.render(POSES[1], np.random.default_rng(7), stride=4)
    c = camera.render(POSES[1], np.random.default_rng(8), stride=4)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert not np.array_equal(a.depth, c.depth)


def test_observed_points_lie_on_the_scene_in_the_optical_frame(apartment, camera):
    rng = np.random.default_rng(2)
    for pose in POSES:
        points, rgb = observe(apartment, pose, 2000, rng)
        assert points.dtype == np.float32 and rgb.dtype == np.uint8 and len(points) == len(rgb)
        assert 1000 < len(points) <= 2000
        assert (points[:, 2] >= 0.5).all() and (points[:, 2] <= 4.5).all()
        world = transform_points(camera.T_world_camera(pose), points)
        d = apartment.distance_to_surface(world)
        # noise plus quantisation at up to 4.5 m: a few centimetres at most
        assert np.percentile(d, 50) < 0.01 and np.percentile(d, 99) < 0.08
        # and back into the camera: the optical axis looks forward and down the tilt
        cam_world = camera.T_world_camera(pose)
        np.testing.assert_allclose(transform_points(invert(cam_world), world), points, atol=1e-4)


def test_default_mount_sees_floor_and_walls(camera):
    T = camera.T_base_camera
    assert T[2, 3] == DEFAULT_HEIGHT
    forward = T[:3, :3] @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arcsin(-forward[2])) == pytest.approx(DEFAULT_TILT_DEG)


def test_pixels_outside_the_image_are_rejected(camera):
    from rgbd_mcl.errors import ConfigError

    with pytest.raises(ConfigError):
        camera.render_pixels(POSES[0], np.array([640]), np.array([0]), np.random.default_rng(0))
