"""Plain JSON values of results: mappings, sequences, numpy arrays and scalars."""

from __future__ import annotations

import numpy as np

__all__ = ["jsonable"]


def jsonable(obj):
    """``obj`` with numpy arrays and scalars made plain, tuples made lists, mapping keys made
    strings and non-finite floats made None (JSON has no NaN or infinity)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
