"""fad's analysis: the theory (`fad_analysis.theory`, re-exported here), bags
(`fad_analysis.bag`: recording, reading, the post-hoc report; no rclpy), the ROS side
(`fad_analysis.ros`: the recording and margins node, the runner's observer), the
`fad-analysis` command line (`cli`) and the paper's figures (`figures`).

    >>> from fad_analysis import sampled_stability, rightmost_roots
"""

from __future__ import annotations

from fad_analysis import theory as _theory

__all__ = _theory.__all__


def __getattr__(name: str):
    return getattr(_theory, name)


def __dir__() -> list[str]:
    return __all__ + ["theory", "bag", "ros", "cli", "figures"]
