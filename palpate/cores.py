"""The CPU cores this process may use: each of palpate's calls that share work over threads (an
experiment's runs, `decide`'s episodes, a sweep's workers) takes one thread a core; and how much
of them a virtual machine's hypervisor gave to others meanwhile, which every timing shows."""

from __future__ import annotations

import os

__all__ = [
    "LOOP_PROGRAMS",
    "a_cpu_device_a_core",
    "cpu_ticks",
    "stolen_note",
    "stolen_since",
    "usable_cores",
]

LOOP_PROGRAMS = {"xla_cpu_copy_insertion_use_region_analysis": True}
"""XLA's compiler options for palpate's programs of loops in loops (an experiment's lanes,
`decide`'s blocks): copy insertion by region analysis, which finds more of a loop's buffers dead
and drops their copies (in the weighted prior's lanes 87 of 307, two of the three of the
beliefs, ``[64, 18, 72]``, at every conclusion), the results the same (docs/performance.md).
An option of XLA's CPU compiler, measured there alone (no GPU was lent to this work)."""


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


def cpu_ticks(stat: str = "/proc/stat") -> tuple[int, int] | None:
    """``(stolen, all)``: the machine's CPU clock ticks since boot, those the hypervisor of a
    virtual machine gave to other guests and all of them, from Linux's ``/proc/stat``; None
    where there is none."""
    try:
        with open(stat) as file:
            fields = file.readline().split()
    except OSError:
        return None
    if fields[:1] != ["cpu"] or len(fields) < 9:
        return None
    # user nice system idle iowait irq softirq steal; the guests' ticks are within user and nice
    ticks = [int(field) for field in fields[1:9]]
    return ticks[7], sum(ticks)


def stolen_since(start: tuple[int, int] | None, stat: str = "/proc/stat") -> float | None:
    """The share of the CPUs' ticks stolen since ``start`` (`cpu_ticks`); None where unknown."""
    now = cpu_ticks(stat)
    if start is None or now is None or now[1] <= start[1]:
        return None
    return (now[0] - start[0]) / (now[1] - start[1])


def stolen_note(start: tuple[int, int] | None, stat: str = "/proc/stat") -> str:
    """`stolen_since` as a benchmark prints it beside its figures."""
    share = stolen_since(start, stat)
    return (
        f"CPU stolen by the hypervisor meanwhile: {'unknown' if share is None else f'{share:.0%}'}"
    )
