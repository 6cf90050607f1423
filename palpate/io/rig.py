"""The rig as one `Platform`: x-y axes, a z tapper and a fingertip, stopped together on any error.

`RigPlatform` composes any axes (`palpate.io.rcx.RcxAxes` on the real rig, a
`SimulatedPlatform` in simulation), any `Tapper` (`NxtTapper`, or `PublishingTapper`, which
publishes a simulated fingertip's frames on a CAN bus) and a sensor that is told when a tap
starts (`palpate.io.can_fingertip.CanFingertip`). It refuses a move longer than
``max_move_mm`` (contour following never needs one; a bug or a wrong estimate might), and any
error while moving or tapping stops the axes and the tapper before it is raised.
"""

from __future__ import annotations

import contextlib
import math
import time
import uuid
from typing import Protocol

import can
import jax
import numpy as np

from palpate.io.can import SkinId, encode_samples
from palpate.io.can_fingertip import CanFingertip
from palpate.io.rcx import RcxAxes
from palpate.models.data import N_SAMPLES
from palpate.world.fingertip import FingertipParams, SimulatedFingertip, draw_session
from palpate.world.platform import SimulatedPlatform
from palpate.world.protocols import Workspace, WorkspaceError

__all__ = [
    "NxtTapper",
    "PublishingTapper",
    "RigPlatform",
    "Tapper",
    "real_rig",
    "simulated_rig",
]


class Tapper(Protocol):
    """The z axis: one tap is down onto the object and back up."""

    def tap(self) -> None: ...

    def stop(self) -> None:
        """Cut the motor's power, whatever its state (must not raise)."""
        ...


class NxtTapper:
    """A Lego Mindstorms NXT motor as the tapper (nxt-python: ``pip install 'palpate[nxt]'``).

    Args:
        motor: anything with nxt-python's ``turn(power, degrees)`` and ``idle()``; None finds the
            first brick (``nxt.locator.find``) and takes its motor at ``port``.
        port: "A", "B" or "C".
        power: motor power (1-100) of both strokes.
        degrees: rotation of the down stroke (the up stroke turns it back).
    """

    def __init__(self, motor=None, *, port: str = "A", power: int = 30, degrees: float = 60.0):
        if not 1 <= power <= 100:
            raise ValueError(f"power must be in [1, 100], got {power}")
        self.brick = None
        if motor is None:
            try:
                import nxt.locator
                import nxt.motor
            except ImportError as error:
                raise ImportError(
                    "the NXT tapper needs nxt-python: pip install 'palpate[nxt]'"
                ) from error
            self.brick = nxt.locator.find()
            motor = self.brick.get_motor(nxt.motor.Port[port])
        self.motor, self.power, self.degrees = motor, power, degrees

    def tap(self) -> None:
        self.motor.turn(self.power, self.degrees)
        self.motor.turn(-self.power, self.degrees)

    def stop(self) -> None:
        try:
            self.motor.idle()
        except Exception:  # stopping must not raise over the error that caused it
            pass

    def close(self) -> None:
        self.stop()
        if self.brick is not None:
            self.brick.close()


MAX_FAULT_RATE = 0.5  # past it most frames are spoilt: a test of nothing


class PublishingTapper:
    """A simulated tap whose frames go out on a CAN bus, as the fingertip would send them,
    stamped by the fingertip's clock (a virtual bus keeps them with ``preserve_timestamps``).

    Args:
        bus: any python-can bus (``virtual`` to run the rig on one machine).
        source: ``() -> [100, 12]`` uint8, the tap at the current pose (`SimulatedPlatform.tap`).
        skin: the ids of the frames.
        fault_rate: the fraction of frames spoilt on purpose, half dropped and half garbled
            (a first byte that is no header, or a cut DLC), to exercise the decoder's bookkeeping.
        seed: the seed of the faults.
        rest_after: samples at rest sent after the tap: the real fingertip never stops sending,
            so a tap's window still fills when some of its samples were lost. None: 20, and
            enough more to make up the samples ``fault_rate`` spoils (each spoilt frame loses
            its sample) with six standard deviations to spare.
        delivered: ``(n_frames) -> None``, called after each tap with the frames sent so far;
            it blocks until the receiver has them all (`CanFingertip.wait_received`), so the
            next tap's window cannot open on this tap's last frames still in flight.
        encoding: keyword arguments of `palpate.io.can.encode_samples`.
    """

    def __init__(self, bus, source, skin: SkinId = SkinId(), *, fault_rate: float = 0.0,
                 seed: int = 0, rest_after: int | None = None, delivered=None,
                 **encoding):  # fmt: skip
        if not 0.0 <= fault_rate <= MAX_FAULT_RATE:
            raise ValueError(f"fault_rate must be in [0, {MAX_FAULT_RATE}], got {fault_rate}")
        if rest_after is None:  # a sample survives when both its frames do
            kept = (1.0 - fault_rate) ** 2
            spread = math.sqrt(N_SAMPLES * (1.0 - kept)) / kept
            rest_after = 20 + math.ceil(N_SAMPLES * (1.0 / kept - 1.0) + 6.0 * spread)
        self.bus, self.source, self.skin, self.encoding = bus, source, skin, encoding
        self.fault_rate, self.rest_after, self.delivered = fault_rate, rest_after, delivered
        self.rng, self.spoilt, self.n_sent = np.random.default_rng(seed), 0, 0
        self._clock_s = 0.0  # the fingertip's clock: its last frame's timestamp

    def tap(self) -> None:
        tap = self.source()
        samples = np.concatenate([tap, np.repeat(tap[-1:], self.rest_after, axis=0)])
        start = max(time.time(), self._clock_s)  # never before the last tap's frames
        frames = encode_samples(samples, self.skin, start_s=start, **self.encoding)
        self._clock_s = frames[-1].timestamp
        for frame in frames:
            draw = self.rng.random()
            if draw < self.fault_rate:
                self.spoilt += 1
                if draw < self.fault_rate / 2:
                    continue
                data = bytearray(frame.data)
                if self.rng.random() < 0.5:  # no header: the bus's CRC rules out subtler faults
                    data[0] = int(self.rng.integers(0x40))
                else:
                    data = data[: int(self.rng.integers(len(data)))]
                frame.data, frame.dlc = data, len(data)
            self.bus.send(frame)
            self.n_sent += 1
        if self.delivered is not None:
            self.delivered(self.n_sent)

    def stop(self) -> None:
        pass


class RigPlatform:
    """A `Platform` from ``axes`` (``workspace``, ``move_to``, ``position``, optionally
    ``emergency_stop``), a `Tapper` and a sensor with ``arm()`` and ``tap()``.

    ``max_move_mm`` bounds the length of any one move (None: no bound). After an emergency stop
    every command is refused.
    """

    def __init__(self, axes, tapper: Tapper, sensor, *, max_move_mm: float | None = 25.0):
        self.axes, self.tapper, self.sensor, self.max_move_mm = axes, tapper, sensor, max_move_mm
        self.stopped = False

    @property
    def workspace(self):
        return self.axes.workspace

    def _guarded(self, action, *args):
        if self.stopped:
            raise RuntimeError("the rig is stopped; check it and build a new RigPlatform")
        try:
            return action(*args)
        except BaseException:  # KeyboardInterrupt included: the rig stops whatever the cause
            self.emergency_stop()
            raise

    def move_to(self, x_mm: float, y_mm: float) -> None:
        self._guarded(self._move, x_mm, y_mm)

    def _move(self, x_mm, y_mm):
        self.workspace.check(x_mm, y_mm)
        length = math.dist(self.axes.position(), (float(x_mm), float(y_mm)))
        if self.max_move_mm is not None and not math.isfinite(length):
            raise WorkspaceError(
                f"the axes' position {self.axes.position()} is not known, so no move is bounded "
                f"by max_move_mm={self.max_move_mm:g}"
            )
        if self.max_move_mm is not None and length > self.max_move_mm:
            raise WorkspaceError(
                f"a move of {length:.1f} mm to ({x_mm:.2f}, {y_mm:.2f}) is longer than "
                f"max_move_mm={self.max_move_mm:g}"
            )
        self.axes.move_to(x_mm, y_mm)

    def position(self) -> tuple[float, float]:
        return self.axes.position()

    def tap(self) -> np.ndarray:
        return self._guarded(self._tap)

    def _tap(self):
        self.sensor.arm()
        self.tapper.tap()
        return self.sensor.tap()

    def emergency_stop(self) -> None:
        """Stop the tapper and the axes; never raises."""
        self.stopped = True
        self.tapper.stop()
        stop_axes = getattr(self.axes, "emergency_stop", None)
        if stop_axes is not None:
            try:
                stop_axes()
            except Exception:  # an axes driver's own failure must not mask the first error
                pass

    def __repr__(self) -> str:
        return f"RigPlatform(axes={self.axes!r}, tapper={self.tapper!r}, sensor={self.sensor!r})"


def _virtual_channel() -> str:
    """A virtual bus's channel name of its own. It ends in a letter: python-can's log writers
    read trailing digits as the channel's number (`can.util.channel2int`), and a hex id ending
    in five of them overflowed the BLF writer's 16 bits and killed the bus's notifier."""
    return f"palpate-{uuid.uuid4().hex}-sim"


@contextlib.contextmanager
def simulated_rig(key, *, start_mm, stimulus=None, fault_rate: float = 0.0, seed: int = 0,
                  skin: SkinId = SkinId(), listeners=(), timeout_s: float = 1.0,
                  first_tap: int = 0):  # fmt: skip
    """The whole rig on one machine, as a context manager yielding a `RigPlatform`: a
    `SimulatedPlatform` (``key``, ``stimulus``, ``start_mm``, ``first_tap``) moves, its
    fingertip in a session of its own (drawn from ``key``: a live session is another mounting
    than the training collection's), its taps go out as CAN frames on a virtual bus of their
    own (``fault_rate`` and ``seed``: `PublishingTapper`), and a `CanFingertip` (``skin``,
    ``listeners``, ``timeout_s``) reads them back."""
    channel = _virtual_channel()
    # the frames keep the fingertip's timestamps, which the decoder's gap rule reads, not the
    # moment the simulator's thread got to send them
    buses = [can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
             for _ in range(2)]  # fmt: skip
    try:
        params = FingertipParams()
        fingertip = SimulatedFingertip(params, draw_session(params, jax.random.fold_in(key, 1)))
        world = SimulatedPlatform(key, fingertip, stimulus=stimulus, start_mm=start_mm,
                                  first_tap=first_tap)  # fmt: skip
        sensor = CanFingertip(buses[1], skin, listeners=listeners, timeout_s=timeout_s)
        try:
            tapper = PublishingTapper(buses[0], world.tap, skin, fault_rate=fault_rate, seed=seed,
                                      delivered=sensor.wait_received)  # fmt: skip
            yield RigPlatform(world, tapper, sensor)
        finally:
            sensor.close()
    finally:
        for bus in buses:
            bus.shutdown()


@contextlib.contextmanager
def real_rig(rcx_url: str, interface: str, channel: str, *, skin: SkinId = SkinId(),
             nxt_port: str = "A", speed: int = 20, workspace: Workspace = Workspace(),
             listeners=(), **bus_options):  # fmt: skip
    """The real rig, as a context manager yielding a `RigPlatform`: `RcxAxes` on ``rcx_url``
    (``workspace``, ``speed``), an `NxtTapper` on ``nxt_port`` and a `CanFingertip` (``skin``,
    ``listeners``) on the python-can bus ``interface``/``channel`` (``bus_options``: bitrate,
    ...). On exit the fingertip stops listening, the tapper idles and the servos go off."""
    axes = RcxAxes(rcx_url, workspace, speed=speed)
    try:
        tapper = NxtTapper(port=nxt_port)
        try:
            with can.Bus(interface=interface, channel=channel, **bus_options) as bus:
                sensor = CanFingertip(bus, skin, listeners=listeners)
                try:
                    yield RigPlatform(axes, tapper, sensor)
                finally:
                    sensor.close()
        finally:
            tapper.close()
    finally:
        axes.close()
