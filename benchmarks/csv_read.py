"""Reading a big CSV: MB/s and peak memory of ``service.ingest.read_trajectory``.

``python -m benchmarks.csv_read [--mb 100] [--repeats 3] [--json PATH]`` writes a
generic CSV of about ``--mb`` MB in a temporary folder (a time column and three markers,
9 position channels at 100 Hz, 6 decimals, as a motion-capture export prints them),
then reads it ``--repeats`` times, each in a child process of its own
(``python -m benchmarks.csv_read --child FILE``): the child reads the bytes, then times
``read_trajectory`` and reports its peak resident memory (``VmHWM``: Linux carries
``ru_maxrss`` over fork and exec, see :mod:`benchmarks.speed_memory`). It prints the
median over the runs of the MB/s (file size over read time) and of the peak memory,
also as a multiple of the file size, beside the targets (>= 50 MB/s, <= 3x the file).
The peak includes the file's bytes themselves and the interpreter (numpy, the readers).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import benchmarks  # noqa: F401  (BLAS threads to 1 before numpy works)

TARGET_MB_PER_S = 50.0
TARGET_PEAK_RATIO = 3.0
RATE_HZ = 100.0
MARKERS = ("hand", "elbow", "shoulder")


def peak_rss_mb() -> float:
    """Peak resident memory of this process in MiB (``VmHWM``; see speed_memory.peak_rss_mb).

    Kept here so that the child imports only numpy and the readers, not the engine.
    """
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc/self/status (Linux only)")


def write_csv(path: Path, megabytes: float, seed: int = 0) -> int:
    """Write about ``megabytes`` MB of ``t,<marker>_x,...`` rows to ``path``; return rows."""
    header = "t," + ",".join(f"{m}_{a} (mm)" for m in MARKERS for a in "xyz")
    rng = np.random.default_rng(seed)
    written, rows = 0, 0
    target = int(megabytes * 1e6)
    block = max(1_000, min(50_000, target // 2_000))  # rows are ~109 bytes
    with path.open("w", encoding="ascii") as stream:
        stream.write(header + "\n")
        while written < target:
            t = (rows + np.arange(block)) / RATE_HZ
            walk = np.cumsum(rng.normal(scale=0.5, size=(block, 9)), axis=0) + 500.0
            lines = [
                f"{ti:.4f}," + ",".join(f"{v:.6f}" for v in row)
                for ti, row in zip(t, walk, strict=True)
            ]
            text = "\n".join(lines) + "\n"
            stream.write(text)
            written += len(text)
            rows += block
    return rows


def child(path: Path, *, warm: bool) -> dict[str, float]:
    """Read ``path`` once in this process; its time and peak memory.

    ``warm``: first read a small CSV past the compiled reader's threshold, so that numba
    and the parser are loaded (as in a worker, which imports numba for the engine), and
    take the peak memory before reading the file as the baseline: the growth then
    counts the file's bytes and everything the read allocates.
    """
    from service.ingest import read_trajectory
    from service.ingest.text import FAST_MIN_BYTES

    if warm:
        small = path.with_name("small.csv")
        write_csv(small, 1.2 * FAST_MIN_BYTES / 1e6, seed=1)
        read_trajectory(small.read_bytes())
    baseline = peak_rss_mb()
    data = path.read_bytes()
    start = time.perf_counter()
    trajectory = read_trajectory(data)
    seconds = time.perf_counter() - start
    peak = peak_rss_mb()
    return {
        "warm": warm,
        "bytes": len(data),
        "seconds": seconds,
        "mb_per_s": len(data) / 1e6 / seconds,
        "peak_rss_mb": peak,
        "baseline_rss_mb": baseline,
        "growth_mb": peak - baseline,
        "samples": trajectory.n_samples,
        "dof": trajectory.n_dof,
    }


def run_child(path: Path, *, warm: bool) -> dict[str, float]:
    """One read in a fresh interpreter."""
    command = [sys.executable, "-m", "benchmarks.csv_read", "--child", str(path)]
    done = subprocess.run(
        [*command, *(["--warm"] if warm else [])], check=True, capture_output=True, text=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Generate, read ``--repeats`` times, print and return the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=100.0, help="size of the CSV (MB)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, help="also write the numbers here")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--warm", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        numbers = child(args.child, warm=args.warm)
        print(json.dumps(numbers))
        return numbers
    with tempfile.TemporaryDirectory(prefix="dmpseg-csv-") as tmp:
        path = Path(tmp) / "big.csv"
        rows = write_csv(path, args.mb)
        size = path.stat().st_size
        cold = [run_child(path, warm=False) for _ in range(args.repeats)]
        warm = [run_child(path, warm=True) for _ in range(args.repeats)]

    def median(runs: list[dict[str, float]], key: str) -> float:
        return statistics.median(r[key] for r in runs)

    mib = 1024 * 1024
    summary = {
        "file_mb": size / 1e6,
        "rows": rows,
        "samples": cold[0]["samples"],
        "cold_mb_per_s": median(cold, "mb_per_s"),
        "warm_mb_per_s": median(warm, "mb_per_s"),
        "cold_peak_rss_mb": median(cold, "peak_rss_mb"),
        "warm_baseline_rss_mb": median(warm, "baseline_rss_mb"),
        "warm_growth_mb": median(warm, "growth_mb"),
        "growth_over_file": median(warm, "growth_mb") * mib / size,
        "cold_peak_over_file": median(cold, "peak_rss_mb") * mib / size,
        "runs": cold + warm,
    }
    met = {True: "met", False: "NOT met"}
    fast = summary["cold_mb_per_s"] >= TARGET_MB_PER_S
    small = summary["growth_over_file"] <= TARGET_PEAK_RATIO
    print(f"CSV of {size / 1e6:.1f} MB, {rows} rows x 10 columns; medians of {args.repeats} reads")
    print(
        f"  speed, first read in a fresh process  {summary['cold_mb_per_s']:6.1f} MB/s  "
        f"(target >= {TARGET_MB_PER_S:g}: {met[fast]})"
    )
    print(f"  speed, numba and the parser loaded    {summary['warm_mb_per_s']:6.1f} MB/s")
    print(
        f"  memory of the read (file bytes + parse) {summary['warm_growth_mb']:6.1f} MiB "
        f"= {summary['growth_over_file']:.2f} x the file  (target <= {TARGET_PEAK_RATIO:g} x: "
        f"{met[small]})"
    )
    print(
        f"  peak of a fresh process (interpreter, numpy, numba, file, parse) "
        f"{summary['cold_peak_rss_mb']:6.1f} MiB = {summary['cold_peak_over_file']:.2f} x; "
        f"before the file: {summary['warm_baseline_rss_mb']:.1f} MiB with numba loaded"
    )
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
