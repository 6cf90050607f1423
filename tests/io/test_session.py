import json
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from palpate.cli import main
from palpate.io import datasets
from palpate.io.live import run_live
from palpate.io.rig import simulated_rig
from palpate.io.session import Session, read_session, replay
from palpate.world.objects import Circle
from palpate.world.platform import SimulatedPlatform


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
