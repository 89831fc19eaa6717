"""Excitation s(t): the n-cycle Hann-windowed tone burst emitted at each measurement."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import ConfigError


def tone_burst(center_frequency: float, cycles: int, sampling_rate: float) -> NDArray[np.float64]:
    """s(t) = ½(1 − cos(2πt/T))·sin(2πf_c t) on 0 ≤ t ≤ T = n/f_c, sampled at `sampling_rate`.

    The default of the thesis is 2 cycles at 100 kHz; the burst starts at t = 0.
    """
    if not (math.isfinite(center_frequency) and center_frequency > 0.0):
        raise ConfigError(f"signal.center_frequency: must be positive, got {center_frequency!r}")
    if not (isinstance(cycles, int | np.integer) and cycles >= 1):
        raise ConfigError(f"signal.cycles: must be a positive integer, got {cycles!r}")
    if not (math.isfinite(sampling_rate) and sampling_rate > 2.0 * center_frequency):
        raise ConfigError(f"signal.sampling_rate: must exceed twice the centre frequency "
                          f"({2 * center_frequency:g} Hz), got {sampling_rate!r}")
    duration = cycles / center_frequency
    t = np.arange(int(math.floor(duration * sampling_rate)) + 1) / sampling_rate
    window = 0.5 * (1.0 - np.cos(2.0 * np.pi * t / duration))
    return window * np.sin(2.0 * np.pi * center_frequency * t)
