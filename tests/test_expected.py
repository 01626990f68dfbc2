"""The expected map against the IF simulator, numpy's FFT, Monte Carlo and finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import no_clutter_radar

from rotsim import config as rcfg
from rotsim import expected, maps, signal
from rotsim.config import RadarConfig
from rotsim.targets import PointTarget, scene_scatterers


def test_window_transform_is_the_fft_of_a_windowed_tone():
    n = 64
    nu = 10.37
    tone = np.exp(2j * np.pi * nu * np.arange(n) / n)
    for name in expected.WINDOW_COEFS:
        w = maps.window(name, n)
        # bin k of sum_m w[m] tone[m] exp(-2 pi i k m / n)
        fft = np.fft.fft(w * tone)
        model = np.asarray(expected.window_transform(name, n, nu - jnp.arange(n)))
        np.testing.assert_allclose(model, fft, atol=2e-4 * np.abs(fft).max(), err_msg=name)


def test_rect_gain_fast_path_matches_the_complex_kernel_at_and_near_a_peak():
    n = 256
    nu = jnp.concatenate(
        [jnp.linspace(-3.0, 3.0, 601), jnp.array([0.0, 1e-4, 0.00099, 0.00101, 0.049])]
    )
    fast = np.asarray(expected.window_gain2("rect", n, nu))
    full = np.abs(np.asarray(expected.window_transform("rect", n, nu))) ** 2
    np.testing.assert_allclose(fast, full, atol=1e-6 * n * n)


def _tone_power_by_kernel(cfg, amplitude, delay, bins):
    """tone_power written per grid element: the rectangular kernel at nu - bin."""
    f_beat = cfg.slope_hz_per_s * delay
    h = rcfg.if_response(cfg, f_beat)
    a2 = amplitude**2 * (h.real**2 + h.imag**2)
    nu = f_beat * cfg.samples / cfg.sample_rate_hz
    return jnp.sum(
        a2[..., None] * expected.window_gain2("rect", cfg.samples, nu[..., None] - bins), -2
    )


def test_rect_tone_power_and_its_derivatives_match_the_kernel_per_element(x64):
    """The tone power's angle-addition form and its written-out JVP against the kernel
    evaluated at every (tone, bin), tones on, beside and between bins, at the Taylor switch
    and beside bin n (the wrap): values, forward and reverse derivatives."""
    cfg = RadarConfig()
    n = cfg.samples
    nu = jnp.array(
        [
            [3.0, 3.0 + 1e-4, 7.0 + 0.99e-3, 7.0 + 1.01e-3, 40.37, 99.5],
            [n - 1e-4, n - 0.5, 0.2, 12.0 - 3e-3, 128.0, 60.75],
        ]
    )
    delay = nu * cfg.sample_rate_hz / cfg.samples / cfg.slope_hz_per_s
    amp = jnp.linspace(0.5, 2.0, nu.size).reshape(nu.shape)
    bins = jnp.arange(n)

    def ours(a, d):
        return expected.tone_power(cfg, a, d, "rect", bins)

    def ref(a, d):
        return _tone_power_by_kernel(cfg, a, d, bins)

    np.testing.assert_allclose(
        np.asarray(ours(amp, delay)), np.asarray(ref(amp, delay)), rtol=1e-10
    )
    tangent = (
        jnp.cos(jnp.arange(nu.size)).reshape(nu.shape),
        1e-12 * jnp.sin(jnp.arange(nu.size)).reshape(nu.shape),
    )
    _, jo = jax.jvp(ours, (amp, delay), tangent)
    _, jr = jax.jvp(ref, (amp, delay), tangent)
    np.testing.assert_allclose(
        np.asarray(jo), np.asarray(jr), rtol=1e-7, atol=1e-9 * float(jnp.max(jnp.abs(jr)))
    )
    w = jnp.linspace(-1.0, 2.0, 2 * n).reshape(2, n)
    go = jax.grad(lambda a, d: jnp.sum(w * ours(a, d)), argnums=(0, 1))(amp, delay)
    gr = jax.grad(lambda a, d: jnp.sum(w * ref(a, d)), argnums=(0, 1))(amp, delay)
    for a, b in zip(go, gr, strict=True):
        np.testing.assert_allclose(
            np.asarray(a), np.asarray(b), rtol=1e-7, atol=1e-9 * float(jnp.max(jnp.abs(b)))
        )


def test_rect_tone_power_in_float32_keeps_the_kernels_precision():
    cfg = RadarConfig()
    nu = jnp.array([[3.0, 3.0 + 1e-4, 40.37, 99.5, 255.9999, 128.0004]])
    delay = nu * cfg.sample_rate_hz / cfg.samples / cfg.slope_hz_per_s
    amp = jnp.ones_like(nu)
    bins = jnp.arange(cfg.samples)
    ours = np.asarray(expected.tone_power(cfg, amp, delay, "rect", bins))
    ref = np.asarray(_tone_power_by_kernel(cfg, amp, delay, bins))
    assert ours.dtype == np.float32
    np.testing.assert_allclose(ours, ref, atol=1e-4 * cfg.samples**2)


def test_rice_mean_derivatives_match_finite_differences(x64):
    """The written-out JVP of the Rice mean in both arguments, from no signal to a strong one."""
    for nu2, sigma2 in ((0.0, 2.0), (0.3, 2.0), (40.0, 2.0), (1e6, 3.0)):
        g_nu2, g_sigma2 = jax.grad(expected.rice_mean, argnums=(0, 1))(nu2, sigma2)
        h = 1e-4 * sigma2  # the mean is ~1e3 times its derivative here: a step over rounding
        fd = (expected.rice_mean(nu2, sigma2 + h) - expected.rice_mean(nu2, sigma2 - h)) / (2 * h)
        assert float(g_sigma2) == pytest.approx(float(fd), rel=1e-5), (nu2, sigma2)
        h = 1e-6 * max(1.0, nu2)
        lo = max(nu2 - h, 0.0)  # one-sided at nu2 = 0
        fd = (expected.rice_mean(nu2 + h, sigma2) - expected.rice_mean(lo, sigma2)) / (nu2 + h - lo)
        assert float(g_nu2) == pytest.approx(float(fd), rel=1e-5), (nu2, sigma2)


def test_float32_rice_series_match_scipys_bessel_functions():
    """The float32 Chebyshev series for F(a) = (1 + 2a) i0e(a) + 2a i1e(a) and F'(a) against
    scipy's float64 Bessel functions over every a >= 0: the series themselves (evaluated in
    float64) within 5e-8 as expected.RICE_DEGREE says, the float32 evaluation within its
    rounding; and the Rice mean's float32 JVP against its derivatives from scipy's values."""
    from scipy import special

    a = np.concatenate([np.linspace(0.0, 60.0, 60_001), np.geomspace(60.0, 1e12, 5_001)])
    f = (1.0 + 2.0 * a) * special.i0e(a) + 2.0 * a * special.i1e(a)
    df = special.i0e(a) + special.i1e(a)
    c_f, c_df = expected.rice_series()
    x = (a - expected.RICE_SCALE) / (a + expected.RICE_SCALE)
    cheb = np.polynomial.chebyshev
    series_f = cheb.chebval(x, c_f) * np.sqrt(1.0 + 8.0 * a / np.pi)
    series_df = cheb.chebval(x, c_df) / np.sqrt(1.0 + 0.5 * np.pi * a)
    assert np.max(np.abs(series_f / f - 1.0)) < 5e-8
    assert np.max(np.abs(series_df / df - 1.0)) < 5e-8
    nu2 = jnp.asarray(2.0 * a, jnp.float32)
    a32, f32, df32 = expected._rice_parts(nu2, jnp.ones_like(nu2))
    assert f32.dtype == df32.dtype == jnp.float32
    a64 = np.asarray(a32, dtype=float)  # the float32 argument, so only the series' error is left
    f_at = (1.0 + 2.0 * a64) * special.i0e(a64) + 2.0 * a64 * special.i1e(a64)
    df_at = special.i0e(a64) + special.i1e(a64)
    np.testing.assert_allclose(np.asarray(f32, dtype=float), f_at, rtol=4e-7)
    np.testing.assert_allclose(np.asarray(df32, dtype=float), df_at, rtol=6e-7)
    # the float32 JVP in both arguments against the derivatives written with scipy's values
    for n2, sg2 in ((0.0, 2.0), (0.3, 2.0), (40.0, 2.0), (1e4, 3.0)):
        arg = 0.5 * n2 / sg2
        fa = (1.0 + 2.0 * arg) * special.i0e(arg) + 2.0 * arg * special.i1e(arg)
        dfa = special.i0e(arg) + special.i1e(arg)
        root = np.sqrt(np.pi * sg2)
        want = (0.25 * root * dfa / sg2, 0.5 * (np.pi / root) * (0.5 * fa - arg * dfa))
        # the sigma2 derivative is a difference of two terms: its error is their size's
        scale = (want[0], 0.5 * (np.pi / root) * (0.5 * fa + arg * dfa))
        primal = (jnp.float32(n2), jnp.float32(sg2))
        for k, tangent in enumerate(((1.0, 0.0), (0.0, 1.0))):
            _, got = jax.jvp(expected.rice_mean, primal, tuple(map(jnp.float32, tangent)))
            assert got.dtype == jnp.float32
            assert abs(float(got) - want[k]) < 1e-6 * scale[k], (n2, sg2, k, float(got))


def test_rice_mean_against_rayleigh_and_monte_carlo():
    sigma2 = 2.0
    # no signal: the Rayleigh mean sigma sqrt(pi) / 2
    assert float(expected.rice_mean(0.0, sigma2)) == pytest.approx(np.sqrt(np.pi * sigma2) / 2)
    rng = np.random.default_rng(3)
    n = rng.normal(size=(400_000, 2)) @ np.diag([1.0, 1.0]) * np.sqrt(sigma2 / 2)
    noise = n[:, 0] + 1j * n[:, 1]
    for nu2 in (0.3, 2.0, 10.0, 400.0):
        mc = np.abs(np.sqrt(nu2) + noise)
        sem = mc.std() / np.sqrt(mc.size)
        got = float(expected.rice_mean(nu2, sigma2))
        assert abs(got - mc.mean()) < 4 * sem, (nu2, got, mc.mean(), sem)
    # a strong signal: finite (scaled Bessel functions) and tending to sqrt(nu2 + sigma2 / 2)
    big = float(expected.rice_mean(1e8, sigma2))
    assert big == pytest.approx(np.sqrt(1e8 + sigma2 / 2), rel=1e-6)  # float32


@pytest.mark.parametrize("mode", ["reference", "magnitude", "calibrated"])
def test_power_from_map_inverts_map_from_power(mode, x64):
    """Signal powers from far under to far over the noise come back from their expected map;
    values at or under the noise's own mean give no power."""
    radar = signal.Radar(config=RadarConfig(frames=6, fov_deg=5.0))
    sigma2 = expected.noise_power_per_bin(radar, mode=mode)
    bins = sigma2.shape[0]
    ratio = jnp.logspace(-3.0, 4.0, 6 * bins).reshape(6, bins)  # signal / noise power
    power = ratio * sigma2[None, :]
    mean = expected.map_from_power(radar, power, mode=mode).mean
    back = expected.power_from_map(radar, mean, mode=mode)
    live = mean > 0  # reference and magnitude maps zero their first bins
    np.testing.assert_allclose(np.asarray(back)[live], np.asarray(power)[live], rtol=1e-9)
    noise_only = expected.map_from_power(radar, 0.0 * power, mode=mode).mean
    assert float(jnp.max(expected.power_from_map(radar, 0.999 * noise_only, mode=mode))) == 0.0


def test_map_targets_shapes_are_checked():
    with pytest.raises(ValueError, match="angle_deg has shape"):
        expected.MapTargets(range_m=[5.0, 6.0], angle_deg=[1.0, 2.0, 3.0], rcs_dbsm=0.0)


@pytest.mark.parametrize("mode", ["reference", "calibrated", "magnitude"])
def test_expected_map_agrees_with_the_mean_of_noisy_simulations(mode):
    """Chi-square of the mean of 6 seeded sweeps about the model, over every map pixel."""
    cfg = RadarConfig(frames=40, fov_deg=20.0, chirps=32)
    radar = no_clutter_radar(cfg)
    # at antenna height: the map's slant range is then ground range minus the arm
    truth = PointTarget(10.05 + float(cfg.arm_m), 10.0, height_m=float(cfg.height_m), rcs_dbsm=0)
    scat = scene_scatterers([truth])
    seeds = 6
    sims = []
    for seed in range(seeds):
        stream = signal.simulate(radar, scat, jax.random.key(seed), chunk=20, adc=False)
        ds = maps.range_angle_map(stream, cfg, mode=mode, window_name="hann")
        sims.append(ds.intensity.sel(rx=0).values)
    sim = np.mean(sims, axis=0)
    model = expected.expected_map(
        radar,
        expected.MapTargets(range_m=10.05, angle_deg=10.0, rcs_dbsm=0.0),
        mode=mode,
        window_name="hann",
    )
    mean, var = np.asarray(model.mean), np.asarray(model.variance) / seeds
    live = var > 0
    assert sim.shape == mean.shape
    assert np.all(sim[~live] == 0.0)  # the zeroed near bins
    chi2 = float(np.sum((sim[live] - mean[live]) ** 2 / var[live]))
    p = int(live.sum())
    # chi2 / P has SD sqrt(2 / P) (0.027 for 2,800 pixels); 5 SD either side
    assert abs(chi2 / p - 1.0) < 5 * np.sqrt(2.0 / p), (mode, chi2 / p, p)
    # and about the target itself (slant 10.05 m: 51.5 bins; index 50 in reference and
    # magnitude maps, 51-52 in calibrated ones), where it stands 1.5x over the floor
    near = (slice(None), slice(46, 58))
    z2 = (sim[near] - mean[near]) ** 2 / var[near]
    assert abs(z2.mean() - 1.0) < 5 * np.sqrt(2.0 / z2.size), (mode, z2.mean())
    peak = 40 + np.argmax(mean[20, 40:70])
    assert peak == (51 if mode == "calibrated" else 50)
    assert 40 + np.argmax(sim[20, 40:70]) == peak


def test_gradient_matches_finite_differences_in_float64(x64):
    cfg = RadarConfig(frames=30, fov_deg=30.0, chirps=16)
    radar = no_clutter_radar(cfg)

    def loss(p):
        t = expected.MapTargets(
            range_m=p[0:2],
            angle_deg=p[2:4],
            rcs_dbsm=p[4:6],
            range_extent_m=p[6:8],
            angle_extent_deg=p[8:10],
        )
        m = expected.expected_map(radar, t, mode="reference", floor_scale=p[10], quad=3)
        w = jnp.linspace(0.5, 1.5, m.mean.size).reshape(m.mean.shape)
        return jnp.sum(w * m.mean) + 1e3 * jnp.sum(w * jnp.sqrt(m.variance))

    p0 = jnp.array([9.03, 12.31, 8.0, 21.0, -10.0, -5.0, 0.4, 1.2, 2.0, 4.0, 1.3])
    g = np.asarray(jax.grad(loss)(p0))
    f = jax.jit(loss)
    for i in range(p0.size):
        h = 1e-5 * max(1.0, abs(float(p0[i])))
        e = jnp.zeros_like(p0).at[i].set(h)
        fd = (float(f(p0 + e)) - float(f(p0 - e))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-8 * abs(float(f(p0)))), i


def test_leakage_field_is_the_fft_of_the_simulators_leakage_tone():
    radar = no_clutter_radar()
    bins = jnp.arange(radar.config.samples)
    fft = np.fft.fft(np.asarray(signal._leakage_if(radar)))
    field = np.asarray(expected.leakage_field(radar, "rect", bins))
    np.testing.assert_allclose(field, fft, atol=1e-3 * np.abs(fft).max())
    np.testing.assert_allclose(
        np.abs(field) ** 2,
        np.asarray(expected.leakage_power(radar, "rect")),
        rtol=1e-3,
        atol=1e-6 * np.abs(fft).max() ** 2,
    )


@pytest.mark.parametrize("angle", [0.0, 90.0])
def test_leakage_cross_term_completes_the_power_sum_to_the_clean_if(angle):
    """Noise-free IF frames through numpy's FFT, mean |FFT|^2 over chirps and receivers, at a
    faint target's bins: the power sum misses by a third of the peak; with the cross term at
    the sweep's drawn phase the model holds it to 1%, and on every receiver with its beat."""
    radar = no_clutter_radar()
    cfg = radar.config
    tg = expected.MapTargets(range_m=9.0, angle_deg=angle, rcs_dbsm=-8.0)
    scat = expected.scatterers(cfg, tg)
    draws = signal.draw_sweep(radar, scat, jax.random.key(3))
    psi = float(jnp.angle(draws.gain[0]))
    peak = int(np.argmin(np.abs(np.asarray(expected.axes(cfg, "calibrated")[1]) - angle)))
    frames = jnp.arange(max(peak - 24, 0), min(peak + 24, cfg.frames), 4)
    bins = jnp.arange(42, 49)  # magnitude-map indices: FFT bins 43-49, the echo's at 9 m
    echo = expected.signal_power(radar, tg, mode="magnitude", frames=frames, bins=bins)
    x, y = expected.leakage_cross(radar, tg, mode="magnitude", frames=frames, bins=bins)
    cross = np.asarray(x[0] * np.cos(psi) + y[0] * np.sin(psi))
    clean = jax.jit(lambda f: signal.clean_frame(radar, draws, f))
    per_rx = np.array(
        [
            np.mean(np.abs(np.fft.fft(np.asarray(clean(f)), axis=-1)[..., bins + 1]) ** 2, 0)
            for f in frames
        ]
    )  # (frames, rx, bins): the chirps' mean
    meas = per_rx.mean(axis=1)
    scale = meas.max()
    assert np.abs(meas - np.asarray(echo)).max() > 0.2 * scale
    np.testing.assert_allclose(np.asarray(echo) + cross, meas, atol=0.01 * scale)
    # each receiver on its own (its phase; the chirps' mean alone), as the map-domain draw has it
    beat = expected.leakage_beat(
        radar, scat, draws.gain, mode="magnitude", frames=frames, bins=bins
    )
    model = np.asarray(echo)[None] + np.asarray(beat)
    np.testing.assert_allclose(model, per_rx.transpose(1, 0, 2), atol=0.01 * scale)
    np.testing.assert_allclose(np.asarray(beat).mean(0), cross, atol=1e-4 * scale)
