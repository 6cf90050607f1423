"""The cores this process may use (`palpate.cores`)."""

import os
import re
import subprocess
import sys

import jax
import pytest
from hypothesis import given
from hypothesis import strategies as st

from palpate.cores import a_cpu_device_a_core, cpu_ticks, stolen_note, stolen_since, usable_cores


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this OS")
def test_usable_cores_follow_the_affinity():
    assert usable_cores() == len(os.sched_getaffinity(0))
    pinned = subprocess.run(
        [sys.executable, "-c", "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))});"
         "from palpate.cores import usable_cores; print(usable_cores())"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert pinned.stdout.strip() == "1"


def test_the_devices_stay_once_jax_has_run():
    jax.numpy.zeros(1)  # JAX has run here
    assert not a_cpu_device_a_core() and jax.local_device_count() == 1


_TICKS = st.lists(st.integers(0, 10**12), min_size=10, max_size=10)


@given(_TICKS, _TICKS)
def test_stolen_ticks_are_the_eighth_of_procs_first_line(tmp_path_factory, before, added):
    """/proc/stat's first line: user nice system idle iowait irq softirq steal guest guest_nice;
    the guests' ticks count within user and nice, so not again."""
    stat = tmp_path_factory.mktemp("proc") / "stat"
    stat.write_text("cpu  " + " ".join(map(str, before)) + "\ncpu0 1 2 3 4 5 6 7 8 9 10\n")
    start = cpu_ticks(str(stat))
    assert start == (before[7], sum(before[:8]))
    stat.write_text("cpu " + " ".join(str(b + a) for b, a in zip(before, added, strict=True)))
    share = stolen_since(start, str(stat))
    note = stolen_note(start, str(stat))
    if sum(added[:8]) == 0:
        assert share is None and note.endswith(": unknown")
    else:
        assert share == pytest.approx(added[7] / sum(added[:8]))
        said = re.fullmatch(r"CPU stolen by the hypervisor meanwhile: (\d+)%", note)
        assert said and abs(int(said[1]) - 100 * share) <= 0.5 + 1e-9


def test_no_ticks_without_procs_stat(tmp_path):
    assert cpu_ticks(str(tmp_path / "none")) is None
    (tmp_path / "other").write_text("intr 1 2 3\n")
    assert cpu_ticks(str(tmp_path / "other")) is None
    assert stolen_since(None) is None
    assert stolen_note(None) == "CPU stolen by the hypervisor meanwhile: unknown"
