"""Simulate a scene like the real AWR1843 case a and render it the way that figure was made.

    python -m experiments.realism [--frames 800] [--seed 0] [--out docs]

The real figure (``$ROTSIM_DATA/awr1843-rotating/case_a_heatm.jpg``) shows the mean ``|FFT|`` over
chirps in dB without the authors' per-chirp normalisation, near-range bins blanked. This script
simulates persons at (5 m, 0 deg), (7, 30), (9, 60), (11, 90), (13, 120) with the default radar
(beam and floor frozen from that figure), makes the ``magnitude`` map, renders it as a MATLAB
figure of the same pixel size, and writes ``docs/realism.png`` with the real figure beside it,
plus ``docs/realism.json`` with each person's contrast over the floor in both (the statistic of
:func:`experiments.floor_fit.contrast_db`, on the real map read back through its colour bar)
and the floor's range correlation (:func:`experiments.floor_fit.range_correlation`) of the
real figure, the simulated map and the simulated render read back like the real one.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from experiments.floor_fit import (  # noqa: E402
    PERSONS,
    data_dir,
    person_contrasts,
    range_correlation,
    real_map,
    simulate_case_a,
)
from rotsim.atomic import atomic_path, write_text  # noqa: E402
from rotsim.io.figure import read_figure, read_image  # noqa: E402
from rotsim.render import plot_extents, render_figure  # noqa: E402
from rotsim.signal import default_noise  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# a target-free part of case a's map, for the floor's range correlation
FLOOR_BAND = {"range_band": (15.0, 25.0), "angle_band": (140.0, 178.0)}


def floor_correlation(ds) -> dict[str, float]:
    return range_correlation(
        ds.range_m.values, ds.angle_deg.values, ds.intensity.values[0], **FLOOR_BAND
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=800)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "docs")
    args = ap.parse_args(argv)
    level = float(default_noise().excess_db)
    ds = simulate_case_a(level, args.seed, args.frames)
    args.out.mkdir(parents=True, exist_ok=True)
    sim_png = args.out / "realism_sim.png"
    render_figure(ds, sim_png, figsize=(884 / 96, 525 / 96), dpi=96, title="rotsim, like case (a)")
    r_ext, a_ext = plot_extents(ds)
    names = [f"{r:g} m, {a:g} deg" for r, a in PERSONS]
    report = {
        "frames": args.frames,
        "seed": args.seed,
        "excess_db": level,
        "simulated_contrast_db": dict(zip(names, person_contrasts(ds), strict=True)),
        "simulated_floor_range_correlation": floor_correlation(ds),
        "simulated_render_floor_range_correlation": floor_correlation(
            read_figure(sim_png, range_extent=r_ext, angle_extent=a_ext)
        ),
    }
    real_path = data_dir() / "awr1843-rotating" / "case_a_heatm.jpg"
    fig, axes = plt.subplots(1, 2, figsize=(15, 4.6), dpi=110)
    axes[1].imshow(plt.imread(sim_png))
    axes[1].set_title("rotsim: simulated, rendered as the real figure (magnitude mode, dB)")
    if real_path.is_file():
        axes[0].imshow(read_image(real_path))
        axes[0].set_title("real AWR1843 case a (shared/data, not redistributed)")
        real = real_map()
        report["real_contrast_db"] = dict(zip(names, person_contrasts(real), strict=True))
        report["real_floor_range_correlation"] = floor_correlation(real)
    else:
        axes[0].text(0.5, 0.5, f"real figure not found:\n{real_path}", ha="center")
        report["real_contrast_db"] = None
        report["real_floor_range_correlation"] = None
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    with atomic_path(args.out / "realism.png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    sim_png.unlink()
    write_text(args.out / "realism.json", json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
