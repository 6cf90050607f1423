import time
from types import SimpleNamespace

import can
import jax
import numpy as np
import pytest

from palpate.io.can import decode_frames
from palpate.io.can_fingertip import SensorTimeout
from palpate.io.rcx import RcxAxes
from palpate.io.rig import NxtTapper, PublishingTapper, RigPlatform, simulated_rig
from palpate.world.objects import Circle
from palpate.world.platform import SimulatedPlatform
from palpate.world.protocols import WorkspaceError


class FakeMotor:
    def __init__(self):
        self.calls = []

    def turn(self, power, degrees):
        self.calls.append(("turn", power, degrees))

    def idle(self):
        self.calls.append(("idle",))


class FakeSensor:
    def __init__(self, fail=False):
        self.fail, self.armed = fail, 0

    def arm(self):
        self.armed += 1

    def tap(self, key=None, pose=None):
        if self.fail:
            raise SensorTimeout("no frame")
        return np.zeros((100, 12), np.uint8)


def _rig(sensor=None, **kwargs):
    axes = RcxAxes("rcxsim://", speed=20)
    return RigPlatform(axes, NxtTapper(FakeMotor(), power=40, degrees=90),
                       sensor or FakeSensor(), **kwargs)  # fmt: skip


def test_the_rig_moves_arms_and_taps_in_order():
    rig = _rig()
    rig.move_to(10.0, 20.0)
    assert rig.tap().shape == (100, 12) and rig.sensor.armed == 1
    assert rig.tapper.motor.calls == [("turn", 40, 90), ("turn", -40, 90)]
    assert rig.axes.port.emulator.log[-1] == "@MOVE P, 10.00 20.00 0 0 0 0, S=20\r\n"
    assert rig.position() == (10.0, 20.0)


def test_a_move_outside_the_workspace_or_too_long_stops_everything():
    rig = _rig()
    with pytest.raises(WorkspaceError, match="y_mm=400 is outside"):
        rig.move_to(10.0, 400.0)
    assert rig.stopped and rig.axes.stopped and rig.tapper.motor.calls == [("idle",)]
    assert not rig.axes.port.emulator.servo
    with pytest.raises(RuntimeError, match="the rig is stopped"):
        rig.tap()

    rig = _rig(max_move_mm=5.0)
    rig.move_to(3.0, 4.0)  # 5 mm from the origin: allowed
    with pytest.raises(WorkspaceError, match="move of 10.0 mm .* longer than max_move_mm=5"):
        rig.move_to(3.0, 14.0)
    assert rig.axes.stopped and rig.position() == (3.0, 4.0)

    rig = _rig(max_move_mm=25.0)
    rig.axes.position = lambda: (float("nan"), 0.0)  # a position the controller garbled
    with pytest.raises(WorkspaceError, match="position .* is not known, so no move is bounded"):
        rig.move_to(600.0, 290.0)
    assert rig.axes.stopped
    assert not any(line.startswith("@MOVE") for line in rig.axes.port.emulator.log)


def test_an_ng_answer_or_a_sensor_timeout_stops_everything():
    rig = RigPlatform(RcxAxes("rcxsim://?ng=3"), NxtTapper(FakeMotor()), FakeSensor())
    with pytest.raises(RuntimeError, match="answered NG"):
        rig.move_to(1.0, 1.0)
    assert rig.stopped and rig.tapper.motor.calls == [("idle",)]

    rig = _rig(FakeSensor(fail=True))
    with pytest.raises(SensorTimeout):
        rig.tap()
    assert rig.stopped and rig.axes.stopped and rig.tapper.motor.calls[-1] == ("idle",)


def test_the_nxt_tapper_refuses_a_power_out_of_range():
    with pytest.raises(ValueError, match="power"):
        NxtTapper(FakeMotor(), power=0)


def test_without_nxt_python_the_tapper_says_what_to_install():
    try:
        import nxt  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"pip install 'palpate\[nxt\]'"):
            NxtTapper()
    else:
        pytest.skip("nxt-python is installed")


class SlowListener(can.Listener):
    """Holds up the receiving thread, as a loaded machine does."""

    def on_message_received(self, msg):
        time.sleep(2e-4)


def test_the_simulated_rig_reads_back_the_taps_it_publishes():
    circle = Circle()
    key = jax.random.PRNGKey(3)
    # the receiving thread lags the sender by about a tap's frames (240 x 0.2 ms), which would
    # open each window on the last tap's rest frames were the tapper not to wait for delivery
    with simulated_rig(key, start_mm=circle.point(30.0, 0.0), stimulus=circle,
                       listeners=[SlowListener()]) as rig:  # fmt: skip
        taps = [rig.tap() for _ in range(3)]
        rig.move_to(*circle.point(30.0, 2.0))
        taps.append(rig.tap())
        assert sum(rig.sensor.dropped.values()) == 0 and rig.tapper.spoilt == 0
        fingertip = rig.axes.sensor
    # a session of its own, not the nominal fingertip's
    shift = np.asarray(fingertip.session.rest_counts) - fingertip.params.rest_counts
    assert np.abs(shift).min() > 0
    # the same taps as the simulated platform gives directly, byte for byte
    world = SimulatedPlatform(key, fingertip, stimulus=circle, start_mm=circle.point(30.0, 0.0))
    direct = [world.tap() for _ in range(3)]
    world.move_to(*circle.point(30.0, 2.0))
    direct.append(world.tap())
    np.testing.assert_array_equal(np.stack(taps), np.stack(direct))


@pytest.mark.parametrize("fault_rate", [0.1, 0.4])
def test_a_faulty_bus_still_fills_every_tap_window(fault_rate):
    """The tapper sends rest samples enough to make up what its faults spoil (at 0.1 and more
    the 20 it sent before were too few: every tap timed out)."""
    circle = Circle()
    with simulated_rig(jax.random.PRNGKey(5), start_mm=circle.point(30.0, 0.0), stimulus=circle,
                       fault_rate=fault_rate) as rig:  # fmt: skip
        taps = [rig.tap() for _ in range(3)]
        spoilt, dropped = rig.tapper.spoilt, sum(rig.sensor.dropped.values())
    assert all(tap.shape == (100, 12) for tap in taps)
    assert spoilt > 3 * 240 * fault_rate * 0.8 and dropped >= spoilt


def test_the_publishing_tapper_keeps_the_fingertips_clock_from_tap_to_tap():
    """Taps published back to back are stamped as one stream: no frame earlier than the last,
    so none is dropped as out of order, however fast the simulator sends them."""
    sent, tap = [], np.full((100, 12), 200, np.uint8)
    tapper = PublishingTapper(SimpleNamespace(send=sent.append), lambda: tap, rest_after=5)
    tapper.tap()
    tapper.tap()
    stamps = [frame.timestamp for frame in sent]
    assert stamps == sorted(stamps) and len(sent) == 2 * 2 * 105
    decoded = decode_frames(sent)
    assert len(decoded.samples) == 210 and sum(decoded.dropped.values()) == 0


def test_the_simulated_rigs_channels_are_their_own_and_carry_no_channel_number():
    # python-can's log writers read a channel's trailing digits as its number, and the BLF
    # writer packs it in 16 bits: one id in ten ending in five digits killed a session's logging
    from palpate.io.rig import _virtual_channel

    channels = [_virtual_channel() for _ in range(2000)]
    assert len(set(channels)) == len(channels)
    assert all(can.util.channel2int(channel) is None for channel in channels)
