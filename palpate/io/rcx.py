"""The x-y axes: a Yamaha RCX controller on a serial line.

Commands are ASCII lines ``@<command>`` ended by CR LF, at most 80 characters; the controller
answers ``OK`` or ``NG`` (a position query first answers a line of coordinates; the format of
that line, ``x y z r a b`` in mm, is an assumption to check on the real controller). The port is
opened with pyserial's ``serial_for_url``, so ``rcxsim://`` (`palpate.io.protocol_rcxsim`)
plugs in an emulated controller. Any error stops the axes: servos off, then the error is raised.
"""

from __future__ import annotations

import serial

from palpate.world.protocols import Workspace, WorkspaceError

__all__ = ["RcxAxes", "RcxError"]

MAX_LINE = 80
if "palpate.io" not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append("palpate.io")  # for rcxsim://


class RcxError(RuntimeError):
    """The controller refused a command or stopped answering; the axes were stopped."""


class RcxAxes:
    """The RCX's x-y axes, within ``workspace`` and at ``speed`` (1 to ``max_speed`` %)."""

    def __init__(self, url: str, workspace: Workspace = Workspace(), speed: int = 20,
                 max_speed: int = 50, timeout_s: float = 2.0):  # fmt: skip
        if not 1 <= max_speed <= 100 or not 1 <= speed <= max_speed:
            raise ValueError(f"speed must be in [1, max_speed={max_speed}] %, got {speed}")
        self.workspace, self.speed, self.stopped = workspace, int(speed), False
        self.port = serial.serial_for_url(
            url, baudrate=9600, bytesize=serial.EIGHTBITS, parity=serial.PARITY_ODD,
            stopbits=serial.STOPBITS_ONE, timeout=timeout_s,
        )  # fmt: skip
        self.command("@SERVO ON")
        self._xy = self.query_position()

    def command(self, text: str) -> list[str]:
        """Send one command; return the lines answered before ``OK``. Stop and raise `RcxError`
        on ``NG``, silence or a line the controller would not take."""
        if self.stopped:
            raise RcxError("the axes are stopped; make a new RcxAxes after checking the rig")
        line = f"{text}\r\n"
        if not text.startswith("@") or len(line) > MAX_LINE:
            self.emergency_stop()
            raise RcxError(f"not an RCX command line (@..., at most {MAX_LINE} chars): {text!r}")
        self.port.write(line.encode("ascii"))
        answered = []
        while True:
            reply = self.port.readline().decode("ascii", "replace").strip()
            if reply == "OK":
                return answered
            if reply == "NG" or not reply:
                self.emergency_stop()
                why = "answered NG" if reply else "did not answer"
                raise RcxError(f"the RCX controller {why} to {text!r}; the axes are stopped")
            answered.append(reply)

    def query_position(self) -> tuple[float, float]:
        lines = self.command("@?WHRXY")
        try:
            x, y = (float(v) for v in lines[-1].split()[:2])
        except (IndexError, ValueError):
            self.emergency_stop()
            raise RcxError(f"cannot read a position from {lines!r}") from None
        return x, y

    def move_to(self, x_mm: float, y_mm: float) -> None:
        """Move to ``(x, y)``; a target outside the workspace stops the axes (`WorkspaceError`)."""
        try:
            self.workspace.check(x_mm, y_mm)
        except WorkspaceError:
            self.emergency_stop()
            raise
        self.command(f"@MOVE P, {x_mm:.2f} {y_mm:.2f} 0 0 0 0, S={self.speed}")
        self._xy = (float(x_mm), float(y_mm))

    def position(self) -> tuple[float, float]:
        """The last position the controller confirmed."""
        return self._xy

    def emergency_stop(self) -> None:
        """Servos off, whatever the state of the line; later commands are refused."""
        self.stopped = True
        try:
            self.port.write(b"@SERVO OFF\r\n")
            self.port.readline()
        except (serial.SerialException, OSError):
            pass

    def close(self) -> None:
        if not self.stopped:
            self.command("@SERVO OFF")
        self.port.close()
