"""Compiled batch libraries called with numpy arrays: the loader of what
:func:`~hybrid_opt._runtime.batch_c.batch_source` writes (``long NAME(const double **in,
double **out, long n)``, one row a point)."""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from hybrid_opt._runtime.batch_c import dense_sizes, entry_name

__all__ = ["BatchKernel", "load_batch"]


@dataclass(frozen=True)
class BatchKernel:
    """A compiled batch entry point, called with numpy arrays (not picklable: a process
    looks its kernels up in the cache itself, whose digests it checks).

    Attributes
    ----------
    library : Path
        The shared library.
    entry : str
        The entry point's C name.
    sizes_in, sizes_out : tuple of int
        The length of each input and output vector (one point's).
    quick : bool
        Built by the quick compiler (slower code, until the optimised library is in).
    """

    library: Path
    entry: str
    sizes_in: tuple[int, ...]
    sizes_out: tuple[int, ...]
    _fn: Any = field(repr=False, compare=False)
    quick: bool = False

    def __call__(self, *inputs) -> tuple[np.ndarray, ...]:
        """The outputs at ``n`` points.

        Parameters
        ----------
        *inputs : array_like, each shape (n, size_in)
            One row a point, as many inputs as :attr:`sizes_in`.

        Returns
        -------
        tuple of np.ndarray, each shape (n, size_out)

        Raises
        ------
        ValueError
            A wrong number of inputs, or one of another shape.
        """
        if len(inputs) != len(self.sizes_in):
            raise ValueError(f"{len(inputs)} inputs for a kernel of {len(self.sizes_in)}")
        arrays = [np.ascontiguousarray(a, dtype=float) for a in inputs]
        n = arrays[0].shape[0] if arrays else 0
        for a, size in zip(arrays, self.sizes_in, strict=True):
            if a.shape != (n, size):
                raise ValueError(f"an input of shape {a.shape}, not ({n}, {size})")
        outs = tuple(np.empty((n, size)) for size in self.sizes_out)
        if n:
            ins = (ctypes.c_void_p * len(arrays))(*(a.ctypes.data for a in arrays))
            res = (ctypes.c_void_p * len(outs))(*(a.ctypes.data for a in outs))
            self._fn(ins, res, n)
        return outs


def _opened(library: Path, entry: str, sizes_in, sizes_out, quick: bool = False) -> BatchKernel:
    """``library``'s entry point ``entry`` (``OSError`` when it cannot be loaded or lacks it)."""
    try:
        fn = getattr(ctypes.CDLL(str(library)), entry)
    except AttributeError as exc:
        raise OSError(f"{Path(library).name} has no {entry}") from exc
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long]
    fn.restype = ctypes.c_long
    return BatchKernel(Path(library), entry, tuple(sizes_in), tuple(sizes_out), fn, quick)


def load_batch(library: Path, fn: ca.Function, quick: bool = False) -> BatchKernel:
    """Load the batch entry point of ``fn`` from ``library`` (``OSError`` when it cannot be
    loaded or lacks it); ``quick``: built by the quick compiler."""
    ins, outs = dense_sizes(fn)
    return _opened(library, entry_name(fn), ins, outs, quick)
