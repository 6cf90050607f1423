import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from palpate.world import Circle, Ellipse, RoundedSquare, object_named
from palpate.world.objects import outline

SHAPES = [Circle(100.0, 50.0, 40.0), Ellipse(325.0, 150.0, 55.0, 30.0), RoundedSquare()]


def test_circle_pose_examples():
    circle = Circle(centre_x_mm=100.0, centre_y_mm=50.0, radius_mm=40.0)
    angle, offset = circle.edge_pose(150.0, 50.0)
    assert (float(angle), float(offset)) == (0.0, 10.0)
    angle, offset = circle.edge_pose(100.0, 20.0)
    assert math.isclose(angle, 270.0, abs_tol=1e-4) and math.isclose(offset, -10.0, abs_tol=1e-4)


@given(angle=st.floats(0.0, 359.99), offset=st.floats(-30.0, 30.0), radius=st.floats(35.0, 80.0))
@settings(deadline=None)
def test_point_and_pose_are_inverse(angle, offset, radius):
    circle = Circle(radius_mm=radius)
    pose = circle.edge_pose(*circle.point(angle, offset))
    assert math.isclose(pose.offset_mm, offset, abs_tol=1e-3)
    assert math.isclose((pose.angle_deg - angle + 180.0) % 360.0 - 180.0, 0.0, abs_tol=1e-3)


def dense_outline(shape, n=20000):
    if isinstance(shape, Ellipse):
        t = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return np.stack([shape.centre_x_mm + shape.a_mm * np.cos(t),
                         shape.centre_y_mm + shape.b_mm * np.sin(t)], -1)  # fmt: skip
    return outline(shape, 2000)


@pytest.mark.parametrize("shape", SHAPES[1:], ids=["ellipse", "rounded-square"])
def test_signed_distance_is_the_distance_to_the_outline(shape):
    """Within the explored band of the edge, where the experiments use it."""
    edge = dense_outline(shape)
    rng = np.random.default_rng(0)
    for _ in range(25):
        x, y = rng.uniform(-9, 9, 2) + edge[rng.integers(len(edge))]
        expected = np.hypot(*(edge - [x, y]).T).min()
        assert abs(abs(float(shape.signed_distance(x, y))) - expected) < 0.05


@pytest.mark.parametrize("shape", SHAPES, ids=["circle", "ellipse", "rounded-square"])
def test_boundary_lies_on_the_edge_and_normals_point_out(shape):
    for fraction in np.linspace(0, 1, 37)[:-1]:
        x, y = (float(v) for v in shape.boundary(fraction))
        pose = shape.edge_pose(x, y)
        assert abs(float(pose.offset_mm)) < 1e-3
        # a step along the normal goes out by exactly that distance
        a = np.deg2rad(float(pose.angle_deg))
        out = shape.edge_pose(x + 2.0 * np.cos(a), y + 2.0 * np.sin(a))
        assert abs(float(out.offset_mm) - 2.0) < 1e-3


@pytest.mark.parametrize("shape", SHAPES, ids=["circle", "ellipse", "rounded-square"])
def test_outline_is_the_boundary_at_even_fractions_and_closes(shape):
    points = outline(shape, 13)
    assert points.shape == (13, 2)
    for fraction, point in zip(np.linspace(0, 1, 13), points, strict=True):
        np.testing.assert_allclose(point, [float(v) for v in shape.boundary(fraction)], atol=1e-4)
    np.testing.assert_allclose(points[0], points[-1], atol=1e-4)


@pytest.mark.parametrize("shape", SHAPES, ids=["circle", "ellipse", "rounded-square"])
def test_perimeter_matches_the_outline(shape):
    edge = dense_outline(shape)
    length = np.hypot(*np.diff(np.vstack([edge, edge[:1]]), axis=0).T).sum()
    assert shape.perimeter_mm == pytest.approx(length, rel=2e-3)


def test_rounded_square_normals_are_axis_aligned_on_its_sides():
    square = RoundedSquare(0.0, 0.0, 35.0, 8.0)
    assert float(square.edge_pose(36.0, 5.0).angle_deg) == pytest.approx(0.0, abs=1e-4)
    assert float(square.edge_pose(-5.0, 30.0).angle_deg) == pytest.approx(90.0, abs=1e-4)
    assert float(square.edge_pose(40.0, 40.0).angle_deg) == pytest.approx(45.0, abs=1e-3)


def test_unknown_object_is_refused():
    with pytest.raises(ValueError, match="unknown object 'star'"):
        object_named("star")
