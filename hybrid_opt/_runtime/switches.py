"""On/off switches read from the environment (``HYBRID_OPT_COMPILE``, ``HYBRID_OPT_PARALLEL``)."""

from __future__ import annotations

import os

__all__ = ["OFF", "switched_off"]

#: the values that switch a feature off, compared without case or surrounding blanks
OFF = ("0", "false", "no", "off")


def switched_off(variable: str) -> bool:
    """Whether the environment variable ``variable`` holds one of :data:`OFF` (unset: on)."""
    return os.environ.get(variable, "").strip().lower() in OFF
