"""Benchmark: CA- and OS-CFAR on a full map against a straightforward numpy version, in one run.

    python benchmarks/bench_cfar.py [--repeats 5]

The map has the paper's reference-mode shape (800 angle rows x 138 range bins, their spacings
from the default configuration) and exponential power (square-law noise) with ten point targets.
The cells are :func:`estimators.cfar.detect_cfar`'s defaults (guard 0.4 m and 4 deg, training
1.2 m and 12 deg beyond it; OS thinned to at most 640 training cells, rank 0.75).

rotsim: :func:`estimators.cfar.cfar_2d` (separable box sums for CA, ``scipy.ndimage.rank_filter``
for OS). numpy: every cell's training cells gathered by ``sliding_window_view`` on the map
padded as the rank filter pads it, then the mean (CA) or ``np.partition``'s k-th smallest (OS),
in blocks of rows to bound the memory. Both use rotsim's alpha, so the thresholds must agree:
they are checked before any timing. Goal (2 CPU cores): OS-CFAR on the full map < 2 s.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from estimators import cfar
from rotsim import config as cfgmod
from rotsim import maps

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_expected import _time  # noqa: E402  (best of n, after one warm-up call)


def _padded(p: np.ndarray, ha: int, hr: int) -> np.ndarray:
    # scipy.ndimage's "reflect" (d c b a | a b c d | d c b a) is numpy's "symmetric"
    return np.pad(p, ((ha, ha), (hr, hr)), mode="symmetric")


def numpy_threshold(
    p: np.ndarray, fp: np.ndarray, method: str, alpha: float, k: int, block: int = 32
) -> np.ndarray:
    """Each cell's threshold from the training cells ``fp`` (a boolean footprint) about it."""
    ha, hr = fp.shape[0] // 2, fp.shape[1] // 2
    out = np.empty(p.shape)
    if method == "ca":
        # the CA-CFAR of cfar_2d treats cells beyond the map as missing, not reflected
        x = np.pad(p, ((ha, ha), (hr, hr)))
        w = np.pad(np.ones_like(p), ((ha, ha), (hr, hr)))
    else:
        x = _padded(p, ha, hr)
    for r0 in range(0, p.shape[0], block):
        r1 = min(r0 + block, p.shape[0])
        cells = sliding_window_view(x[r0 : r1 + 2 * ha], fp.shape)[..., fp]  # (rows, bins, n)
        if method == "ca":
            n = sliding_window_view(w[r0 : r1 + 2 * ha], fp.shape)[..., fp].sum(axis=-1)
            n_int = n.astype(int)
            alphas = cfar.alpha_ca(np.unique(n_int), PFA)
            scale = alphas[np.searchsorted(np.unique(n_int), n_int)]
            out[r0:r1] = scale * cells.sum(axis=-1) / n
        else:
            out[r0:r1] = alpha * np.partition(cells, k - 1, axis=-1)[..., k - 1]
    return out


PFA = 1e-4


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    cfg = cfgmod.RadarConfig()
    rng_m, ang = maps.reference_axes(cfg)
    da = float(np.median(np.abs(np.diff(ang))))
    dr = float(np.median(np.abs(np.diff(rng_m))))
    guard = (cfar._cells(4.0, da, at_least_one=False), cfar._cells(0.4, dr, at_least_one=False))
    train = (cfar._cells(12.0, da, at_least_one=True), cfar._cells(1.2, dr, at_least_one=True))
    gen = np.random.default_rng(0)
    p = gen.exponential(size=(ang.size, rng_m.size))
    for i, j in zip(gen.integers(0, ang.size, 10), gen.integers(0, rng_m.size, 10), strict=True):
        p[max(i - 8, 0) : i + 8, j] += 300.0  # a point target's beam in angle

    fp_ca = cfar._annulus(guard, train)
    fp_os = cfar._os_footprint(guard, train, 640)
    n = int(fp_os.sum())
    k = min(max(int(math.floor(0.75 * n + 0.5)), 1), n)
    alpha = cfar.alpha_os(n, k, PFA)
    rows = []
    for method, fp in (("ca", fp_ca), ("os", fp_os)):
        _, thr = cfar.cfar_2d(p, method=method, guard=guard, train=train, pfa=PFA)
        ref = numpy_threshold(p, fp, method, alpha, k)
        err = float(np.max(np.abs(thr - ref) / ref))
        if not err < 1e-9:
            raise SystemExit(f"{method}: thresholds differ from numpy's by {err:.2e} (relative)")
        t_r = _time(
            lambda m=method: cfar.cfar_2d(p, method=m, guard=guard, train=train, pfa=PFA),
            args.repeats,
        )
        t_n = _time(lambda m=method, f=fp: numpy_threshold(p, f, m, alpha, k), 1)
        rows.append((method, int(fp.sum()), err, t_r, t_n))

    print(
        f"CFAR on a {ang.size} x {rng_m.size} map, guard {guard}, train {train} cells (angle, "
        f"range); best of {args.repeats} (numpy: of 1)"
    )
    head = ("", "cells", "agree", "rotsim", "numpy")
    print("| {:8s} | {:>5s} | {:>7s} | {:>9s} | {:>9s} | ratio | goal |".format(*head))
    print(f"|{'-' * 10}|{'-' * 7}|{'-' * 9}|{'-' * 11}|{'-' * 11}|-------|------|")
    for method, cells, err, t_r, t_n in rows:
        goal = "< 2 s: " + ("met" if t_r < 2.0 else "missed") if method == "os" else ""
        print(
            f"| {method.upper() + '-CFAR':8s} | {cells:5d} | {err:7.1e} | {t_r * 1e3:6.0f} ms "
            f"| {t_n * 1e3:6.0f} ms | {t_n / t_r:4.1f}x | {goal} |"
        )


if __name__ == "__main__":
    main()
