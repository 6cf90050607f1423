import os
import re
import signal
import subprocess
import sys
import threading
import time

import distributed
import jax
import pytest
import xarray as xr

from palpate.adaptation import strategy_named
from palpate.exploration import DatasetEnvironment, run_experiment
from palpate.io import datasets
from palpate.models import likelihood_named
from palpate.sweeps import cell_name, read_spec, sweep
from palpate.sweeps.run import ShareCores
from palpate.world import FingertipParams

# two axes that leave the compiled experiment alone (a seed, a fingertip parameter): with the
# session's persistent compilation cache (conftest) it compiles once for this module
SPEC = """
[sweep]
runs = 3
decisions = 4
thresholds = [0.3, 0.9]
likelihood = "gaussian"

[axes]
seed = [0, 7]
noise_sd_counts = [0.4, 0.8]
"""


@pytest.fixture(scope="module")
def expected():
    """`SPEC`'s cells as `run_experiment` calls: ``{(seed, noise): results}``."""
    likelihood, cells = likelihood_named("gaussian"), {}
    for noise in (0.4, 0.8):
        fingertip = FingertipParams()._replace(noise_sd_counts=noise)
        train, test = (datasets.simulate(split, params=fingertip) for split in datasets.SPLITS)
        for split, data in (("train", train), ("test", test)):  # what the cells are served
            xr.testing.assert_identical(datasets.default(split, params=fingertip), data)
        params = likelihood.fit(train)
        for seed in (0, 7):
            cells[seed, noise] = run_experiment(
                likelihood, params, DatasetEnvironment(test), strategies=[strategy_named("active")],
                thresholds=[0.3, 0.9], n_runs=3, n_decisions=4, key=jax.random.PRNGKey(seed),
                progress=False,
            ).isel(strategy=0, drop=True)  # fmt: skip
    return cells


@pytest.fixture(scope="module")
def swept(tmp_path_factory, expected):
    """The 2 x 2 sweep of `SPEC` on a local cluster of two workers."""
    directory = tmp_path_factory.mktemp("sweep")
    (directory / "spec.toml").write_text(SPEC)
    spec = read_spec(directory / "spec.toml")
    return spec, directory, sweep(spec, directory / "out", workers=2, progress=False)


def test_a_sweep_gives_the_numbers_of_its_run_experiment_calls(swept, expected):
    spec, _, combined = swept
    assert dict(combined.sizes) == {"seed": 2, "noise_sd_counts": 2, "threshold": 2, "run": 3,
                                    "decision": 4, "key_word": 2}  # fmt: skip
    for (seed, noise), cell in expected.items():
        got = combined.sel(seed=seed, noise_sd_counts=noise, drop=True)
        xr.testing.assert_equal(got.drop_attrs(), cell.drop_attrs())


def test_a_killed_sweep_rerun_gives_the_uninterrupted_result(swept):
    spec, directory, combined = swept
    out = directory / "killed"
    command = [sys.executable, "-m", "palpate.cli", "sweep", str(directory / "spec.toml"),
               "--out", str(out), "--workers", "1", "--quiet"]  # fmt: skip
    child = subprocess.Popen(command, env=os.environ.copy(), stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while len(list((out / "cells").glob("*.nc"))) < 1:
        assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait()
    done = sorted(p.name for p in (out / "cells").glob("*.nc"))
    assert 1 <= len(done) < 4 and not (out / "sweep.nc").exists()
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1) as client:
        again = sweep(spec, out, client=client, progress=False)  # the cells left, in this process
    xr.testing.assert_identical(again, combined)
    assert sorted(p.name for p in (out / "cells").glob("*.nc")) == sorted(
        f"{cell_name(c)}.nc" for c in spec.cells()
    )
    other = read_spec_text(directory, SPEC.replace("runs = 3", "runs = 4"))
    with pytest.raises(ValueError, match="holds another sweep"):
        sweep(other, out, workers=1, progress=False)


def read_spec_text(directory, text):
    path = directory / "other.toml"
    path.write_text(text)
    return read_spec(path)


@pytest.mark.parametrize(
    "text, says",
    [("[axes]\nwidth = [1]", "unknown axis 'width'; axes are likelihood, strategy, forward, "
      "confidence, object, seed, reposition and the fingertip's parameters"),
     ("[axes]\nreposition = ['edge', 'sideways']", "reposition must be one of"),
     ("[axes]\nseed = []", "axis 'seed' must be a non-empty list"),
     ("[axes]\nseed = [1, 1]", "names a value twice"),
     ("[axes]\nstrategy = ['active', 'greedy']", "strategy must be one of"),
     ("[axes]\nlikelihood = ['nope']", "unknown likelihood 'nope'"),
     ("[axes]\nnoise_sd_counts = [-1.0]", "noise_sd_counts must be a finite number >= 0"),
     ("[axes]\ntaxel_gain = [1.0]", "a fingertip parameter that is one number"),
     ("[sweep]\nruns = 0", "runs must be an integer in [1, 2**32)"),
     ("[sweep]\nthresholds = [0.5, 1.5]", "thresholds must be a list of belief thresholds"),
     ("[sweep]\nspeed = 2", "unknown setting 'speed'"),
     ("[sweep]\nseed = 1\n[axes]\nseed = [2]", "both fixed in [sweep] and an axis"),
     ("[runs]\nn = 1", "unknown tables ['runs']"),
     ("[axes\n", "cannot read the sweep SPEC")],
)  # fmt: skip
def test_a_bad_spec_gets_one_clear_error_before_any_work(tmp_path, text, says):
    with pytest.raises(ValueError, match=re.escape(says)):
        read_spec_text(tmp_path, text)
    with pytest.raises(ValueError, match="cannot read the sweep SPEC"):
        read_spec(tmp_path / "none.toml")


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this OS")
def test_a_sweeps_own_workers_each_run_on_a_share_of_the_cores():
    def affinities():  # of every thread, the ones XLA starts with the first computation included
        jax.numpy.ones(2).sum().block_until_ready()
        return {frozenset(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")}

    cores = os.sched_getaffinity(0)
    with (distributed.LocalCluster(n_workers=2, threads_per_worker=1) as cluster,
          distributed.Client(cluster) as client):  # fmt: skip
        client.register_plugin(ShareCores(2))
        shares = [share for per_thread in client.run(affinities).values()
                  for share in per_thread]  # fmt: skip
    assert len(shares) == 2, "each worker's threads all on one share"
    if len(cores) >= 2:
        assert shares[0] | shares[1] == cores and not shares[0] & shares[1]
    else:
        assert shares == [cores, cores]


def test_a_worker_killed_mid_cell_is_retried(tmp_path, expected):
    one = SPEC.replace("seed = [0, 7]", "seed = [7]").replace("[0.4, 0.8]", "[0.8]")
    spec, result = read_spec_text(tmp_path, one), {}
    with (distributed.LocalCluster(n_workers=1, threads_per_worker=1) as cluster,
          distributed.Client(cluster) as client):  # fmt: skip
        sweeping = threading.Thread(target=lambda: result.update(
            combined=sweep(spec, tmp_path / "out", client=client, progress=False)))  # fmt: skip
        sweeping.start()
        deadline = time.monotonic() + 120
        while not any(client.processing().values()):
            assert time.monotonic() < deadline
            time.sleep(0.01)
        (first,) = client.run(os.getpid).values()
        os.kill(first, signal.SIGKILL)  # its nanny starts another; the scheduler retries the cell
        sweeping.join(300)
        (second,) = client.run(os.getpid).values()
    assert second != first
    got = result["combined"].sel(seed=7, noise_sd_counts=0.8, drop=True)
    xr.testing.assert_equal(got.drop_attrs(), expected[7, 0.8].drop_attrs())
