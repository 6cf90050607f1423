import numpy as np

from palpate.io.live import LiveDecision
from palpate.io.picture import SessionPicture, draw_session
from palpate.models import ClassSpace
from palpate.world import Circle

CIRCLE = Circle()


def decisions(offsets_mm):
    """Decisions at polar angles 0, 10, 20, ... deg, ``offsets_mm`` past the circle's edge."""
    made = []
    for index, offset in enumerate(offsets_mm):
        x, y = CIRCLE.point(10.0 * index, offset)
        made.append(LiveDecision(index, 10.0 * index, 9.0, 3, True, x, y, np.nan, np.nan, 5.0))
    return made


def test_the_picture_marks_decisions_off_the_band_lost():
    belief = np.full(72, 1 / 72)
    figure = draw_session(decisions([0.0, -8.0, 12.0, -9.5, 2.0]), CIRCLE, belief)
    path_ax, belief_ax = figure.axes
    # off the band: more than 9 mm over the object, or past the band's 9 mm over air
    assert path_ax.get_title() == "5 decisions, 2 lost, 15 taps"
    lost = [line for line in path_ax.get_lines() if line.get_label() == "lost (off the band)"]
    np.testing.assert_allclose(lost[0].get_xdata(), [CIRCLE.point(20.0, 12.0)[0],
                                                     CIRCLE.point(30.0, -9.5)[0]])  # fmt: skip
    assert "decision 4: 40 deg" in belief_ax.get_title()
    assert len(belief_ax.patches) == ClassSpace().n_angles


def test_a_session_picture_is_drawn_off_the_loop_and_its_failure_kept(tmp_path):
    path = tmp_path / "path.png"
    with SessionPicture(path, CIRCLE) as picture:
        for decision in decisions([0.0, 1.0, 2.0]):
            picture.add(decision, np.eye(72)[2])
    assert picture.error is None and path.read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*part"))
    with SessionPicture(tmp_path / "no" / "path.png", CIRCLE) as failing:
        failing.add(decisions([0.0])[0], np.eye(72)[0])
    assert "No such file or directory" in failing.error
