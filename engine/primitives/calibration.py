"""The observation noise of a primitive, measured on demonstrations it was not fitted to.

The paper learns ``R`` by EM with ``tau`` and ``g`` fixed: the mean squared residual of
the demonstrations against the primitive's rollout. Measured on the demonstrations the
weights were fitted to, that residual is optimistic, and badly so when they are
near-copies of each other (a robot guided through one movement several times in one
session): a new session then misses the primitive by many times its noise, and a
recognised movement looks new. So the noise is cross-validated:

1. demonstrations that are near-copies of each other form a group (their normalised
   distance below :data:`COPY_SHARE` of the median distance between demonstrations;
   units of a repeated movement belong to the group of the demonstration they came
   from);
2. each group in turn is left out, the weights are fitted to the others, and the left-out
   demonstrations' residual is measured as the EM update of ``R`` would;
3. the noise is the mean residual over all demonstrations, per DOF.

With a single group nothing can be left out and the in-sample residual is used.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Two demonstrations are near-copies when their distance is below this share of the
#: median distance between the demonstrations.
COPY_SHARE = 0.2
#: Points of normalised time the distance is measured on.
GRID = 100


def _normalised(d: FloatArray) -> FloatArray:
    t = np.linspace(0.0, 1.0, d.shape[0])
    g = np.linspace(0.0, 1.0, GRID)
    ext = max(float(np.max(np.ptp(d, axis=0))), 1e-300)
    return np.column_stack([np.interp(g, t, (d[:, k] - d[0, k]) / ext) for k in range(d.shape[1])])


def copy_groups(demonstrations: Sequence[FloatArray]) -> list[int]:
    """Group label per demonstration: near-copies share one (single linkage).

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)

    Returns
    -------
    list of int
        Labels ``0 .. n_groups - 1`` in order of first appearance.
    """
    x = np.stack([_normalised(np.asarray(d, dtype=float)) for d in demonstrations])
    n = x.shape[0]
    if n < 3:
        return list(range(n))
    diff = x[:, None] - x[None, :]
    dist = np.sqrt(np.mean(diff**2, axis=(2, 3)))
    limit = COPY_SHARE * float(np.median(dist[np.triu_indices(n, 1)]))
    label = list(range(n))
    for i in range(n):
        for j in range(i + 1, n):
            if dist[i, j] < limit and label[i] != label[j]:
                old, new = label[j], label[i]
                label = [new if v == old else v for v in label]
    order: dict[int, int] = {}
    return [order.setdefault(v, len(order)) for v in label]


def held_out_residual(
    demonstrations: Sequence[FloatArray],
    groups: Sequence[int],
    residual: Callable[[Sequence[FloatArray], Sequence[FloatArray]], FloatArray],
) -> FloatArray | None:
    """Mean per-DOF residual of each group under a fit to the other groups.

    Parameters
    ----------
    demonstrations : sequence of ndarray, each shape (n_i, n_dof)
    groups : sequence of int
        Group of each demonstration.
    residual : callable
        ``residual(fit_to, measure_on)``: the relative residual per DOF, shape (n_dof,),
        of ``measure_on`` under weights fitted to ``fit_to`` (averaged over
        ``measure_on``).

    Returns
    -------
    ndarray, shape (n_dof,), or None
        ``None`` with a single group.
    """
    labels = np.asarray(groups)
    uniq = np.unique(labels)
    if uniq.shape[0] < 2:
        return None
    total = None
    count = 0
    for g in uniq:
        out = [d for d, lab in zip(demonstrations, labels, strict=True) if lab == g]
        rest = [d for d, lab in zip(demonstrations, labels, strict=True) if lab != g]
        r = residual(rest, out) * len(out)
        total = r if total is None else total + r
        count += len(out)
    return total / count
