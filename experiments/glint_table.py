"""The glint table: quantiles of a body's azimuth shift where the beam bounds it.

    python -m experiments.glint_table [--draws 4000] [--out rotsim/data/glint_table.json]

For each arm phase rate ``rho`` (:func:`rotsim.glint.shift_quantiles`, geometric grid from
0.02 to 4) the :data:`rotsim.glint.LEVELS` quantiles of ``|shift| / (2 rho w)`` over
``--draws`` Monte Carlo bodies, with keys ``fold_in(fold_in(key(0), TABLE_TAG), row)``, then
``fold_in(., draw)`` per body. :func:`rotsim.glint.interval_halfwidth` reads the table (with
``beam_sigma``); the test suite recomputes one row and compares it bit for bit. Written
atomically (temporary file, then rename).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import numpy as np

from rotsim import glint
from rotsim.atomic import atomic_path

TABLE_TAG = 0x611A
RHO = np.geomspace(0.02, 4.0, 24)
OUT = Path(__file__).resolve().parents[1] / "rotsim" / "data" / "glint_table.json"


def row_key(row: int) -> jax.Array:
    return jax.random.fold_in(jax.random.fold_in(jax.random.key(0), TABLE_TAG), row)


def build(draws: int) -> dict:
    if draws < 100:
        raise ValueError(f"draws is {draws}, expected at least 100 (the table's tails)")
    rows = [glint.shift_quantiles(float(r), row_key(i), draws=draws) for i, r in enumerate(RHO)]
    return {
        "command": "python -m experiments.glint_table",
        "draws": draws,
        "scatterers": 32,
        "levels": glint.LEVELS,
        "rho": [float(r) for r in RHO],
        "abs_shift_over_2rho": [[float(f"{v:.6g}") for v in q] for q in rows],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description="the saturated glint table")
    ap.add_argument("--draws", type=int, default=4000)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    table = build(a.draws)
    with atomic_path(a.out) as tmp:
        tmp.write_text(json.dumps(table) + "\n")
    for r, q in zip(table["rho"], table["abs_shift_over_2rho"], strict=True):
        print(f"rho {r:7.4f}: median {q[len(q) // 2]:.3f}, 90% {np.quantile(q, 0.9):.3f}")


if __name__ == "__main__":
    main()
