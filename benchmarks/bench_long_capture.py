"""Benchmark: long captures. ``rotsim process`` against a numpy script, on 800, 2,500 and 10,000
frames of a 4-Rx capture (256 samples, 128 chirps: 524,288 bytes a frame, 5.2 GB at 10,000).

    python benchmarks/bench_long_capture.py [--frames 800 2500 10000] [--chunk 25]
        [--dir FOLDER] [--out results/bench]

Each capture is generated here (random int16 words, seeded) in ``--dir`` (default: a temporary
folder) and removed after its runs. Both sides run as their own process, timed from outside and
measured by ``wait4`` for their own peak memory (max RSS):

  rotsim   ``rotsim process CAPTURE --out map.nc --quiet`` (the compilation cache warmed by one
           untimed run on the shortest capture first)
  numpy    a python process that reads the capture by ``numpy.memmap`` in the same chunks, makes
           the same reference map with numpy and saves it (``benchmarks/numpy_baseline.py``)

Goals (2 CPU cores): rotsim's peak RSS under 1.5 GB at every length, and its time linear in the
frames: the marginal seconds per frame from 2,500 to 10,000 frames at most 1.2x those from 800
to 2,500. Prints a table (frames, seconds, peak RSS, numpy's, the speed-up) and writes it as CSV.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SAMPLES, CHIRPS, RX = 256, 128, 4
FRAME_NBYTES = SAMPLES * CHIRPS * RX * 4
RSS_GOAL_MB = 1536.0
LINEAR_GOAL = 1.2

NUMPY_PROCESS = """
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, {here!r})
import numpy_baseline as nb

parts = nb.read_chunks(Path({capture!r}), samples=256, chirps=128, rx=4, chunk={chunk})
np.save({out!r}, np.concatenate([nb.reference_profiles(x) for x in parts]))
"""


def make_capture(path: Path, frames: int, seed: int = 0) -> None:
    """``frames`` frames of random ADC words, written block by block (bounded memory)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    words = FRAME_NBYTES // 2
    block = 50
    with open(path, "wb") as f:
        for start in range(0, frames, block):
            n = min(block, frames - start)
            f.write(rng.integers(-2000, 2000, n * words, dtype=np.int16).tobytes())


def run(cmd: list[str], env: dict[str, str], err: Path) -> dict:
    """Wall seconds and the child's own peak RSS (MB)."""
    with open(err, "wb") as stderr:
        t = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=stderr, cwd=REPO)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f"{' '.join(cmd[:5])} failed: {err.read_text()[-2000:]}")
    return {"seconds": seconds, "rss_mb": usage.ru_maxrss / 1024.0}


def rotsim_cmd(capture: Path, out: Path, chunk: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "experiments.cli",
        "process",
        str(capture),
        "--out",
        str(out),
        "--chunk",
        str(chunk),
        "--quiet",
    ]


def numpy_cmd(capture: Path, out: Path, chunk: int) -> list[str]:
    code = NUMPY_PROCESS.format(here=str(HERE), capture=str(capture), chunk=chunk, out=str(out))
    return [sys.executable, "-c", code]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[800, 2500, 10000])
    ap.add_argument("--chunk", type=int, default=25)
    ap.add_argument("--dir", type=Path, help="where the captures are generated")
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    args = ap.parse_args()
    sizes = sorted(set(args.frames))
    if len(sizes) < 3 or sizes[0] <= 0:
        ap.error(f"--frames needs three or more positive lengths, got {args.frames}")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        folder = Path(tmp)
        env = {**os.environ, "ROTSIM_JAX_CACHE": str(folder / "jax-cache"), "MPLBACKEND": "Agg"}
        for k, frames in enumerate(sizes):
            capture = folder / "adc_data.bin"
            t = time.perf_counter()
            make_capture(capture, frames)
            made = time.perf_counter() - t
            if k == 0:  # warm the compilation cache, untimed
                run(rotsim_cmd(capture, folder / "warm.nc", args.chunk), env, folder / "w.err")
            ours = run(rotsim_cmd(capture, folder / "map.nc", args.chunk), env, folder / "r.err")
            theirs = run(numpy_cmd(capture, folder / "map.npy", args.chunk), env, folder / "n.err")
            rows.append(
                {
                    "frames": frames,
                    "gigabytes": round(frames * FRAME_NBYTES / 1e9, 3),
                    "rotsim_s": round(ours["seconds"], 2),
                    "rotsim_peak_rss_mb": round(ours["rss_mb"], 1),
                    "numpy_s": round(theirs["seconds"], 2),
                    "numpy_peak_rss_mb": round(theirs["rss_mb"], 1),
                    "speedup": round(theirs["seconds"] / ours["seconds"], 2),
                    "generate_s": round(made, 1),
                }
            )
            capture.unlink()
            print(rows[-1], flush=True)

    print(
        f"\nCPU: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"chunk {args.chunk}; {FRAME_NBYTES} bytes a frame"
    )
    head = (
        f"{'frames':>7s} {'GB':>6s} {'rotsim s':>9s} {'peak MB':>8s} "
        f"{'numpy s':>8s} {'peak MB':>8s} {'speed-up':>8s}"
    )
    print(head)
    for r in rows:
        print(
            f"{r['frames']:7d} {r['gigabytes']:6.2f} {r['rotsim_s']:9.2f} "
            f"{r['rotsim_peak_rss_mb']:8.0f} {r['numpy_s']:8.2f} {r['numpy_peak_rss_mb']:8.0f} "
            f"{r['speedup']:7.2f}x"
        )
    peak = max(r["rotsim_peak_rss_mb"] for r in rows)
    (a, b, c) = rows[0], rows[len(rows) // 2], rows[-1]
    early = (b["rotsim_s"] - a["rotsim_s"]) / (b["frames"] - a["frames"])
    late = (c["rotsim_s"] - b["rotsim_s"]) / (c["frames"] - b["frames"])
    growth = late / early
    print(
        f"peak RSS: {peak:.0f} MB "
        f"(goal < {RSS_GOAL_MB:.0f} MB: {'met' if peak < RSS_GOAL_MB else 'MISSED'})"
    )
    print(
        f"marginal time per frame: {1e3 * early:.2f} ms ({a['frames']}-{b['frames']}), "
        f"{1e3 * late:.2f} ms ({b['frames']}-{c['frames']}); ratio {growth:.2f} "
        f"(goal linear, <= {LINEAR_GOAL}: {'met' if growth <= LINEAR_GOAL else 'MISSED'})"
    )
    with open(args.out / "bench_long_capture.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    provenance(args.out / "bench_long_capture.txt")
    return 0


def provenance(path: Path) -> None:
    """Beside the table: the commit, date, CPU and command that made it."""
    import datetime

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        commit = "unknown"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = " ".join(["python", *sys.argv])
    path.write_text(
        f"commit {commit}\ndate {when}\ncpu {cpu}, {os.cpu_count()} cores\ncommand {command}\n"
    )


if __name__ == "__main__":
    raise SystemExit(main())
