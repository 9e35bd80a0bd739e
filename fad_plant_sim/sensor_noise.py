"""What the device's sensors add to the truth: white Gaussian noise, seeded, off by default.

The plant publishes y_e + n_y, y_e' + n_v and F_e + n_F (sigma `noise_position`,
`noise_velocity`, `noise_force`), as a real device's encoder and force sensor would. The
noise of tick k depends on the seed and k alone, drawn in blocks, so that the graph and the
per-tick scheme publish the same numbers however the ticks are reached. Every reader of the
topics gets the measured values; the simulated arm too, so it feels the force sensor's
noise (0.05 N against the 1.9 N it holds: small beside the experiment's perturbation).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

__all__ = ["SensorNoise"]

_BLOCK = 4096  # ticks of noise drawn at once


class SensorNoise:
    def __init__(self, params: Mapping[str, float]):
        self.sigma = np.array([params["noise_position"], params["noise_velocity"],
                               params["noise_force"]], dtype=float)
        self.seed = int(params["noise_seed"])
        self.on = bool(np.any(self.sigma))  # asked every tick: known once
        self._block, self._draws = -1, np.zeros((0, 3))

    def at(self, k: int) -> np.ndarray:
        """(n_y, n_v, n_F) of tick `k`."""
        block = k // _BLOCK
        if block != self._block:
            rng = np.random.default_rng([self.seed, block])
            self._block, self._draws = block, rng.standard_normal((_BLOCK, 3)) * self.sigma
        return self._draws[k % _BLOCK]
