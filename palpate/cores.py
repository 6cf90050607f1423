"""The CPU cores this process may use: each of palpate's calls that share work over threads (an
experiment's runs, `decide`'s episodes, a sweep's workers) takes one thread a core."""

from __future__ import annotations

import os

__all__ = ["usable_cores"]


def usable_cores() -> int:
    """The cores this process may run on: its affinity where the OS keeps one (a sweep's worker
    holds a share of the machine), else every core."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
