"""The analysis node's heavy work, run in a worker process so that recording never waits."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from fad_analysis.identify import Mode, dominant_mode
from fad_analysis.margins import margins

__all__ = ["live_margins", "live_mode"]


def live_margins(params: Mapping[str, Any]) -> dict[str, Any]:
    return margins(params)


def live_mode(force_cdr: list[bytes], h: float) -> Mode | None:
    """Dominant mode of a window of serialized WrenchStamped force-sensor messages."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    force = np.array([store.deserialize_cdr(b, "geometry_msgs/msg/WrenchStamped").wrench.force.z
                      for b in force_cdr])
    return dominant_mode(force, h)
