import time
import uuid

import can
import numpy as np
import pytest

from palpate.io.can import SkinId, encode_samples, publish
from palpate.io.can_fingertip import CanFingertip, SensorTimeout


@pytest.fixture
def buses():
    channel = uuid.uuid4().hex
    # the frames keep the fingertip's timestamps, not the moment this thread got to send them
    sender, receiver = (can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
                        for _ in range(2))  # fmt: skip
    yield sender, receiver
    sender.shutdown()
    receiver.shutdown()


def _samples(rng, n, rest=240):
    return np.clip(rest + rng.integers(-1, 2, (n, 12)), 0, 255).astype(np.uint8)


def test_a_platform_triggered_tap_is_the_first_100_samples_after_arming(buses):
    sender, receiver = buses
    rng = np.random.default_rng(0)
    fingertip = CanFingertip(receiver)
    try:
        before, tap, after = _samples(rng, 7), _samples(rng, 100, 180), _samples(rng, 5)
        start = time.time()
        publish(sender, before, start_s=start)
        fingertip.wait_received(14)
        fingertip.arm()  # the 7 samples sent before are decoded and discarded
        sent = time.perf_counter()
        publish(sender, np.concatenate([tap, after]), start_s=start + 7 * 0.02)  # streaming on
        np.testing.assert_array_equal(fingertip.tap(), tap)
        assert fingertip.first_sample == 7 and fingertip.n_decoded == 107
        assert sent < fingertip.last_frame_at < time.perf_counter()  # the 100th sample's tail
        assert sum(fingertip.dropped.values()) == 0
    finally:
        fingertip.close()


def test_an_onset_triggered_tap_starts_pretrigger_samples_before_contact(buses):
    sender, receiver = buses
    rng = np.random.default_rng(1)
    fingertip = CanFingertip(receiver, SkinId(triangle=2), trigger="onset", pretrigger=10)
    try:
        stream = _samples(rng, 160)
        stream[60:140] -= 30  # contact from sample 60 (the first 25 samples calibrate)
        publish(sender, stream, SkinId(triangle=2), start_s=time.time())
        tap = fingertip.tap()
        np.testing.assert_allclose(fingertip.baseline, stream[:25].mean(0))
        np.testing.assert_array_equal(tap, stream[50:150])
        assert fingertip.first_sample == 50
    finally:
        fingertip.close()


def test_frames_that_stop_coming_raise_a_clear_timeout(buses):
    sender, receiver = buses
    fingertip = CanFingertip(receiver, timeout_s=0.2)
    try:
        publish(sender, _samples(np.random.default_rng(2), 40), start_s=time.time())
        start = time.monotonic()
        with pytest.raises(SensorTimeout, match=r"0x3E0, 0x4E0\) for 0.2 s .* sample 41 of 100"):
            fingertip.tap()
        assert time.monotonic() - start < 1.0
        with pytest.raises(SensorTimeout, match="no frame for 0.2 s with 80 of the 81 frames"):
            fingertip.wait_received(81)
    finally:
        fingertip.close()


def test_an_onset_trigger_gives_up_on_a_tap_that_touches_nothing(buses):
    sender, receiver = buses
    fingertip = CanFingertip(receiver, trigger="onset", n_samples=20, pretrigger=2)
    try:
        publish(sender, _samples(np.random.default_rng(5), 25 + 100), start_s=time.time())
        with pytest.raises(SensorTimeout, match="no contact onset in 100 samples"):
            fingertip.tap()
    finally:
        fingertip.close()


def test_spoilt_frames_are_counted_and_the_tap_still_fills(buses):
    sender, receiver = buses
    rng = np.random.default_rng(3)
    frames = encode_samples(_samples(rng, 110), start_s=time.time())
    del frames[10]  # a head: its tail is an orphan
    frames[30].data = bytearray(b"\x00" + bytes(frames[30].data[1:]))  # no header: head lost
    frames[51].dlc = 3  # a cut tail: bad DLC, its head misses its tail
    fingertip = CanFingertip(receiver)
    try:
        for frame in frames:
            sender.send(frame)
        assert fingertip.tap().shape == (100, 12)
        dropped = fingertip.dropped
        assert (dropped["orphan_tail"], dropped["bad_header"], dropped["bad_dlc"]) == (2, 1, 1)
        assert dropped["missing_tail"] == 1
    finally:
        fingertip.close()


def test_every_frame_received_reaches_the_listeners(buses, tmp_path):
    sender, receiver = buses
    logger = can.Logger(tmp_path / "frames.asc")
    fingertip = CanFingertip(receiver, listeners=[logger])
    try:
        samples = _samples(np.random.default_rng(4), 100)
        publish(sender, samples, start_s=time.time())
        sender.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        fingertip.tap()
        fingertip.wait_received(201)
    finally:
        fingertip.close()
    assert not logger.file.closed  # the logger's owner closes it
    logger.stop()
    logged = list(can.LogReader(tmp_path / "frames.asc"))
    assert len(logged) == 201 and logged[-1].arbitration_id == 0x123


def test_bad_settings_are_refused(buses):
    with pytest.raises(ValueError, match="trigger"):
        CanFingertip(buses[1], trigger="sometimes")
    with pytest.raises(ValueError, match="pretrigger"):
        CanFingertip(buses[1], trigger="onset", pretrigger=100)
