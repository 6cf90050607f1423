import json
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from palpate.adaptation import strategy_named
from palpate.cli import main
from palpate.exploration import follow_contour
from palpate.exploration.contour import start_position
from palpate.exploration.objects import Circle
from palpate.io import datasets
from palpate.io.live import LivePerception, Session, read_session, replay, run_live
from palpate.io.platform import SimulatedPlatform
from palpate.io.protocols import Workspace
from palpate.io.rig import simulated_rig

TAP_KEY = jax.random.PRNGKey(7)


class PosePlatform:
    """Taps that depend on the pose alone (a recorded tap per class), as the scan's observer."""

    workspace = Workspace()

    def __init__(self, environment, contour, start):
        self.environment, self.contour, self.xy = environment, contour, tuple(start)

    def move_to(self, x_mm, y_mm):
        self.xy = (float(x_mm), float(y_mm))

    def position(self):
        return self.xy

    def tap(self):
        pose = self.contour.edge_pose(*jnp.asarray(self.xy, jnp.float32))
        return np.asarray(self.environment.tap(TAP_KEY, pose.angle_deg, pose.offset_mm))


@pytest.mark.parametrize("name", ["active", "weighted_posterior"])
def test_the_live_loop_takes_the_decisions_of_the_simulated_experiment(fitted, name):
    likelihood, params, environment = fitted
    contour, strategy, key = Circle(), strategy_named(name, "bayes"), jax.random.PRNGKey(5)
    perception = LivePerception(likelihood, params, strategy, threshold=0.9, max_taps=6)

    def observe(_, angle_deg, offset_mm):
        return likelihood.log_likelihood(params, environment.tap(TAP_KEY, angle_deg, offset_mm))

    record = follow_contour(
        key, np.float32(0.9), observe=observe, strategy=strategy, contour=contour,
        classes=environment.classes, n_decisions=8, max_taps=6, step_mm=perception.step_mm,
        u_fix=perception.u_fix,
    )  # fmt: skip
    k_start, _ = jax.random.split(key)  # follow_contour's start
    start = np.asarray(start_position(k_start, contour), float)
    decisions = run_live(PosePlatform(environment, contour, start), perception, n_decisions=8)
    np.testing.assert_array_equal([d.angle_deg for d in decisions], record.angle_class * 5.0)
    np.testing.assert_array_equal([d.taps for d in decisions], record.taps)
    np.testing.assert_allclose([d.x_mm for d in decisions], record.x_mm, atol=1e-4)
    np.testing.assert_allclose([d.y_mm for d in decisions], record.y_mm, atol=1e-4)
    assert any(d.taps > 1 for d in decisions)  # repositioning was exercised


@pytest.fixture(scope="module")
def perception(fitted):
    likelihood, params, _ = fitted
    live = LivePerception(likelihood, params, strategy_named("weighted_prior", "bayes"),
                          threshold=0.5)  # fmt: skip
    live.warm_up()
    return live


def test_the_live_loop_follows_the_circle_over_a_faulty_virtual_bus(perception, tmp_path):
    circle = Circle()
    session = Session(tmp_path / "session", {"likelihood": "gaussian-full"})
    with simulated_rig(jax.random.PRNGKey(2), start_mm=circle.point(0.0, 0.0), stimulus=circle,
                       fault_rate=0.03, listeners=[session.frames]) as rig:  # fmt: skip
        decisions = run_live(rig, perception, n_decisions=12, session=session)
        spoilt, dropped = rig.tapper.spoilt, rig.sensor.dropped
    session.close()
    # a quarter of the circle (12 of 72 angle classes), edge after edge
    true = [float(circle.edge_pose(d.x_mm, d.y_mm).angle_deg) for d in decisions]
    errors = np.abs((np.array([d.angle_deg for d in decisions]) - true + 180) % 360 - 180)
    assert errors.max() <= 10.0 and np.mean(errors) < 5.0
    assert true[-1] > 45.0  # it went round, counter-clockwise
    assert spoilt > 20 and sum(dropped.values()) >= spoilt  # each spoilt frame costs one or two
    assert dropped["bad_header"] > 0 and dropped["bad_dlc"] > 0 and dropped["orphan_tail"] > 0
    assert all(d.latency_ms < 1000 for d in decisions)

    recording = read_session(tmp_path / "session")
    assert recording.status == "completed"
    assert all(recording.dropped[k] >= n for k, n in dropped.items())  # the log holds them all
    assert len(recording.taps) == sum(d.taps for d in decisions)
    replayed, left = replay(recording, perception)
    assert left == 0 and [d.angle_deg for d in replayed] == [d.angle_deg for d in decisions]
    assert [r["angle_deg"] for r in recording.decisions] == [d.angle_deg for d in decisions]
    taps = datasets.load(tmp_path / "session" / "taps.nc")
    np.testing.assert_array_equal(taps["taps"].values, recording.taps)
    np.testing.assert_allclose(taps["x_mm"].values[0], circle.point(0.0, 0.0)[0])


def test_a_session_can_log_its_frames_as_blf(perception, tmp_path):
    circle = Circle()
    session = Session(tmp_path, {}, frames_name="frames.blf")
    with simulated_rig(jax.random.PRNGKey(4), start_mm=circle.point(90.0, 0.0), stimulus=circle,
                       listeners=[session.frames]) as rig:  # fmt: skip
        decisions = run_live(rig, perception, n_decisions=2, session=session)
    session.close()
    recording = read_session(tmp_path)
    assert len(recording.taps) == sum(d.taps for d in decisions)
    assert sum(recording.dropped.values()) == 0


def test_a_session_without_a_can_fingertip_replays_from_its_taps(perception, tmp_path):
    circle = Circle()
    platform = SimulatedPlatform(jax.random.PRNGKey(6), start_mm=circle.point(180.0, 0.0))
    session = Session(tmp_path, {})
    decisions = run_live(platform, perception, n_decisions=3, session=session)
    session.close()
    recording = read_session(tmp_path)
    replayed, left = replay(recording, perception)
    assert left == 0 and [d.angle_deg for d in replayed] == [d.angle_deg for d in decisions]
    assert np.isnan(decisions[0].latency_ms)  # no frames to time it from


def test_a_session_refuses_to_overwrite_another(tmp_path):
    Session(tmp_path, {}).close()
    with pytest.raises(FileExistsError, match="already holds a session"):
        Session(tmp_path, {})


@pytest.mark.parametrize("kill", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_live_session_can_be_replayed_and_loaded(tmp_path, default_pair, kill):
    directory = tmp_path / "killed"
    command = [sys.executable, "-m", "palpate.cli", "live", "--simulate", "--decisions", "1000",
               "--session", str(directory), "--likelihood", "histogram"]  # fmt: skip
    live = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=os.environ.copy())  # fmt: skip
    events = directory / "session.jsonl"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and live.poll() is None:
            if events.exists() and events.read_text().count('"event": "tap"') >= 5:
                break
            time.sleep(0.05)
        else:
            pytest.fail(f"the session never got 5 taps: {live.communicate()[0].decode()[-2000:]}")
    finally:
        live.send_signal(kill)
        try:
            live.wait(timeout=60)
        except subprocess.TimeoutExpired:  # a lost SIGTERM must fail the test, not hang it
            live.kill()
            pytest.fail(f"palpate live outlived {kill!r} by 60 s: "
                        f"{live.communicate()[0].decode()[-2000:]}")  # fmt: skip
    recording = read_session(directory)
    assert len(recording.taps) >= 5
    if kill == signal.SIGKILL:  # no time to say how it ended
        assert recording.status is None
    else:  # stopped as by Ctrl-C, and said so
        assert live.returncode == 130 and recording.status == "KeyboardInterrupt: signal SIGTERM"
    stored = datasets.load(directory / "taps.nc")  # never half-written
    assert stored.sizes["tap"] - len(recording.taps) in (0, 1)  # a tap is saved, then logged
    assert stored["taps"].dtype == np.uint8 and stored.sizes["sample"] == 100
    assert main(["replay", str(directory)]) == 0
    start = json.loads(events.read_text().splitlines()[0])
    assert start["likelihood"] == "histogram" and start["simulate"] is True


def test_replay_says_what_is_not_a_session(tmp_path, capsys):
    assert main(["replay", str(tmp_path)]) == 2
    assert "no session.jsonl" in capsys.readouterr().err
