"""The up-sampler's parameters (:class:`UpsampleParams`): limits, filter, method, and the bounds
of what one run may take."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mirrorkit.core.errors import ConfigError
from mirrorkit.core.limit_profiles import CARTESIAN_PROFILES

METHODS = ("filtered-slerp", "slerp", "filter")


#: Default :attr:`UpsampleParams.max_gap_s` [s]: longer than any occlusion or pause of a real log
#: seen (93 s in a 1.6 Hz localisation topic), far shorter than a recording paused for the night;
#: 300 s at 1 kHz are 300,000 samples.
MAX_GAP_S = 300.0


#: Default :attr:`UpsampleParams.max_samples`: 50,000,000 output samples (13.9 h at 1 kHz, a CSV of
#: about 10 GB). The up-sampler and the checks stream, so memory does not grow with it; the bound
#: stops a grid that would take the disk or the day (docs/cli.md, "Bounds").
MAX_SAMPLES = 50_000_000


#: The tail after the last input lasts at most this long [s], whatever the limits (with limits so low
#: that the output cannot reach the last target by then, it ends unsettled, and a finding says so).
MAX_TAIL_S = 60.0


@dataclass(frozen=True)
class UpsampleParams:
    """Parameters of the up-sampler.

    Attributes:
        rate_hz: Output rate [Hz]; must divide 1e9 so the grid ``t0 + k·period_ns`` is exact.
        omega_max_rad_s: Angular speed limit ω_max [rad/s].
        v_max_m_s: Linear speed limit v_max [m/s].
        alpha_max_rad_s2: Angular acceleration limit [rad/s²], or None for none.
        a_max_m_s2: Linear acceleration limit [m/s²], or None for none.
        method: ``"filtered-slerp"`` (both stages), ``"slerp"`` (stage 1 only) or ``"filter"``
            (stage 2 fed the raw targets, zero-order hold; the paper's unlimited baseline).
        sync: Position and orientation share the interpolation time T (arrive together).
        K: Filter stiffness [1/s] in τ·ω̇ = K·e − D·ω.
        tau: Filter time scale τ [s].
        D: Filter damping [-]; D ≥ √(4·K·τ) (no overshoot).
        outlier_speed_m_s: A new target farther than this speed × time from the last accepted one
            is rejected [m/s] (inf: never).
        outlier_rate_rad_s: The same for the rotation angle [rad/s] (inf: never).
        initial_period_s: T_s before the frequency observer has seen an interval [s].
        max_gap_s: The longest stretch without a valid sample that is filled [s]; a longer one is an
            error (:class:`Upsampler` never fills hours at the output rate).
        max_duration_s: Up-sample only the first this many seconds of the log [s] (None: all).
        max_samples: The most output samples one run may produce; a log that would need more is
            refused before anything is allocated (see :func:`plan_samples`).
    """

    rate_hz: int = 1000
    omega_max_rad_s: float = 2.0
    v_max_m_s: float = 1.0
    alpha_max_rad_s2: float | None = None
    a_max_m_s2: float | None = None
    method: str = "filtered-slerp"
    sync: bool = True
    K: float = 400.0
    tau: float = 1.0
    D: float = 40.0
    outlier_speed_m_s: float = 10.0
    outlier_rate_rad_s: float = 50.0
    initial_period_s: float = 0.01
    max_gap_s: float = MAX_GAP_S
    max_duration_s: float | None = None
    max_samples: int = MAX_SAMPLES

    def __post_init__(self) -> None:
        rate = self.rate_hz
        if isinstance(rate, bool) or not isinstance(rate, (int, np.integer)) or rate <= 0 or 10**9 % rate:
            raise ConfigError(
                f"rate_hz must be a positive integer that divides 1e9, got {rate!r}",
                where="rate_hz",
                hint="e.g. 1000, 500, 250, 200 or 100",
            )
        # Each key's type and range is checked once, by mirrorkit.config.KEYS, on every way in (the
        # config file, --set, the options, mirrorkit.load_config); here only what spans keys.
        if self.omega_max_rad_s * self.period_ns * 1e-9 >= math.pi / 2:
            raise ConfigError(
                f"omega_max_rad_s = {self.omega_max_rad_s!r} turns more than π/2 per output tick at "
                f"{self.rate_hz} Hz",
                where="omega_max_rad_s",
                hint="raise rate_hz or lower omega_max_rad_s",
            )
        damping2, critical2 = self.D * self.D, 4.0 * self.K * self.tau
        if damping2 < (1.0 - 1e-12) * critical2:
            raise ConfigError(
                f"D = {self.D!r} is below √(4·K·τ) = {math.sqrt(4.0 * self.K * self.tau):.6g}: the filter "
                "would oscillate and overshoot the velocity limit",
                where="D",
                hint="raise D or lower K or tau",
            )

    @classmethod
    def from_profile(cls, name: str, **overrides: Any) -> UpsampleParams:
        """Parameters with a robot's Cartesian limits
        (:data:`mirrorkit.core.limit_profiles.CARTESIAN_PROFILES`), then ``overrides``.

        Raises:
            ConfigError: unknown profile.
        """
        if name not in CARTESIAN_PROFILES:
            raise ConfigError(
                f"unknown profile {name!r}", hint="known profiles: " + ", ".join(CARTESIAN_PROFILES)
            )
        return cls(**{**CARTESIAN_PROFILES[name], **overrides})

    @property
    def period_ns(self) -> int:
        """Output period [ns]."""
        return 10**9 // int(self.rate_hz)

    @property
    def poles(self) -> tuple[float, float]:
        """The filter's real poles (a_fast, a_slow) [1/s]: τs² + Ds + K = τ(s + a_fast)(s + a_slow)."""
        disc = math.sqrt(max(self.D * self.D - 4.0 * self.K * self.tau, 0.0))
        a_fast = (self.D + disc) / (2.0 * self.tau)
        return a_fast, self.K / (self.tau * a_fast)

    @property
    def gains(self) -> tuple[float, float, float, float]:
        """The discrete filter's (g1, g2, c1, c2): g = 1 − exp(−a·dt) per pole, c1 = g1/dt,
        c2 = g1·(1 − g2)/g2 (docs/algorithm.md, eq. F)."""
        dt = self.period_ns * 1e-9
        a_fast, a_slow = self.poles
        g1 = -math.expm1(-a_fast * dt)
        g2 = -math.expm1(-a_slow * dt)
        return g1, g2, g1 / dt, g1 * (1.0 - g2) / g2
