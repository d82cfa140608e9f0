"""Physiological hand tremor: band-limited noise in 6-12 Hz with a set RMS (DESIGN.md §3).

The tremor is white Gaussian noise through a Butterworth band-pass (``band_hz``), scaled so the
stationary RMS of the 3-D displacement magnitude, :math:`\\sqrt{E|d|^2}`, equals ``rms_m``
(each axis then carries ``rms_m / sqrt(3)``). Literature: 50-200 um RMS, 182 um cited by the
paper for an ophthalmic surgeon, 144 um free hand (PMC3989364).

The filter runs sample by sample (its state is kept), so an operator can draw one displacement
per control tick; the start-up transient is run off at construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TremorConfig:
    """Tremor of one hand.

    Attributes:
        rms_m: RMS of the 3-D displacement magnitude [m].
        band_hz: pass band [Hz]; physiological tremor is 6-12 Hz.
        order: Butterworth order of each band edge.
    """

    rms_m: float = 100e-6
    band_hz: tuple[float, float] = (6.0, 12.0)
    order: int = 2

    def __post_init__(self) -> None:
        if not (self.rms_m >= 0 and math.isfinite(self.rms_m)):
            raise ConfigError("TremorConfig.rms_m must be a finite number >= 0 [m]")
        lo, hi = self.band_hz
        if not 0 < lo < hi:
            raise ConfigError("TremorConfig.band_hz must be (low, high) with 0 < low < high [Hz]")
        if self.order < 1:
            raise ConfigError("TremorConfig.order must be >= 1")


class Tremor:
    """Streaming 3-D tremor displacement.

    Args:
        config: band and RMS.
        dt_s: sample period [s]; the band must lie below the Nyquist frequency.
        rng: the generator that seeds the noise (the operator's own).
    """

    def __init__(self, config: TremorConfig, dt_s: float, rng: np.random.Generator) -> None:
        fs = 1.0 / dt_s
        if config.band_hz[1] >= 0.5 * fs:
            raise ConfigError(f"tremor band {config.band_hz} Hz needs a sample rate above "
                              f"{2 * config.band_hz[1]:.0f} Hz; got {fs:.0f} Hz")
        self.config = config
        self.dt = dt_s
        self.rng = rng
        from scipy import signal  # scipy costs ~1 s to import: only when a tremor is made

        self.sos = signal.butter(config.order, config.band_hz, btype="bandpass", fs=fs,
                                 output="sos")
        impulse = np.zeros(int(20 * fs))
        impulse[0] = 1.0
        h = signal.sosfilt(self.sos, impulse)
        self._scale = (config.rms_m / math.sqrt(3.0)) / math.sqrt(float(np.sum(h * h)))
        self._zi: Array = np.zeros((self.sos.shape[0], 2, 3))
        self._block: Array = np.zeros((0, 3))
        self.sample(int(2.0 * fs))  # run off the start-up transient

    def sample(self, n: int) -> Array:
        """The next ``n`` displacements, shape (n, 3) [m]."""
        x = self.rng.standard_normal((n, 3))
        from scipy import signal

        y, self._zi = signal.sosfilt(self.sos, x, axis=0, zi=self._zi)
        out: Array = np.asarray(y * self._scale, dtype=float)
        return out

    def step(self) -> Array:
        """The next displacement (3,) [m] (filtered a block at a time: the same stream)."""
        if len(self._block) == 0:
            self._block = self.sample(256)
        out: Array = self._block[0]
        self._block = self._block[1:]
        return out
