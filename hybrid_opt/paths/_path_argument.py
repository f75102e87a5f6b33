"""The check of a ``path`` argument at the top of the public entry points that take one
(certification, timing)."""

from __future__ import annotations

from hybrid_opt.kinematics import require
from hybrid_opt.paths._planned import PlannedPath

__all__ = ["require_path"]


def require_path(path, name: str = "path") -> None:
    """Refuse anything but a :class:`~hybrid_opt.paths.PlannedPath`.

    Raises
    ------
    InputError
        ``path`` is not a PlannedPath (a file name, None, a planner's result): the message
        names ``name`` and says where a path comes from.
    """
    require(path, PlannedPath, name, "a PlannedPath (a planner result's .path)")
