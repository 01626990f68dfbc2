"""Benchmark: the expected map and its gradient against a straightforward numpy version, in one run.

    python benchmarks/bench_expected.py [--repeats 20]

A 6-target scene on the paper's configuration (800 frames x 138 bins, 114 of them live, in
reference mode). rotsim: :func:`rotsim.expected.expected_map` jitted, and the gradient of a
scalar misfit with respect to every target's range, angle and RCS (reverse mode). numpy: the
same formulas written out with numpy and scipy (geometry, radar equation, Gaussian beam, IF
high-pass, rectangular-window gain, Rice mean, leakage normalisation); its gradient by central
finite differences (2 maps per parameter), the way one would without autodiff. The leakage and
the floor (constants of the map) are taken from rotsim for both. The two maps are checked to
agree before any timing. Goals (2 CPU cores, after compilation): map < 5 ms, map and gradient
< 15 ms.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.special import i0e, i1e

from rotsim import config as cfgmod
from rotsim import echoes, expected, maps
from rotsim.constants import SPEED_OF_LIGHT
from rotsim.signal import Radar, noise_floor

TARGETS = np.array(
    [
        [6.94, 60.2, -8.1],
        [8.96, 90.2, -8.1],
        [12.98, 150.1, -8.1],
        [14.92, 0.0, -8.1],
        [18.93, 30.0, -8.1],
        [9.51, 119.9, -12.8],
    ]
)


def numpy_map(radar: Radar, theta: np.ndarray, consts: dict) -> np.ndarray:
    """The reference-mode expected map in plain numpy (point targets at antenna height)."""
    cfg = radar.config
    n, keep = cfg.samples, maps.REFERENCE_KEEP
    t = consts["times"]  # (frames,)
    phi = np.deg2rad(float(cfg.start_deg) + float(cfg.direction) * consts["speed"] * t)
    az_t = np.deg2rad(theta[:, 1])
    ground = theta[:, 0] + float(cfg.arm_m)
    px, py = ground * np.cos(az_t), ground * np.sin(az_t)
    ax = float(cfg.arm_m) * np.cos(phi)[:, None]
    ay = float(cfg.arm_m) * np.sin(phi)[:, None]
    dx, dy = px[None, :] - ax, py[None, :] - ay
    slant = np.hypot(dx, dy)
    off = np.angle(np.exp(1j * (np.arctan2(dy, dx) - phi[:, None])))
    gain = np.exp(-4 * np.log(2) * (off / np.deg2rad(consts["hpbw"])) ** 2)
    sigma = 10.0 ** (theta[:, 2] / 10.0)
    power = consts["peak"] * consts["lam"] ** 2 * sigma * gain**2 / ((4 * np.pi) ** 3 * slant**4)
    amp2 = power * consts["counts2"]
    f_beat = float(cfg.slope_hz_per_s) * 2.0 * slant / SPEED_OF_LIGHT
    h2 = np.ones_like(f_beat)
    for fc in consts["corners"]:
        if fc > 0:
            x2 = (f_beat / fc) ** 2
            h2 = h2 * x2 / (1.0 + x2)
    nu = f_beat * n / float(cfg.sample_rate_hz)
    bins = (np.arange(keep) + 1) % n
    x = nu[:, :, None] - bins[None, None, :]
    x = x - n * np.round(x / n)
    with np.errstate(invalid="ignore", divide="ignore"):
        g2 = np.where(np.abs(x) < 1e-6, n * n, np.sin(np.pi * x) ** 2 / np.sin(np.pi * x / n) ** 2)
    s = np.sum((amp2 * h2)[:, :, None] * g2, axis=1) + consts["leak"][bins][None, :]
    sigma2 = consts["sigma2"][bins][None, :]
    a = 0.5 * s / sigma2
    m1 = 0.5 * np.sqrt(np.pi * sigma2) * ((1 + 2 * a) * i0e(a) + 2 * a * i1e(a))
    m1 = m1 / consts["peak_leak"]
    m1[:, : maps.REFERENCE_ZERO] = 0.0
    return m1


def _time(fn, repeats: int) -> float:
    fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    radar = Radar()
    cfg = radar.config
    # the map's constants, shared by both sides
    consts = {
        "times": np.asarray(expected._frame_times(cfg), float),
        "speed": float(cfgmod.rotor_speed(cfg)),
        "hpbw": float(radar.beam.hpbw_az_deg),  # type: ignore[attr-defined]
        "peak": float(cfgmod.tx_power(cfg) * 10.0 ** ((cfg.tx_gain_dbi + cfg.rx_gain_dbi) / 10.0)),
        "lam": float(cfgmod.wavelength(cfg)),
        "counts2": float((echoes.volts_per_root_watt(cfg) * echoes.counts_per_volt(cfg)) ** 2),
        "corners": (float(cfg.hpf1_hz), float(cfg.hpf2_hz)),
        "leak": np.asarray(expected.leakage_power(radar, "rect"), float),
        "sigma2": float(cfg.samples) * np.asarray(noise_floor(radar), float),
        "peak_leak": float(expected.leakage_peak(radar)),
    }

    def rotsim_map(theta):
        t = expected.MapTargets(range_m=theta[:, 0], angle_deg=theta[:, 1], rcs_dbsm=theta[:, 2])
        return expected.expected_map(radar, t, mode="reference").mean

    data = np.asarray(rotsim_map(jnp.asarray(TARGETS)))
    f_map = jax.jit(rotsim_map)

    def loss(theta):
        return jnp.sum((f_map(theta) - data * 1.01) ** 2)

    f_grad = jax.jit(jax.value_and_grad(loss))
    th = jnp.asarray(TARGETS + np.array([0.03, 0.5, 0.5]))
    ours = np.asarray(f_map(th))
    theirs = numpy_map(radar, np.asarray(th, float), consts)
    live = ours > 0
    err = float(np.max(np.abs(ours[live] - theirs[live]) / ours[live]))
    if err > 1e-3:
        raise SystemExit(f"numpy and rotsim maps differ by {err:.2e} (relative): not comparable")

    def np_grad():
        base = np.asarray(th, float)
        for i in range(base.size):
            for sgn in (1, -1):
                p = base.copy().ravel()
                p[i] += sgn * 1e-4
                numpy_map(radar, p.reshape(base.shape), consts)

    t_map = _time(lambda: f_map(th).block_until_ready(), args.repeats)
    t_grad = _time(lambda: f_grad(th)[1].block_until_ready(), args.repeats)
    n_map = _time(
        lambda: numpy_map(radar, np.asarray(th, float), consts), max(3, args.repeats // 4)
    )
    n_grad = _time(np_grad, 2)
    print(
        f"expected map, 6 targets, {cfg.frames} x {maps.REFERENCE_KEEP} pixels "
        f"(maps agree to {err:.1e}); best of {args.repeats}, after compilation"
    )
    print(f"| {'':26s} | {'rotsim (JAX)':>12s} | {'numpy':>10s} | {'ratio':>7s} | goal |")
    print(f"|{'-' * 28}|{'-' * 14}|{'-' * 12}|{'-' * 9}|------|")
    for name, a, b, goal in (
        ("map", t_map, n_map, 5e-3),
        ("map + gradient (18 params)", t_grad, n_grad, 15e-3),
    ):
        verdict = "met" if a < goal else "missed"
        print(
            f"| {name:26s} | {a * 1e3:9.2f} ms | {b * 1e3:7.1f} ms | {b / a:6.1f}x "
            f"| < {goal * 1e3:.0f} ms: {verdict} |"
        )


if __name__ == "__main__":
    main()
