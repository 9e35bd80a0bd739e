"""The Fast DDS profile every fad process loads before rclpy starts (`fastdds_profile.xml`:
why is said there). A profile of the user's own, named by the same variable, is kept."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["PROFILE", "PROFILE_VARIABLE", "use_fad_profile"]

PROFILE = Path(__file__).with_name("fastdds_profile.xml")
PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"  # what rmw_fastrtps (Fast DDS 2) reads


def use_fad_profile() -> None:
    """Point this process, and the processes it starts, at fad's profile."""
    os.environ.setdefault(PROFILE_VARIABLE, str(PROFILE))
