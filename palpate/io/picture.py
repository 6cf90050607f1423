"""A picture of a live session so far (``path.png``), redrawn after each decision by a process of
its own, so the live loop never waits for matplotlib."""

from __future__ import annotations

import contextlib
import multiprocessing
from functools import partial
from pathlib import Path

import jax
import numpy as np
from matplotlib.figure import Figure

from palpate.io.files import write_atomic
from palpate.models.classes import ClassSpace
from palpate.world.objects import outline

__all__ = ["SessionPicture", "draw_session"]


def draw_session(decisions, contour, angle_belief, classes: ClassSpace = ClassSpace()) -> Figure:
    """The object ``contour``, the path of ``decisions`` (`palpate.io.live.LiveDecision`; those
    off the band of ``contour``, `ClassSpace.off_band`, marked lost) and the last decision's
    ``angle_belief`` ``[n_angles]`` as a polar plot. A `Figure` of its own (no pyplot), so it
    can be drawn off the main thread."""
    fig = Figure(figsize=(9.0, 4.4), layout="constrained")
    path_ax = fig.add_subplot(1, 2, 1)
    edge = outline(contour)
    path_ax.fill(edge[:, 0], edge[:, 1], color="0.85", label="object")
    xy = np.array([[d.x_mm, d.y_mm] for d in decisions], np.float32).reshape(-1, 2)
    offsets = np.asarray(jax.vmap(contour.edge_pose)(xy[:, 0], xy[:, 1]).offset_mm)
    lost = classes.off_band(offsets)
    path_ax.plot(xy[:, 0], xy[:, 1], ".-", ms=3, lw=0.8, label="decisions")
    if lost.any():
        path_ax.plot(xy[lost, 0], xy[lost, 1], "x", color="C3", ms=5, label="lost (off the band)")
    path_ax.set_aspect("equal")
    path_ax.set_xlabel("x (mm)")
    path_ax.set_ylabel("y (mm)")
    path_ax.legend(fontsize=7, loc="upper right")
    path_ax.set_title(f"{len(decisions)} decisions, {int(lost.sum())} lost, "
                      f"{sum(d.taps for d in decisions)} taps", fontsize=9)  # fmt: skip
    belief_ax = fig.add_subplot(1, 2, 2, projection="polar")
    angles = np.radians(np.arange(classes.n_angles) * classes.angle_step_deg)
    belief = np.asarray(angle_belief, float)
    belief_ax.bar(angles, belief, width=np.radians(classes.angle_step_deg), color="C0")
    if decisions:
        last = decisions[-1]
        belief_ax.plot([np.radians(last.angle_deg)] * 2, [0, belief.max()], color="C3", lw=1)
        belief_ax.set_title(f"angle belief of decision {last.index}: {last.angle_deg:g} deg, "
                            f"{last.taps} taps", fontsize=9)  # fmt: skip
    belief_ax.set_yticklabels([])
    return fig


class SessionPicture:
    """Keeps ``path`` a `draw_session` picture of the decisions `add` is given, written
    atomically, by a process of its own: `add` only sends the decision, so the live loop never
    waits for matplotlib or its hold on the interpreter. Decisions that come while it draws are
    drawn together next. `close` (also on leaving a ``with``) waits for the last drawing. A
    drawing that fails stops the drawing, not the session: ``error`` says why."""

    def __init__(self, path, contour, classes: ClassSpace = ClassSpace()):
        self.path, self.error = Path(path), None
        context = multiprocessing.get_context("spawn")  # no fork of a process running JAX
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_draw_loop, name="session-picture", daemon=True,
                                        args=(child, self.path, contour, classes))  # fmt: skip
        self._process.start()
        child.close()

    def add(self, decision, angle_belief) -> None:
        try:
            self._conn.send((decision, np.asarray(angle_belief)))
        except (BrokenPipeError, ConnectionError, OSError):  # it stopped: close says why
            pass

    def close(self, timeout_s: float = 60.0) -> None:
        """Wait up to ``timeout_s`` for the last drawing, then stop the process."""
        if self._process.is_alive():
            with contextlib.suppress(BrokenPipeError, ConnectionError, OSError):
                self._conn.send(None)
        try:
            answered = self._conn.poll(timeout_s)
            self.error = self._conn.recv() if answered else f"no drawing in {timeout_s:g} s"
        except EOFError:
            self.error = f"the drawing process ended (exit code {self._process.exitcode})"
        self._process.join(1)
        if self._process.is_alive():
            self._process.kill()
        self._conn.close()

    def __enter__(self) -> SessionPicture:
        return self

    def __exit__(self, kind, *exc) -> None:
        self.close(60.0 if kind is None else 5.0)  # an interrupted session waits little


def _draw_loop(conn, path: Path, contour, classes: ClassSpace) -> None:
    """The drawing process: draw after each batch of decisions until told to stop (None), then
    answer with the error that stopped it, or None."""
    decisions, belief, error, closing, drawn = [], None, None, False, 0
    while not closing:
        try:
            items = [conn.recv()]
            while conn.poll():  # everything sent meanwhile: draw once for all of it
                items.append(conn.recv())
        except EOFError:  # the session's process is gone (killed): nothing more will come
            return
        for item in items:
            if item is None:
                closing = True
            else:
                decisions.append(item[0])
                belief = item[1]
        if error is None and len(decisions) > drawn:
            try:
                figure = draw_session(decisions, contour, belief, classes)
                write_atomic(path, partial(figure.savefig, dpi=90, format="png"))
                drawn = len(decisions)
            except Exception as failure:  # a picture must never stop the rig
                error = f"{type(failure).__name__}: {failure}"
    conn.send(error)
