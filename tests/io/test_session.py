import json
import os
import shutil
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


def _damaged(directory, damage):
    """A copy of a recorded session, damaged."""
    copy = directory.parent / f"{directory.name}-{damage}"
    shutil.copytree(directory, copy)
    lines = (copy / "session.jsonl").read_text().splitlines()
    if damage == "no frames log":
        (copy / "frames.asc").unlink()
    elif damage == "frames log cut short":
        text = (copy / "frames.asc").read_text()
        (copy / "frames.asc").write_text(text[: len(text) // 2])
    elif damage == "a line cut short":  # the second tap's line
        cut = [i for i, line in enumerate(lines) if '"event": "tap"' in line][1]
        lines[cut] = lines[cut][:10]
    elif damage == "a frames log outside":
        lines[0] = json.dumps({**json.loads(lines[0]), "frames": "../outside.asc"})
        (directory.parent / "outside.asc").write_text("not to be read")
    if damage in ("a line cut short", "a frames log outside"):
        (copy / "session.jsonl").write_text("\n".join(lines) + "\n")
    return copy


@pytest.fixture(scope="module")
def recorded(perception, tmp_path_factory):
    directory = tmp_path_factory.mktemp("recorded") / "session"
    circle = Circle()
    session = Session(directory, {})
    with simulated_rig(jax.random.PRNGKey(4), start_mm=circle.point(90.0, 0.0), stimulus=circle,
                       listeners=[session.frames]) as rig:  # fmt: skip
        run_live(rig, perception, n_decisions=3, session=session)
    session.close()
    return directory, read_session(directory)


@pytest.mark.parametrize(
    "damage, says",
    [("no frames log", "no frames log frames.asc; taps are read from taps.nc"),
     ("frames log cut short", "read from taps.nc"),
     ("a line cut short", "of session.jsonl is not JSON; skipped"),
     ("a frames log outside", "'../outside.asc' is not a file of the session directory")],
)  # fmt: skip
def test_replay_reads_what_is_there_and_says_what_is_not(perception, recorded, damage, says):
    directory, whole = recorded
    recording = read_session(_damaged(directory, damage))
    assert any(says in problem for problem in recording.problems), recording.problems
    assert whole.problems == [] and recording.status == "completed"
    if damage == "a line cut short":  # what that line said, and only that, is lost
        lines = (directory / "session.jsonl").read_text().splitlines()
        lost = [json.loads(line) for line in lines if '"event": "tap"' in line][1]
        assert f"line {lines.index(json.dumps(lost)) + 1} of" in recording.problems[0]
        np.testing.assert_array_equal(recording.taps, np.delete(whole.taps, lost["index"], 0))
        assert recording.decisions == whole.decisions
        return
    np.testing.assert_array_equal(recording.taps, whole.taps)
    assert recording.decisions == whole.decisions
    replayed, _ = replay(recording, perception)
    assert [d.angle_deg for d in replayed] == [d["angle_deg"] for d in whole.decisions]


def test_a_session_of_no_taps_has_nothing_to_replay(perception, tmp_path):
    Session(tmp_path, {}).close()
    with pytest.raises(ValueError, match="the session recorded no taps: there is nothing to"):
        replay(read_session(tmp_path), perception)


def test_a_session_refuses_to_overwrite_another(tmp_path):
    Session(tmp_path, {}).close()
    with pytest.raises(FileExistsError, match="already holds a session"):
        Session(tmp_path, {})


@pytest.mark.parametrize("name", ["frames.asc", "taps.nc"])
@pytest.mark.parametrize("link", [False, True], ids=["file", "symlink"])
def test_a_session_never_writes_over_files_not_its_own(tmp_path, name, link):
    directory, precious = tmp_path / "session", tmp_path / "precious.txt"
    directory.mkdir()
    precious.write_text("data")
    if link:
        (directory / name).symlink_to(precious)
    else:
        (directory / name).write_text("data")
    with pytest.raises(FileExistsError, match=f"already holds {name} that are not a session's"):
        Session(directory, {})
    assert precious.read_text() == "data" and not (directory / "session.jsonl").exists()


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


@pytest.mark.parametrize(
    "field, value, says",
    [("skin", "board 14", "the recorded skin 'board 14' is not"),
     ("skin", [16, 0, [3, 4]], r"board must be in \[0, 15\]"),
     ("likelihood", 5, "the recorded likelihood 5 is not"),
     ("threshold", "high", "the recorded threshold 'high' is not"),
     ("max_taps", 0, "the recorded max_taps 0 is not >= 1"),
     ("first_sample", -1, "a tap event is damaged"),
     ("angle_deg", None, "a decision event lacks its angle_deg")],
)  # fmt: skip
def test_a_damaged_session_record_gets_one_clear_error(recorded, field, value, says, capsys):
    directory, _ = recorded
    copy = directory.parent / f"bad-{field}-{value}"
    shutil.copytree(directory, copy)
    events = [json.loads(line) for line in (copy / "session.jsonl").read_text().splitlines()]
    started = field in ("skin", "likelihood", "threshold", "max_taps")  # settings of the start
    event = events[0] if started else next(e for e in events if field in e)
    event[field] = value
    (copy / "session.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    with pytest.raises(ValueError, match=says):
        read_session(copy)
    assert main(["replay", str(copy)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_lines_of_no_known_event_are_skipped_and_said(recorded):
    directory, whole = recorded
    copy = directory.parent / "mystery"
    shutil.copytree(directory, copy)
    with (copy / "session.jsonl").open("a") as file:
        file.write(json.dumps({"event": "mystery"}) + "\n" + json.dumps([1, 2]) + "\n")
    recording = read_session(copy)
    assert recording.problems == ["2 lines of session.jsonl are no event palpate records "
                                  "(tap, decision, end); skipped"]  # fmt: skip
    assert recording.decisions == whole.decisions


def test_a_session_keeps_its_own_copies_of_the_files_it_names(tmp_path):
    from palpate.io.session import kept_file
    from palpate.models.classes import ClassPrior
    from palpate.models.params import save_prior

    source = tmp_path / "mine.npz"
    save_prior(source, ClassPrior(angle_probs=np.full(72, 1 / 72)))
    directory = tmp_path / "session"
    Session(directory, {"prior": str(source), "params": None}).close()
    source.unlink()  # the session does not need the original
    config = read_session(directory).config
    assert config["prior"] == "prior.npz" and config["prior_from"] == str(source)
    assert kept_file(directory, config, "prior") == directory / "prior.npz"
    assert kept_file(directory, config, "params") is None
    (tmp_path / "elsewhere.npz").write_bytes((directory / "prior.npz").read_bytes())
    (directory / "link.npz").symlink_to(tmp_path / "elsewhere.npz")
    for name in ("../elsewhere.npz", str(tmp_path / "elsewhere.npz"), "link.npz", "gone.npz"):
        with pytest.raises(ValueError, match="is not a file of the session directory"):
            kept_file(directory, {"prior": name}, "prior")
