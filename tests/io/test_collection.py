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
