"""Compile the engine's numba kernels ahead of the first segmentation.

The kernels in :mod:`engine.matching.kernels` and :mod:`engine.matching.table_kernels` (and the DTW
baseline's distance in :mod:`engine.segmentation.dtw`, the candidate minima in
:mod:`engine.segmentation.candidates`, the rhythmic scoring of
:mod:`engine.matching.rhythmic`, the rollout's recurrence in :mod:`engine.primitives.dmp`)
are compiled on first use (about 7 s) and cached on disk; :func:`warm_up` triggers that
on a tiny synthetic primitive, so a container image or a worker process can pay it
before the first job arrives.
"""

from __future__ import annotations

import time

import numpy as np

from engine.matching.response import response_bank
from engine.matching.scoring import fit_piece_ends, tau_grid
from engine.primitives.primitive import Primitive
from engine.primitives.rollout import rollout
from engine.primitives.training import train_primitive
from engine.segmentation.candidates import local_minima
from engine.segmentation.dtw import dtw_distance
from engine.segmentation.pipeline import segment
from engine.segmentation.result import SegmentOptions


def warm_up() -> float:
    """Run every compiled kernel once on small inputs; return the seconds it took."""
    t0 = time.perf_counter()
    dt = 0.01
    prim = Primitive(
        name="warm-up",
        weights=np.zeros((5, 2)),
        delta_g=np.array([1.0, 0.01]),
        scaled=np.array([True, False]),
        duration=0.5,
        goal=np.array([1.0, 0.0]),
        start=np.zeros(2),
        noise=np.full(2, 1e-3),
        template=np.zeros((2, 2)),
        template_dt=dt,
    )
    taus = tau_grid(0.3, 0.6)
    bank = response_bank(prim, taus, 61, dt)
    y = np.linspace(0.0, 1.0, 61)[:, None] * np.array([1.0, 0.0])
    lengths = np.array([30, 45, 60])
    fit_piece_ends(bank, y, lengths, 1.0)
    fit_piece_ends(
        bank, y, lengths, 1.0, noise=prim.noise, anchored=~prim.scaled, anchor=prim.delta_g
    )
    dtw_distance(y[:3], y[:5])
    rollout(prim, start=np.zeros(2), goal=np.array([1.0, 0.0]), duration=0.5, dt=dt)
    local_minima(np.array([1.0, 0.0, 1.0]))
    _warm_rhythmic()
    return time.perf_counter() - t0


def _warm_rhythmic(dt: float = 0.02) -> None:
    """The rhythmic scoring kernel, through a tiny circle primitive and one segmentation
    (about 3.5 s to compile, 0.04 s once cached)."""
    t = np.arange(0.0, 2.0, dt)
    circles = [
        0.1 * np.c_[np.cos(2 * np.pi * t / p), np.sin(2 * np.pi * t / p)] for p in (0.5, 0.55, 0.6)
    ]
    primitive = train_primitive(circles, dt, name="warm-up-rhythmic", kind="rhythmic")
    segment(circles[0], dt, [primitive], SegmentOptions(learn=False))
