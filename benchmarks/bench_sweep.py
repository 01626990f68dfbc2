"""Benchmark: sweep throughput, locally and on 2 Dask workers, and the map-domain draw against a
straightforward numpy loop, in one run.

    python benchmarks/bench_sweep.py [--seeds 6] [--out results/bench_sweep]

1. The map draw: :func:`rotsim.mapsim.simulate_map` (jitted, chirps' exact statistics) against
   the same draw written as a numpy loop over receivers and frames (numpy's generator, the
   same expected signal power and noise per bin), on the paper's configuration (800 frames x
   128 chirps x 138 bins x 4 receivers: 56 million complex draws). The two maps' means are
   checked to agree first.
   And four seeds' draws of one point as a loop of the jitted draw against one ``jax.vmap``
   over the seeds' keys (the same draws to float rounding; not the same bits).
2. Sweep points per minute: a grid of 2 RCS values x ``--seeds`` seeds of one target on the
   paper's configuration with the fit, batches of 2 seeds, run into an empty folder (a) in a
   fresh process and (b) on a fresh 2-worker ``LocalCluster``, both timed from the start of
   their processes. A first run fills JAX's persistent compilation cache, so both load
   compiled code (each still traces the functions once per process).

Prints a table of times and ratios (numpy or local over rotsim or Dask), and writes it as CSV.
On a GPU machine the same script measures the GPU (JAX picks it).
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from experiments import sweep
from rotsim import expected, jaxcache, mapsim
from rotsim.signal import Radar, no_clutter

GRID = """
[sweep]
seeds = {seeds}
estimators = ["fit"]
batch = 2

[[target]]
kind = "map"
range_m = 9.1
angle_deg = 60.0
rcs_dbsm = [-10.0, 0.0]
"""


def numpy_draw(radar: Radar, targets: expected.MapTargets, seed: int) -> np.ndarray:
    """The chirp-exact reference-mode draw as a plain numpy loop."""
    from rotsim import maps

    cfg = radar.config
    power = np.asarray(expected.signal_power(radar, targets, mode="reference"), dtype=float)
    amp = np.sqrt(power)
    half = np.sqrt(0.5 * np.asarray(expected.noise_power_per_bin(radar, mode="reference")))
    peak = float(expected.leakage_peak(radar))
    rng = np.random.default_rng(seed)
    out = np.zeros((cfg.rx, *amp.shape))
    for r in range(cfg.rx):
        for f in range(cfg.frames):
            z = rng.standard_normal((2, cfg.chirps, amp.shape[1]), dtype=np.float32)
            re, im = amp[f] + half * z[0], half * z[1]
            out[r, f] = np.mean(np.sqrt(re * re + im * im), axis=0) / peak
    out[..., : maps.REFERENCE_ZERO] = 0.0
    return out


def bench_draw(repeats: int) -> tuple[float, float]:
    radar = Radar(clutter=no_clutter())
    t = expected.MapTargets(range_m=[9.1, 13.3], angle_deg=[30.0, 70.0], rcs_dbsm=-8.1)
    a = mapsim.simulate_map(radar, t, jax.random.key(0)).intensity.values  # compile
    b = numpy_draw(radar, t, 0)
    m = expected.expected_map(radar, t).mean
    live = np.asarray(m) > 0
    for x in (a, b):  # both draw the model: their means agree to well under a percent
        assert abs(x.mean(0)[live].mean() / np.asarray(m)[live].mean() - 1) < 0.01
    t0 = time.perf_counter()
    for k in range(repeats):
        _ = mapsim.simulate_map(radar, t, jax.random.key(k + 1)).intensity.values
    jx = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    numpy_draw(radar, t, 1)
    npy = time.perf_counter() - t0
    return npy, jx


def bench_vmap(seeds: int = 4) -> tuple[float, float]:
    """The map draws of ``seeds`` seeds of one point: a loop of jitted draws against one
    vmapped draw over the seeds' keys (what batching same-shaped points would do)."""
    radar = Radar(clutter=no_clutter())
    t = expected.MapTargets(range_m=[9.1, 13.3], angle_deg=[30.0, 70.0], rcs_dbsm=-8.1)
    scat = expected.scatterers(radar.config, t)
    keys = jax.random.split(jax.random.key(5), seeds)

    def one(k):
        return mapsim._draw(radar, scat, None, k, "reference", "hann", "chirps")

    batched = jax.jit(jax.vmap(one))
    loop = [one(k) for k in keys]  # compile both
    jax.block_until_ready((loop, batched(keys)))
    # the same draws, but not the same bits: XLA fuses the batched chirp means differently,
    # so a vmapped batch would make a point's map depend on its batch
    diff = float(np.max(np.abs(np.asarray(loop[1]) - np.asarray(batched(keys)[1]))))
    assert diff < 1e-5 * float(np.max(np.abs(np.asarray(loop[1])))), diff
    print(f"vmap against the loop: largest difference {diff:.3g} (same draws, other rounding)")
    t0 = time.perf_counter()
    jax.block_until_ready([one(k) for k in keys])
    t_loop = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(batched(keys))
    t_vmap = time.perf_counter() - t0
    return t_loop, t_vmap


def bench_sweep(seeds: int, root: Path) -> tuple[float, float, int]:
    grid = root / "grid.toml"
    grid.write_text(GRID.format(seeds=seeds))
    sweep.run(grid, root / "warm", progress=False)  # fills the compilation cache
    # the local run in a fresh process too: both sides trace the functions again and load the
    # compiled code from the persistent cache (this process has it all in memory already)
    code = (
        "from rotsim import jaxcache; from experiments import sweep; jaxcache.enable(); "
        f"sweep.run({str(grid)!r}, {str(root / 'local')!r}, progress=False)"
    )
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    local = time.perf_counter() - t0
    info = {"points": len(sweep.load_grid(grid).points())}
    t0 = time.perf_counter()
    sweep.run(grid, root / "dask", workers=2, progress=False)
    dask = time.perf_counter() - t0
    return local, dask, info["points"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/bench_sweep"))
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    import os

    os.environ.setdefault("ROTSIM_JAX_CACHE", str(root / "jax-cache"))
    jaxcache.enable()
    try:
        npy, jx = bench_draw(args.repeats)
        t_loop, t_vmap = bench_vmap()
        local, dask, n = bench_sweep(args.seeds, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    rows = [
        ("map draw, paper config (s)", npy, jx, npy / jx, "numpy loop / rotsim"),
        ("4 seeds' draws (s)", t_loop, t_vmap, t_loop / t_vmap, "jit loop / vmap"),
        (f"sweep of {n} fit points (s)", local, dask, local / dask, "local / 2 Dask workers"),
        ("points per minute", 60 * n / local, 60 * n / dask, local / dask, "Dask / local"),
    ]
    print(f"device: {jax.devices()[0].platform}, {os.cpu_count()} CPU cores visible")
    print(f"{'':32s} {'baseline':>10s} {'rotsim':>10s} {'ratio':>7s}  baseline vs")
    for name, a, b, r, what in rows:
        print(f"{name:32s} {a:10.2f} {b:10.2f} {r:7.2f}  {what}")
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "bench_sweep.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["measure", "baseline", "rotsim", "ratio", "baseline_vs"])
        w.writerows(rows)


if __name__ == "__main__":
    main()
