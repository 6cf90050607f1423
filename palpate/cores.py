"""The CPU cores this process may use: each of palpate's calls that share work over threads (an
experiment's runs, `decide`'s episodes, a sweep's workers) takes one thread a core."""

from __future__ import annotations

import os

__all__ = ["a_cpu_device_a_core", "usable_cores"]


def usable_cores() -> int:
    """The cores this process may run on: its affinity where the OS keeps one (a sweep's worker
    holds a share of the machine), else every core."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def a_cpu_device_a_core() -> bool:
    """Make JAX's CPU one device a usable core, so work spread over devices (the Bayesian
    comparison's chains: `palpate.analysis.bayes.chain_method`) runs a core each; False, and
    the devices as they were, where JAX has already run in this process."""
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", usable_cores())
    except RuntimeError:  # the backends have started
        return False
    return True
