"""geometry.relative_pose is the one frame change: the window builder's former `_relative`
formula gives the same numbers, one pose at a time or batched."""

import numpy as np

from coopuq.geometry import relative_pose


def scalar_relative(src: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """(x, y, θ) of `src` in the frame of `ref`, written out as coopuq/data/windows.py did."""
    c, s = np.cos(ref[2]), np.sin(ref[2])
    dx, dy = src[0] - ref[0], src[1] - ref[1]
    phi = (src[2] - ref[2] + np.pi) % (2 * np.pi) - np.pi
    return c * dx + s * dy, -s * dx + c * dy, phi


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-20.0, 20.0, (n, 2)), rng.uniform(-10.0, 10.0, n)])


def test_relative_pose_equals_the_scalar_formula_on_random_poses():
    rng = np.random.default_rng(0)
    src, ref = random_poses(rng, 2000), random_poses(rng, 2000)
    expected = np.array([scalar_relative(p, r) for p, r in zip(src, ref, strict=True)])
    single = np.array([relative_pose(p, r) for p, r in zip(src, ref, strict=True)])
    np.testing.assert_array_equal(single, expected)
    np.testing.assert_array_equal(relative_pose(src, ref), expected)
    # one reference for many poses, as a window's frames are seen from its last pose
    np.testing.assert_array_equal(
        relative_pose(src, ref[0]), [scalar_relative(p, ref[0]) for p in src]
    )


def test_relative_pose_is_the_inverse_of_composing_the_frames():
    rng = np.random.default_rng(1)
    src, ref = random_poses(rng, 200), random_poses(rng, 200)
    rel = relative_pose(src, ref)
    c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    back = ref[:, :2] + np.column_stack(
        [c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]]
    )
    np.testing.assert_allclose(back, src[:, :2], atol=1e-12)
    turn = np.angle(np.exp(1j * (ref[:, 2] + rel[:, 2] - src[:, 2])))
    np.testing.assert_allclose(turn, 0.0, atol=1e-12)
    assert np.all((rel[:, 2] >= -np.pi) & (rel[:, 2] < np.pi))
