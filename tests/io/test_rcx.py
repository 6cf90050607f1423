import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from palpate.io.rcx import RcxAxes, RcxError
from palpate.world.protocols import Workspace, WorkspaceError


def test_moves_inside_the_workspace_are_sent_as_the_controller_expects():
    axes = RcxAxes("rcxsim://", speed=30)
    axes.move_to(325.0, 150.5)
    axes.move_to(12, 0)
    assert axes.position() == (12.0, 0.0) and axes.query_position() == (12.0, 0.0)
    log = axes.port.emulator.log
    assert log[:3] == ["@SERVO ON\r\n", "@?WHRXY\r\n", "@MOVE P, 325.00 150.50 0 0 0 0, S=30\r\n"]
    assert all(len(line) <= 80 for line in log)
    axes.close()
    assert log[-1] == "@SERVO OFF\r\n" and not axes.port.is_open


def test_a_move_outside_the_workspace_stops_the_axes():
    axes = RcxAxes("rcxsim://", workspace=Workspace(x_max_mm=400.0))
    with pytest.raises(WorkspaceError, match="x_mm=500 is outside"):
        axes.move_to(500.0, 10.0)
    assert axes.stopped and axes.port.emulator.log[-1] == "@SERVO OFF\r\n"
    assert not any(line.startswith("@MOVE") for line in axes.port.emulator.log)
    with pytest.raises(RcxError, match="stopped"):
        axes.move_to(10.0, 10.0)


def test_an_ng_answer_stops_the_axes_with_a_clear_error():
    axes = RcxAxes("rcxsim://?ng=4")  # servo on, query, one move, then NG
    axes.move_to(100.0, 100.0)
    with pytest.raises(RcxError, match="answered NG to '@MOVE P, 200.00"):
        axes.move_to(200.0, 100.0)
    assert axes.stopped and not axes.port.emulator.servo
    assert axes.position() == (100.0, 100.0)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="speed"):
        RcxAxes("rcxsim://", speed=80, max_speed=50)


coordinate = st.floats(-100.0, 800.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=8))
def test_every_move_is_either_sent_exactly_or_stops_the_axes(targets):
    """Random targets in and around the workspace: inside, the controller ends exactly where it
    was sent (to its 0.01 mm resolution); the first outside stops the axes with nothing sent."""
    axes = RcxAxes("rcxsim://")
    for x, y in targets:
        moves = sum(line.startswith("@MOVE") for line in axes.port.emulator.log)
        if 0 <= x <= 650 and 0 <= y <= 300:
            axes.move_to(x, y)
            assert axes.query_position() == pytest.approx((x, y), abs=0.006)
        else:
            with pytest.raises(WorkspaceError):
                axes.move_to(x, y)
            assert axes.stopped and not axes.port.emulator.servo
            assert sum(line.startswith("@MOVE") for line in axes.port.emulator.log) == moves
            break
    axes.close()


@pytest.mark.parametrize(
    "limits, says",
    [({"x_max_mm": float("inf")}, "x limits must be finite"),
     ({"y_min_mm": float("nan")}, "y limits must be finite"),
     ({"x_min_mm": 400.0, "x_max_mm": 100.0}, r"x limits are inverted or empty: \[400, 100\]"),
     ({"y_max_mm": "300"}, "y limits must be finite numbers")],
)  # fmt: skip
def test_a_workspace_that_bounds_nothing_is_refused(limits, says):
    with pytest.raises(ValueError, match=says):
        Workspace(**limits)


def test_a_coordinate_that_is_not_a_number_stops_the_axes_and_sends_nothing():
    axes = RcxAxes("rcxsim://")
    with pytest.raises(WorkspaceError, match="x_mm must be a number of mm, got '100'"):
        axes.move_to("100", 10.0)
    assert axes.stopped and not any(line.startswith("@MOVE") for line in axes.port.emulator.log)
