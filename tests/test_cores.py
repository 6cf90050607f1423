"""The cores this process may use (`palpate.cores`)."""

import os
import subprocess
import sys

import jax
import pytest

from palpate.cores import a_cpu_device_a_core, usable_cores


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
