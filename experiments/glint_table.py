"""The glint tables: quantiles of a body's azimuth shift where the beam bounds it, and where
the body is partly resolved in range.

    python -m experiments.glint_table [--draws 4000] [--table flat|depth|both]
                                      [--out rotsim/data/glint_table.json]
                                      [--depth-out rotsim/data/glint_depth_table.json]

Flat table: for each arm phase rate ``rho`` (:func:`rotsim.glint.shift_quantiles`, geometric
grid from 0.02 to 4) the ``rotsim.glint.LEVELS`` quantiles of ``|shift| / (2 rho w)`` over
``--draws`` Monte Carlo bodies, with keys ``fold_in(fold_in(key(0), TABLE_TAG), row)``, then
``fold_in(., draw)`` per body. Depth table: the same for bodies of each RMS depth of
``rotsim.glint.DEPTHS`` (range bins) and each window of ``rotsim.glint.DEPTH_WINDOWS``,
``rotsim.glint.DEPTH_LEVELS`` quantiles a row, keys from :func:`depth_row_key`.
:func:`rotsim.glint.interval_halfwidth` reads both (with ``beam_sigma``; ``depth``); the test
suite recomputes one row of each and compares it. Each is written atomically (temporary file,
then rename). The depth table's Monte Carlo takes tens of minutes on a laptop CPU.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import numpy as np

from rotsim import glint
from rotsim.atomic import write_text

TABLE_TAG = 0x611A
DEPTH_TAG = 0x611B
RHO = np.geomspace(0.02, 4.0, 24)
DATA = Path(__file__).resolve().parents[1] / "rotsim" / "data"
OUT = DATA / "glint_table.json"
DEPTH_OUT = DATA / "glint_depth_table.json"


def row_key(row: int) -> jax.Array:
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(0), TABLE_TAG), row)


def depth_row_key(window: int, depth: int, row: int) -> jax.Array:
    """The key of the depth table's row ``row`` (rho) at depth ``depth`` and window ``window``
    (indices into ``RHO``, ``rotsim.glint.DEPTHS``, ``rotsim.glint.DEPTH_WINDOWS``)."""
    block = window * len(glint.DEPTHS) + depth
    key = jax.random.fold_in(jax.random.fold_in(jax.random.key(0), DEPTH_TAG), block)
    return jax.random.fold_in(key, row)


def _rounded(q: np.ndarray) -> list[float]:
    return [float(f"{v:.6g}") for v in q]


def _check_draws(draws: int) -> None:
    if draws < 100:
        raise ValueError(f"draws is {draws}, expected at least 100 (the table's tails)")


def build(draws: int) -> dict:
    _check_draws(draws)
    rows = [glint.shift_quantiles(float(r), row_key(i), draws=draws) for i, r in enumerate(RHO)]
    return {
        "command": "python -m experiments.glint_table",
        "draws": draws,
        "scatterers": 32,
        "levels": glint.LEVELS,
        "rho": [float(r) for r in RHO],
        "abs_shift_over_2rho": [_rounded(q) for q in rows],
    }


def depth_row(window: int, depth: int, row: int, draws: int) -> np.ndarray:
    """One row of the depth table, as ``build_depth`` computes it."""
    return glint.shift_quantiles(
        float(RHO[row]),
        depth_row_key(window, depth, row),
        depth=glint.DEPTHS[depth],
        window=glint.DEPTH_WINDOWS[window],
        draws=draws,
        levels=glint.DEPTH_LEVELS,
    )


def build_depth(draws: int) -> dict:
    _check_draws(draws)
    table = {
        name: [
            [_rounded(depth_row(w, j, i, draws)) for i in range(RHO.size)]
            for j in range(len(glint.DEPTHS))
        ]
        for w, name in enumerate(glint.DEPTH_WINDOWS)
    }
    return {
        "command": "python -m experiments.glint_table --table depth",
        "draws": draws,
        "scatterers": 32,
        "levels": glint.DEPTH_LEVELS,
        "samples": glint.SAMPLES,
        "range_window_bins": glint.RANGE_WINDOW,
        "rho": [float(r) for r in RHO],
        "depth": list(glint.DEPTHS),
        "abs_shift_over_2rho": table,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description="the glint tables")
    ap.add_argument("--draws", type=int, default=4000)
    ap.add_argument("--table", choices=("flat", "depth", "both"), default="both")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--depth-out", type=Path, default=DEPTH_OUT)
    a = ap.parse_args()
    if a.table in ("flat", "both"):
        table = build(a.draws)
        write_text(a.out, json.dumps(table) + "\n")
        for r, q in zip(table["rho"], table["abs_shift_over_2rho"], strict=True):
            print(f"rho {r:7.4f}: median {q[len(q) // 2]:.3f}, 90% {np.quantile(q, 0.9):.3f}")
    if a.table in ("depth", "both"):
        table = build_depth(a.draws)
        write_text(a.depth_out, json.dumps(table) + "\n")
        for name, cube in table["abs_shift_over_2rho"].items():
            for depth, rows in zip(table["depth"], cube, strict=True):
                q90 = [float(np.quantile(q, 0.9)) for q in rows[::6]]
                print(f"{name} depth {depth:4.2f} bin: 90% at rho {table['rho'][::6]}: {q90}")


if __name__ == "__main__":
    main()
