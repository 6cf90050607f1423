import jax
import numpy as np
import pytest

from palpate.io import collect
from palpate.models import ClassSpace
from palpate.world import Circle, SimulatedPlatform, Workspace, WorkspaceError

SMALL = ClassSpace(n_angles=8, n_positions=6, position_step_mm=3.0, steps_per_position=2)


class RecordingPlatform(SimulatedPlatform):
    """Logs every command, as a real rig's session log would."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.log = []

    def move_to(self, x_mm, y_mm):
        super().move_to(x_mm, y_mm)
        self.log.append(("move", x_mm, y_mm))

    def tap(self):
        self.log.append(("tap",))
        return super().tap()


def test_collects_every_orientation_and_step_in_order():
    stimulus = Circle(200.0, 150.0, 40.0)
    platform = RecordingPlatform(jax.random.PRNGKey(0), stimulus=stimulus)
    ds = collect(platform, stimulus, SMALL, progress=False)

    assert ds["taps"].dims == ("orientation", "step", "sample", "taxel")
    assert ds["taps"].shape == (8, 12, 100, 12) and ds["taps"].dtype == np.uint8
    np.testing.assert_allclose(ds.orientation_deg, np.arange(8) * 45.0)
    np.testing.assert_allclose(ds.displacement_mm, np.arange(12) * 1.5)
    assert len(platform.log) == 2 * 8 * 12 and platform.log[1] == ("tap",)
    # the sensor walked along each radius, from the flat surface (9 mm inside) out to air
    for i, angle in enumerate(ds.orientation_deg.values):
        for j, d in enumerate(ds.displacement_mm.values):
            pose = stimulus.edge_pose(float(ds.x_mm[i, j]), float(ds.y_mm[i, j]))
            assert abs(pose.offset_mm - (d - SMALL.edge_mm)) < 1e-4  # float32 geometry
            assert abs((pose.angle_deg - angle + 180) % 360 - 180) < 1e-4
    # first step pressed on the object, last step in air
    hold = ds["taps"].isel(sample=slice(30, 70)).mean("sample")
    assert float((hold.isel(step=-1) - hold.isel(step=0)).max()) > 100


def test_collection_checks_the_whole_plan_before_moving():
    stimulus = Circle(30.0, 150.0, 40.0)  # too near the x limit for the 180 deg traversal
    platform = RecordingPlatform(jax.random.PRNGKey(0), stimulus=stimulus,
                                 workspace=Workspace())  # fmt: skip
    with pytest.raises(WorkspaceError, match="x_mm"):
        collect(platform, stimulus, SMALL, progress=False)
    assert platform.log == []


def test_a_journal_keeps_whole_taps_and_refuses_another_collection(tmp_path):
    from palpate.io.collection import TAP_BYTES, Journal

    taps = np.random.default_rng(0).integers(0, 256, (3, 100, 12), dtype=np.uint8)
    journal = Journal(tmp_path / "j", {"stimulus": "a", "skin": (14, 0)})
    for tap in taps:
        journal.append(tap)
    journal.close()
    with (tmp_path / "j" / "taps.u8").open("ab") as file:
        file.write(b"\1" * (TAP_BYTES // 2))  # a tap a kill cut short
    again = Journal(tmp_path / "j", {"stimulus": "a", "skin": [14, 0]}, resume=True)
    np.testing.assert_array_equal(again.taps, taps)
    assert (tmp_path / "j" / "taps.u8").stat().st_size == 3 * TAP_BYTES
    with pytest.raises(ValueError, match="a tap must be uint8"):
        again.append(taps[0].astype(np.int16))
    again.close()
    with pytest.raises(ValueError, match="begun with other stimulus: resume it with those"):
        Journal(tmp_path / "j", {"stimulus": "b", "skin": [14, 0]}, resume=True)
    with pytest.raises(FileExistsError, match="begun before: --resume continues it"):
        Journal(tmp_path / "j", {"stimulus": "a", "skin": [14, 0]})
    with pytest.raises(FileNotFoundError, match="no collection to resume"):
        Journal(tmp_path / "none", {}, resume=True)


def collect_small(monkeypatch, out, *extra):
    """``palpate dataset collect --simulate`` of the `SMALL` classes around a 10 mm circle
    (its radii are short enough for the rig's 25 mm bound on a move)."""
    from palpate import cli

    monkeypatch.setattr(cli, "COLLECTED", SMALL)
    return cli.main(["dataset", "collect", "--simulate", "--radius", "10", "--quiet", "--out",
                     str(out), *extra])  # fmt: skip


def test_a_collection_killed_and_resumed_equals_an_uninterrupted_one(tmp_path, monkeypatch,
                                                                     capsys):  # fmt: skip
    import os
    import signal
    import subprocess
    import sys
    import time

    from palpate.io import datasets
    from palpate.io.collection import TAP_BYTES
    from palpate.models import HistogramLikelihood

    whole, killed = tmp_path / "whole.nc", tmp_path / "killed.nc"
    script = ("import sys; from palpate import cli; from tests.io.test_collection import SMALL; "
              "cli.COLLECTED = SMALL; sys.exit(cli.main(sys.argv[1:]))")  # fmt: skip
    command = [sys.executable, "-c", script, "dataset", "collect", "--simulate", "--radius",
               "10", "--quiet", "--out", str(killed)]  # fmt: skip
    child = subprocess.Popen(command, env=os.environ.copy(), stderr=subprocess.PIPE)
    journal, deadline = tmp_path / "killed.nc.journal" / "taps.u8", time.monotonic() + 240
    while not (journal.is_file() and journal.stat().st_size >= 48 * TAP_BYTES):
        assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()
        time.sleep(0.01)
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert not killed.exists() and journal.stat().st_size < 96 * TAP_BYTES
    assert collect_small(monkeypatch, killed) == 2
    assert "--resume continues it" in capsys.readouterr().err
    assert collect_small(monkeypatch, killed, "--seed", "1", "--resume") == 2
    assert "begun with other rig" in capsys.readouterr().err
    assert collect_small(monkeypatch, killed, "--resume") == 0
    assert "resuming after " in capsys.readouterr().out and not journal.parent.exists()
    assert collect_small(monkeypatch, whole) == 0
    resumed, uninterrupted = datasets.load(killed, SMALL), datasets.load(whole, SMALL)
    assert resumed.identical(uninterrupted)
    assert collect_small(monkeypatch, whole) == 2  # never over a dataset
    assert "exists; choose another --out" in capsys.readouterr().err
    params = HistogramLikelihood().fit(resumed, SMALL)  # a training set
    assert np.isfinite(np.asarray(params.log_probs)).all()
