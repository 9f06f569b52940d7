"""Demonstration files for training tests: the drawing fixture's line, and circles."""

from __future__ import annotations

import numpy as np

RATE = 100.0
RADIUS = 0.02


def line_csvs(count: int = 3) -> list[tuple[str, bytes]]:
    """Demonstrations of the drawing fixture's line as ``(file name, t,x,y CSV)``."""
    from fixtures.drawing import DT, library_demonstrations

    demonstrations, _ = library_demonstrations(0)
    files = []
    for i, demo in enumerate(demonstrations["line"][:count]):
        rows = ["t,x,y"] + [f"{k * DT:.4f},{x:.6f},{y:.6f}" for k, (x, y) in enumerate(demo)]
        files.append((f"line-{i}.csv", ("\n".join(rows) + "\n").encode()))
    return files


def circles_csv(cycles: int, period: float = 1.0, seed: int = 0) -> bytes:
    """A demonstration of ``cycles`` circles of radius 2 cm as t,x,y at 100 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(cycles * period * RATE)) + 1) / RATE
    x = RADIUS * np.cos(2 * np.pi * t / period) + rng.normal(0, 1e-5, t.size)
    y = RADIUS * np.sin(2 * np.pi * t / period) + rng.normal(0, 1e-5, t.size)
    rows = ["t,x,y"] + [f"{ti:.4f},{xi:.6f},{yi:.6f}" for ti, xi, yi in zip(t, x, y, strict=True)]
    return ("\n".join(rows) + "\n").encode()
