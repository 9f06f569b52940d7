"""The memory section of :mod:`benchmarks.speed`, run in a child process of its own.

``python -m benchmarks.speed_memory SECONDS [--learn]`` segments ``SECONDS`` of chained
kitchen movements at 100 Hz (3 DOF) with the kitchen library, learning off (or on, the
service's default, with ``--learn``), and prints one JSON line: peak resident memory
before and after segmenting, wall time and the number of primitives learned. A process
of its own, so the peak is the segmentation's and not the benchmark's.
"""

from __future__ import annotations

import json
import resource
import sys
import time

import numpy as np

import benchmarks  # noqa: F401  (BLAS threads to 1 before numpy works)
import engine
from fixtures import kitchen
from fixtures.sequences import make_sequence

MEMORY_DT = 0.01


def kitchen_library() -> list[engine.Primitive]:
    """The 7 kitchen primitives, trained as :mod:`benchmarks.tasks` trains them."""
    demos, dt = kitchen.library_demonstrations(0)
    return [engine.train_primitive(v, dt, name=k) for k, v in demos.items()]


def memory_recording(seconds: float, dt: float = MEMORY_DT, seed: int = 0) -> np.ndarray:
    """``seconds`` of chained kitchen movements at ``1 / dt`` Hz, shape (n, 3)."""
    n = int(round(seconds / dt))
    insts = kitchen.instances(seed + 2000, 5, dt=dt)
    rng = np.random.default_rng([seed, 61])
    names = sorted(insts)
    # kitchen movements last 0.9-1.7 s, drawn at 0.75-1.3 times that: 0.6 s at least
    n_seg = int(seconds / 0.6) + 2
    labels = [names[i] for i in rng.integers(0, len(names), n_seg)]
    y = make_sequence(insts, dt, rng, labels=labels).positions
    if y.shape[0] < n:  # pragma: no cover - n_seg is chosen to be enough
        raise RuntimeError(f"chained {y.shape[0]} samples, wanted {n}")
    return y[:n]


def peak_rss_mb() -> float:
    """Peak resident memory of this process in MiB.

    ``VmHWM`` of ``/proc/self/status`` where there is one: Linux carries ``ru_maxrss``
    over ``fork`` and ``execve``, so a child started by a large parent would report at
    least the parent's size; ``VmHWM`` belongs to the child's own address space.
    Elsewhere ``getrusage(RUSAGE_SELF).ru_maxrss`` (KiB on Linux).
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def memory_child(seconds: float, *, learn: bool = False) -> dict:
    """Run in the child: segment the long recording, return peak RSS and wall time."""
    library = kitchen_library()
    engine.warm_up()
    y = memory_recording(seconds)
    before = peak_rss_mb()
    t0 = time.perf_counter()
    result = engine.segment(y, MEMORY_DT, library, engine.SegmentOptions(learn=learn))
    wall = time.perf_counter() - t0
    peak = peak_rss_mb()
    return {
        "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "seconds_of_recording": seconds,
        "samples": int(y.shape[0]),
        "n_dof": int(y.shape[1]),
        "rate_hz": 1.0 / MEMORY_DT,
        "wall_seconds": wall,
        "samples_per_second": y.shape[0] / wall,
        "peak_rss_mb_before_segment": before,
        "peak_rss_mb": peak,
        "learn": learn,
        "primitives_learned": len(result.learned),
        "segments": len(result.segments),
    }


if __name__ == "__main__":
    print(json.dumps(memory_child(float(sys.argv[1]), learn="--learn" in sys.argv[2:])))
