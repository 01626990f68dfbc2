"""An independent numpy re-implementation of rotsim's IF simulator, for the tests and the
benchmarks.

It re-implements, independently of rotsim's JAX code, the per-frame IF synthesis (point
scatterers with an exact per-chirp beat tone, the IF high-pass chain, ground clutter from the
same sweep-level field, leakage, the noise-like floor shaped per range bin, ADC), taking its
numbers from rotsim's configuration and sweep draws, so the two do the same work: the tests
compare a frame of both, and ``benchmarks/numpy_baseline.py`` times it as the numpy baseline.
"""

from __future__ import annotations

import numpy as np

C = 299_792_458.0


def _f(x) -> float:
    return float(np.asarray(x))


class NumpySim:
    """Numpy IF simulator for one sweep, from a rotsim Radar, scatterers and their draws."""

    def __init__(self, radar, draws, seed: int = 0):
        cfg = radar.config
        self.cfg = cfg
        self.f0, self.s = _f(cfg.f0_hz), _f(cfg.slope_hz_per_s)
        self.fs, self.t0 = _f(cfg.sample_rate_hz), _f(cfg.adc_start_s)
        self.tc = _f(cfg.idle_s) + _f(cfg.ramp_end_s)
        self.tf = _f(cfg.frame_period_s)
        self.speed = np.deg2rad(_f(cfg.fov_deg) / (cfg.frames * self.tf)) * cfg.direction
        self.start = np.deg2rad(_f(cfg.start_deg))
        self.arm, self.height = _f(cfg.arm_m), _f(cfg.height_m)
        self.lam = C / self.f0
        spacing = _f(cfg.rx_spacing_m)
        self.d = 0.5 * self.lam if np.isnan(spacing) else spacing
        self.hpbw_az = np.deg2rad(_f(radar.beam.hpbw_az_deg))
        self.hpbw_el = np.deg2rad(_f(radar.beam.hpbw_el_deg))
        self.peak = (
            1e-3
            * 10 ** (_f(cfg.tx_power_dbm) / 10)
            * 10 ** ((_f(cfg.tx_gain_dbi) + _f(cfg.rx_gain_dbi)) / 10)
        )
        self.v_per_rw = np.sqrt(_f(cfg.impedance_ohm)) * 10 ** (_f(cfg.if_gain_db) / 20)
        self.cpv = 2.0 ** (cfg.adc_bits - 1) / _f(cfg.adc_full_scale_v)
        scat = draws.scatterers
        self.pos = np.asarray(scat.pos, np.float64)
        self.vel = np.asarray(scat.vel, np.float64)
        self.rcs = np.asarray(scat.rcs_m2, np.float64)  # isotropic scatterers only
        self.gain = np.asarray(draws.gain, np.complex128)
        self.clutter = np.asarray(draws.clutter, np.complex64)
        self.angles = self.clutter.shape[0]
        self.floor = np.asarray(draws.floor, np.float64)
        self.hpf = (_f(cfg.hpf1_hz), _f(cfg.hpf2_hz))
        lp = 1e-3 * 10 ** (_f(radar.leakage.power_dbm) / 10)
        tau_l = 2 * _f(radar.leakage.range_m) / C
        t = self.t0 + np.arange(cfg.samples) / self.fs
        self.leak = (
            self.h(self.s * tau_l)
            * np.sqrt(lp)
            * self.v_per_rw
            * self.cpv
            * np.exp(2j * np.pi * (self.f0 * tau_l + self.s * tau_l * t - 0.5 * self.s * tau_l**2))
        ).astype(np.complex64)
        self.rng = np.random.default_rng(seed)

    def h(self, f):
        """The IF high-pass chain: two first-order stages."""
        out = np.ones_like(np.asarray(f, dtype=np.complex128))
        for fc in self.hpf:
            if fc > 0:
                out = out * (1j * f / fc) / (1 + 1j * f / fc)
        return out

    def _gauss(self, az, el):
        return np.exp(-4 * np.log(2) * ((az / self.hpbw_az) ** 2 + (el / self.hpbw_el) ** 2))

    def frame(self, f: int, *, noise: bool = True, adc: bool = True) -> np.ndarray:
        cfg = self.cfg
        tm = f * self.tf + np.arange(cfg.chirps) * self.tc  # (m,)
        phi = self.start + self.speed * tm
        ant = np.stack(
            [self.arm * np.cos(phi), self.arm * np.sin(phi), np.full_like(phi, self.height)], -1
        )
        p = self.pos[None] + tm[:, None, None] * self.vel[None]  # (m, k, 3)
        dv = p - ant[:, None, :]
        ground = np.hypot(dv[..., 0], dv[..., 1])
        r = np.sqrt(ground**2 + dv[..., 2] ** 2)
        az = (np.arctan2(dv[..., 1], dv[..., 0]) - phi[:, None] + np.pi) % (2 * np.pi) - np.pi
        el = np.arctan2(dv[..., 2], ground)
        g = self._gauss(az, el)
        pr = self.peak * self.lam**2 * self.rcs * g * g / ((4 * np.pi) ** 3 * r**4)
        tau = 2 * r / C
        amp = np.sqrt(pr) * self.v_per_rw * self.cpv * self.gain * self.h(self.s * tau)  # (m, k)
        n = np.arange(cfg.samples) / self.fs
        t = self.t0 + n
        # exact per chirp: f0 tau + S tau t - S tau^2 / 2 (float64 phases, complex64 result)
        ph = (self.f0 * tau - 0.5 * self.s * tau**2)[..., None] + self.s * tau[..., None] * t
        tone = (amp[..., None] * np.exp(2j * np.pi * (ph % 1.0))).astype(np.complex64)  # (m,k,n)
        rxph = np.exp(
            -1j * 2 * np.pi / self.lam * self.d * np.arange(cfg.rx) * np.sin(az)[..., None]
        )
        sig = np.einsum("mkn,mkr->mrn", tone, rxph.astype(np.complex64))
        # clutter: the same static field, azimuth-weighted at the frame's middle boresight
        phim = self.start + self.speed * (f * self.tf + 0.5 * (cfg.chirps - 1) * self.tc)
        grid = np.arange(self.angles) * 2 * np.pi / self.angles
        off = (grid - phim + np.pi) % (2 * np.pi) - np.pi
        k = 2 * np.pi / self.lam
        w = self._gauss(off, 0.0) * np.exp(
            1j
            * (
                2 * k * self.arm * np.cos(off)
                - k * self.d * np.arange(cfg.rx)[:, None] * np.sin(off)
            )
        )
        prof = w.astype(np.complex64) @ self.clutter
        prof = prof * self.h(np.arange(2 * cfg.samples) * self.fs / (2 * cfg.samples))
        cl = np.fft.ifft(prof, n=2 * cfg.samples, axis=-1)[:, : cfg.samples] * (2 * cfg.samples)
        sig = sig + cl[None].astype(np.complex64) + self.leak
        if noise:
            z = self.rng.standard_normal((2, cfg.chirps, cfg.rx, cfg.samples), dtype=np.float32)
            spec = (z[0] + 1j * z[1]) * np.sqrt(0.5 * cfg.samples * self.floor).astype(np.float32)
            sig = sig + np.fft.ifft(spec, axis=-1).astype(np.complex64)
        if not adc:
            return sig.astype(np.complex64)
        top = 2.0 ** (cfg.adc_bits - 1)
        return (
            np.clip(np.rint(sig.real), -top, top - 1)
            + 1j * np.clip(np.rint(sig.imag), -top, top - 1)
        ).astype(np.complex64)

    def draws_only(self, f: int) -> np.ndarray:
        cfg = self.cfg
        return self.rng.standard_normal((2, cfg.chirps, cfg.rx, cfg.samples), dtype=np.float32)
