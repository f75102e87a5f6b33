"""Timing: time-optimal actuator profiles (s, mm, mm/s, mm/s^2) along a certified path.

TOPP-RA finds the fastest rest-to-rest time law under per-actuator speed and acceleration
limits; the profile is verified before it is returned; a jerk-limited law is optional.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_profile": ["Profile"],
        "_time_optimal": ["time_optimal_profile"],
    },
)
