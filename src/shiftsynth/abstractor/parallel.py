"""Labels of noise-free outputs computed elsewhere (the Dask backend's workers), block range by block range.

The output tree is cut as :func:`~shiftsynth.dynamics.outputs.iter_outputs` cuts
it (:func:`~shiftsynth.dynamics.outputs.output_blocks`); a task labels a range of
whole blocks with :func:`~shiftsynth.dynamics.outputs.iter_output_range`, which
computes each block from the same prefix outputs (and suffix table) as one pass
does, so the labels are bit-identical to the in-process abstraction.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

import numpy as np

from shiftsynth.abstractor.labels import LabelStats, label_points
from shiftsynth.core.sets import OutputSet
from shiftsynth.dynamics.outputs import OneStep, iter_output_range, output_blocks

__all__ = ["TASK_STATES", "label_range", "label_ranges"]

#: abstract states one task labels (whole output blocks, at least one)
TASK_STATES = 1 << 21


def label_range(
    onestep: OneStep,
    x_s: np.ndarray,
    N: int,
    blocks: tuple[int, int],
    *,
    max_rows: int,
    dtype: type,
    props: Sequence[tuple[str, OutputSet]],
    bits: Sequence[int],
    robust: float | None,
    label_dtype: np.dtype,
) -> tuple[int, np.ndarray, dict]:
    """Labels of the output blocks ``blocks[0] .. blocks[1] - 1``: ``(first state, labels, counts per proposition)``."""
    stats = LabelStats([name for name, _ in props])
    first, parts = None, []
    for start, Y in iter_output_range(onestep, x_s, N, blocks[0], blocks[1], max_rows=max_rows, dtype=dtype):
        first = start if first is None else first
        parts.append(label_points(Y, props, bits, robust_eps=robust, stats=stats).astype(label_dtype))
    return int(first or 0), np.concatenate(parts), dict(stats.count)


def label_ranges(
    run: Callable,
    onestep: OneStep,
    x_s: np.ndarray,
    N: int,
    labels: np.ndarray,
    stats: LabelStats,
    *,
    max_rows: int,
    dtype: type,
    props: Sequence[tuple[str, OutputSet]],
    bits: Sequence[int],
    robust: float | None,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Fill ``labels`` (all ``L^N`` states) with ranges labelled by ``run(fn, ranges)`` (results in any order)."""
    n_blocks, block, _ = output_blocks(onestep.n_letters, N, max_rows)
    per_task = max(1, TASK_STATES // block)
    ranges = [(b, min(b + per_task, n_blocks)) for b in range(0, n_blocks, per_task)]
    fn = partial(
        label_range,
        onestep,
        np.asarray(x_s, float),
        N,
        max_rows=max_rows,
        dtype=dtype,
        props=props,
        bits=bits,
        robust=robust,
        label_dtype=labels.dtype,
    )
    done = 0
    for start, lab, counts in run(fn, ranges):
        labels[start : start + len(lab)] = lab
        for name, c in counts.items():
            stats.count[name] += c
        done += len(lab)
        if progress is not None:
            progress(done / len(labels))
