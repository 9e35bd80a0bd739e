"""What the benchmarks share: a graph's environment (a DDS domain of its own, on this host
only) and how a figure's repeats are written."""

import os
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def bench_env(offset: int) -> dict:
    """os.environ with a ROS_DOMAIN_ID from this process and `offset`, localhost discovery,
    and the checkout on PYTHONPATH."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str((os.getpid() + offset) % 100 + 1)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = str(ROOT)
    return env


def spread(values) -> str:
    """'median (min-max, n)' of repeated measurements."""
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    return (f"{statistics.median(values):.4g} ({min(values):.4g}-{max(values):.4g}, "
            f"n={len(values)})")
