"""How much of a run's time a shared host's hypervisor kept for other guests (steal), from /proc/stat: the benches
record it beside each timing, since these VMs' speed follows the host's load (steal read 0-28 % within one
afternoon here)."""

from __future__ import annotations


def cpu_jiffies() -> list[int]:
    """The machine's CPU time counters (/proc/stat's first line: user, nice, system, idle, iowait, irq, softirq,
    steal, ...); empty where the file is not there."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            return [int(v) for v in fh.readline().split()[1:]]
    except OSError:
        return []


def steal_share(before: list[int], after: list[int]) -> float | None:
    """Share of the machine's CPU time between two readings that the hypervisor kept for other guests (None
    without readings)."""
    if len(before) < 8 or len(after) < 8:
        return None
    spent = [b - a for a, b in zip(before, after, strict=True)]
    return round(spent[7] / max(sum(spent[:8]), 1), 3)
