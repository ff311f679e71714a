"""Sample clock arithmetic: the setpoint stream runs at a fixed sample period (1 ms by default) and the
numerical model at an integration step that must be a whole number of samples.

Test time is kept as an integer sample count to avoid drift; seconds are derived from it.
"""

from __future__ import annotations

import math

from rlt_common.errors import ConfigError


def samples_per_step(dt: float, sample_period: float, source: str = 'parameter') -> int:
    """Return ``dt / sample_period`` as an integer, or raise if it is not a whole number.

    Args:
        dt: Integration time step (s), > 0.
        sample_period: Setpoint sample period (s), > 0.
        source: Where the values came from, for the error message.

    Raises:
        ConfigError: If the ratio is not a whole number >= 1 (to 1e-9 relative).
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ConfigError(source, 'dt', f'must be > 0 s, got {dt!r}')
    if not (sample_period > 0 and math.isfinite(sample_period)):
        raise ConfigError(source, 'sample_period', f'must be > 0 s, got {sample_period!r}')
    ratio = dt / sample_period
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        raise ConfigError(source, 'dt', f'{dt!r} s is not a whole multiple of the {sample_period!r} s sample period')
    return int(n)


def seconds_to_samples(seconds: float, sample_period: float) -> int:
    """Round a duration to the nearest whole number of samples (durations are configured in seconds)."""
    return int(round(seconds / sample_period))


def samples_until(t_target: float, t_now: float, sample_period: float) -> int:
    """Number of whole samples from the sample at ``t_now`` until the first sample at or after ``t_target``.

    A value computed at ``t_target`` is usable by any sample whose tick is at or after it. A tolerance of
    1e-9 samples absorbs floating-point noise in stamps that are exact sums of sample periods.
    """
    n = (t_target - t_now) / sample_period
    return max(0, int(math.ceil(n - 1e-9)))
