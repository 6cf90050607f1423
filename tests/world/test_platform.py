import jax
import numpy as np
import pytest

from palpate.world import Circle, SimulatedFingertip, SimulatedPlatform, Workspace, WorkspaceError


def make_platform(seed=0):
    return SimulatedPlatform(jax.random.PRNGKey(seed), stimulus=Circle(100.0, 80.0, 40.0))


def test_moves_and_reports_position():
    platform = make_platform()
    assert platform.position() == (0.0, 0.0)
    platform.move_to(140.0, 80.0)
    assert platform.position() == (140.0, 80.0)


@pytest.mark.parametrize(
    "x, y, named",
    [(-0.1, 10.0, "x_mm"), (650.5, 10.0, "x_mm"), (10.0, 300.01, "y_mm"), (10.0, -5.0, "y_mm"),
     (float("nan"), 10.0, "x_mm"), (10.0, "far", "y_mm")],
)  # fmt: skip
def test_move_outside_workspace_raises_and_stays(x, y, named):
    platform = make_platform()
    platform.move_to(120.0, 90.0)
    with pytest.raises(WorkspaceError, match=named):
        platform.move_to(x, y)
    assert platform.position() == (120.0, 90.0)


def test_start_outside_workspace_is_refused():
    with pytest.raises(WorkspaceError, match="x_mm"):
        SimulatedPlatform(jax.random.PRNGKey(0), workspace=Workspace(x_min_mm=10.0))


def test_tap_is_the_sensor_tap_at_the_pose_under_the_platform():
    platform = make_platform(seed=3)
    platform.move_to(140.0, 80.0)  # on the edge, outward normal 0 deg
    tap = platform.tap()
    expected_key = jax.random.split(jax.random.PRNGKey(3))[1]
    expected = SimulatedFingertip().tap(expected_key, Circle(100.0, 80.0, 40.0).edge_pose(140, 80))
    np.testing.assert_array_equal(tap, expected)


def test_taps_over_air_and_object_differ():
    platform = make_platform()
    platform.move_to(100.0, 80.0)  # the object's centre
    pressed = platform.tap().astype(float)
    platform.move_to(160.0, 80.0)  # 20 mm past the edge
    air = platform.tap().astype(float)
    assert (air[40:60].mean(0) - pressed[40:60].mean(0)).max() > 100
    assert np.abs(air[40:60].mean(0) - air[:5].mean(0)).max() < 5  # air: rest all along
