"""Helpers that make array-backed dataclasses immutable."""

from __future__ import annotations

import numpy as np

__all__ = ["freeze_fields", "frozen_array"]


def frozen_array(value, dtype=None) -> np.ndarray:
    """Return a read-only copy of ``value`` as an ndarray (a memory-mapped array is made read-only, not copied).

    Parameters
    ----------
    value : array_like
        Data to copy.
    dtype : data-type, optional
        Target dtype; defaults to the inferred one.

    Returns
    -------
    ndarray
        A fresh array with ``flags.writeable`` cleared.

    Examples
    --------
    >>> a = frozen_array([1.0, 2.0])
    >>> a.flags.writeable
    False
    """
    if isinstance(value, np.memmap) and (dtype is None or value.dtype == np.dtype(dtype)):
        value.setflags(write=False)  # a memory-mapped scratch file handed over: read-only from now on, not copied
        return value
    arr = np.array(value, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def freeze_fields(obj, names, dtype=None) -> None:
    """Replace each named field of a frozen dataclass by a read-only copy."""
    for name in names:
        value = getattr(obj, name)
        if value is not None:
            object.__setattr__(obj, name, frozen_array(value, dtype))
