"""``rcxsim://``: an emulated Yamaha RCX controller behind pyserial's URL interface.

``serial.serial_for_url("rcxsim://?ng=3")`` gives a port whose controller answers ``OK`` to
valid commands, tracks its position, answers ``NG`` to moves outside its travel (0-650 x
0-300 mm), to moves with the servos off, to anything it does not know, and to the ``ng``-th
command (1-based) whatever it is. ``log`` holds every line received.
"""

from __future__ import annotations

import re
import urllib.parse

from serial.serialutil import SerialBase, SerialException

__all__ = ["RcxEmulator", "Serial"]

MOVE = re.compile(r"@MOVE P, (-?[\d.]+) (-?[\d.]+) 0 0 0 0, S=(\d+)$")


class RcxEmulator:
    def __init__(self, ng_at: int | None = None, travel=(650.0, 300.0)):
        self.ng_at, self.travel = ng_at, travel
        self.servo, self.xy, self.log = False, (0.0, 0.0), []

    def answer(self, line: str) -> list[str]:
        self.log.append(line)
        if len(self.log) == self.ng_at or not line.endswith("\r\n") or len(line) > 80:
            return ["NG"]
        command = line[:-2]
        if command in ("@SERVO ON", "@SERVO OFF"):
            self.servo = command.endswith("ON")
            return ["OK"]
        if command == "@?WHRXY":
            return [f"{self.xy[0]:.2f} {self.xy[1]:.2f} 0.00 0.00 0.00 0.00", "OK"]
        move = MOVE.match(command)
        if move and self.servo:
            x, y, speed = float(move[1]), float(move[2]), int(move[3])
            if 0 <= x <= self.travel[0] and 0 <= y <= self.travel[1] and 1 <= speed <= 100:
                self.xy = (x, y)
                return ["OK"]
        return ["NG"]


class Serial(SerialBase):
    """pyserial's handler class for ``rcxsim://``."""

    def open(self):
        if self._port is None:
            raise SerialException("port must be configured before it can be used")
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(self._port).query)
        ng = query.get("ng")
        self.emulator = RcxEmulator(int(ng[0]) if ng else None)
        self._pending, self._replies = b"", b""
        self.is_open = True

    def close(self):
        self.is_open = False

    def _reconfigure_port(self):
        pass

    @property
    def in_waiting(self):
        return len(self._replies)

    def write(self, data):
        if not self.is_open:
            raise SerialException("port not open")
        self._pending += bytes(data)
        while b"\r\n" in self._pending:
            line, self._pending = self._pending.split(b"\r\n", 1)
            for reply in self.emulator.answer(line.decode("ascii") + "\r\n"):
                self._replies += reply.encode("ascii") + b"\r\n"
        return len(data)

    def read(self, size=1):
        if not self.is_open:
            raise SerialException("port not open")
        out, self._replies = self._replies[:size], self._replies[size:]
        return out

    def reset_input_buffer(self):
        self._replies = b""

    def reset_output_buffer(self):
        self._pending = b""
