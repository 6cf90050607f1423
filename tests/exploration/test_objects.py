import math

from hypothesis import given
from hypothesis import strategies as st

from palpate.exploration import Circle


def test_circle_pose_examples():
    circle = Circle(centre_x_mm=100.0, centre_y_mm=50.0, radius_mm=40.0)
    angle, offset = circle.edge_pose(150.0, 50.0)
    assert (angle, offset) == (0.0, 10.0)
    angle, offset = circle.edge_pose(100.0, 20.0)
    assert math.isclose(angle, 270.0) and math.isclose(offset, -10.0)


@given(
    angle=st.floats(0.0, 359.99),
    offset=st.floats(-30.0, 30.0),
    radius=st.floats(35.0, 80.0),
)
def test_point_and_pose_are_inverse(angle, offset, radius):
    circle = Circle(radius_mm=radius)
    pose = circle.edge_pose(*circle.point(angle, offset))
    assert math.isclose(pose.offset_mm, offset, abs_tol=1e-9)
    assert math.isclose((pose.angle_deg - angle + 180.0) % 360.0 - 180.0, 0.0, abs_tol=1e-7)
