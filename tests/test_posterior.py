"""The posterior: emcee against an analytic linear-Gaussian posterior, HDIs, and the sampler on
a fitted scene."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import FIT_TRUTH as TRUTH
from helpers import model_map, to_labels

from estimators import posterior


def test_hdi_of_known_distributions():
    rng = np.random.default_rng(1)
    x = rng.normal(size=200_000)
    lo, hi = posterior.hdi(x, 0.9)
    assert lo == pytest.approx(-1.6449, abs=0.02) and hi == pytest.approx(1.6449, abs=0.02)
    # a density highest at a boundary: the HDI starts there, the equal-tailed interval cannot
    e = rng.exponential(size=200_000)
    lo, hi = posterior.hdi(e, 0.9)
    assert lo == pytest.approx(0.0, abs=1e-3) and hi == pytest.approx(-np.log(0.1), abs=0.03)
    with pytest.raises(ValueError, match="prob is 1.5"):
        posterior.hdi(x, 1.5)


def _linear_gaussian(seed: int):
    """y = A theta + noise with a Gaussian prior: its vectorised log posterior, the analytic
    posterior mean and covariance, and the generator for the walkers' start."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(30, 3))
    sigma, prior_sd = 0.5, 3.0
    y = a @ np.array([0.5, -1.0, 2.0]) + sigma * rng.normal(size=30)
    prec = a.T @ a / sigma**2 + np.eye(3) / prior_sd**2
    cov = np.linalg.inv(prec)
    mean = cov @ (a.T @ y / sigma**2)
    aj, yj = jnp.asarray(a), jnp.asarray(y)

    @jax.jit
    def log_prob(p):
        r = (yj[None, :] - p @ aj.T) / sigma
        return -0.5 * jnp.sum(r * r, axis=1) - 0.5 * jnp.sum(p * p, axis=1) / prior_sd**2

    return log_prob, mean, cov, rng


def test_emcee_matches_the_analytic_linear_gaussian_posterior():
    """y = A theta + noise, Gaussian prior: the posterior is Gaussian with known mean and cov."""
    log_prob, mean, cov, rng = _linear_gaussian(7)
    p0 = mean + 0.01 * rng.normal(size=(16, 3))
    chain = posterior.run_emcee(log_prob, p0, steps=4000, burn=500, seed=3)
    assert not chain.short
    assert 0.2 < chain.acceptance < 0.9
    # the sample mean within 4 Monte-Carlo standard errors (from the effective sample size)
    se = np.sqrt(np.diag(cov) / chain.ess)
    np.testing.assert_array_less(np.abs(chain.samples.mean(axis=0) - mean) / se, 4.0)
    # and the covariance within 15% (its own Monte-Carlo error is about sqrt(2 / ESS))
    np.testing.assert_allclose(
        np.cov(chain.samples.T), cov, rtol=0.15, atol=0.15 * np.diag(cov).max()
    )


def test_laplace_proposals_keep_the_chain_exact_even_when_the_approximation_is_off():
    """Independence proposals from a t about a shifted, mis-scaled 'Laplace' mean and
    covariance: the Hastings factor must still give the analytic posterior; and a good
    approximation must cut the autocorrelation time."""
    log_prob, mean, cov, rng = _linear_gaussian(11)
    p0 = mean + 0.01 * rng.normal(size=(16, 3))
    scale = np.diag(np.sqrt([1.0, 0.5, 2.0]))
    off = (mean + 0.7 * np.sqrt(np.diag(cov)), 2.5 * scale @ cov @ scale)
    chain = posterior.run_emcee(log_prob, p0, steps=4000, burn=500, seed=5, laplace=off)
    se = np.sqrt(np.diag(cov) / chain.ess)
    np.testing.assert_array_less(np.abs(chain.samples.mean(axis=0) - mean) / se, 4.0)
    np.testing.assert_allclose(
        np.cov(chain.samples.T), cov, rtol=0.15, atol=0.15 * np.diag(cov).max()
    )
    good = posterior.run_emcee(
        log_prob, p0, steps=4000, burn=500, seed=5, laplace=(mean, 1.5**2 * cov)
    )
    plain = posterior.run_emcee(log_prob, p0, steps=4000, burn=500, seed=5)
    assert np.max(good.tau) < 0.5 * np.max(plain.tau), (good.tau, plain.tau)


def test_proposals_refitted_to_the_burn_in_mend_a_too_narrow_laplace_covariance():
    """A 'Laplace' covariance ten times too narrow along one direction (as a fit's can be on a
    weak target): re-fitted to the burn-in the independence proposals mix several times faster
    than the fixed ones, and the chain still gives the analytic posterior."""
    log_prob, mean, cov, rng = _linear_gaussian(13)
    p0 = mean + 0.01 * rng.normal(size=(16, 3))
    vals, vecs = np.linalg.eigh(cov)
    narrow = vecs @ np.diag(vals * np.array([1.0, 1.0, 0.01])) @ vecs.T
    laplace = (mean, 1.5**2 * narrow)
    kw = dict(steps=3000, burn=300, seed=9, laplace=laplace)
    fixed = posterior.run_emcee(log_prob, p0, adapt=False, **kw)
    refit = posterior.run_emcee(log_prob, p0, **kw)
    # measured: tau 25 -> 4 steps, acceptance 0.26 -> 0.48 (the DE moves' share is the same)
    assert np.max(refit.tau) < np.max(fixed.tau) / 3, (refit.tau, fixed.tau)
    assert refit.acceptance > fixed.acceptance, (refit.acceptance, fixed.acceptance)
    se = np.sqrt(np.diag(cov) / refit.ess)
    np.testing.assert_array_less(np.abs(refit.samples.mean(axis=0) - mean) / se, 4.0)
    np.testing.assert_allclose(
        np.cov(refit.samples.T), cov, rtol=0.15, atol=0.15 * np.diag(cov).max()
    )
    # the same seed gives the same bits
    again = posterior.run_emcee(log_prob, p0, **kw)
    np.testing.assert_array_equal(again.samples, refit.samples)


def test_a_short_chain_warns():
    @jax.jit
    def log_prob(p):
        return -0.5 * jnp.sum(p * p, axis=1)

    p0 = np.random.default_rng(0).normal(size=(8, 2))
    with pytest.warns(posterior.ChainTooShortWarning, match="under 50 autocorrelation times"):
        posterior.run_emcee(log_prob, p0, steps=60, burn=10, seed=0)


def test_autocorrelation_time_of_an_ar1_chain_and_of_a_parameter_that_never_moved():
    """AR(1) with coefficient phi has tau = (1 + phi) / (1 - phi) = 3 at phi = 0.5; a parameter
    no walker moved has no finite tau (inf), and no numpy warning escapes (warnings are errors
    here)."""
    rng = np.random.default_rng(3)
    steps, walkers, phi = 20_000, 8, 0.5
    x = np.zeros((steps, walkers))
    e = rng.normal(size=(steps, walkers))
    for i in range(1, steps):
        x[i] = phi * x[i - 1] + e[i]
    chain = np.stack([x, np.full_like(x, 2.5)], axis=2)
    tau = posterior.autocorr_time(chain)
    assert tau[0] == pytest.approx(3.0, rel=0.1) and tau[1] == np.inf


def test_posterior_of_a_fitted_scene_covers_the_truth(tmp_path):
    from estimators import fit

    ds, radar = model_map(seed=21)
    sol = fit.fit_map(ds, to_labels(ds, TRUTH[:, :2]), radar=radar)
    post = posterior.sample_posterior(ds, sol, radar=radar)
    t = post.to_frame()
    assert list(t.columns) == posterior.POSTERIOR_COLUMNS and len(t) == sol.count == 4
    # no ChainTooShortWarning was raised (warnings are errors here): every chain is ok
    assert t["chain_ok"].tolist() == [True] * 4
    order = np.argsort(t["range_m"].to_numpy())
    want = TRUTH[np.argsort(TRUTH[:, 0])]
    t = t.iloc[order]
    # every truth in its 90% HDI: the chance all 8 are in is 0.9^8 = 0.43 if exact, so check
    # the looser 99.9% statement that none is further than 2 interval half-widths out
    for col, k in (("range", 0), ("angle", 1)):
        lo, hi = t[f"{col}_lo"].to_numpy(), t[f"{col}_hi"].to_numpy()
        half = 0.5 * (hi - lo)
        assert np.all((want[:, k] > lo - 2 * half) & (want[:, k] < hi + 2 * half)), col
    # the posterior SDs agree with the fit's Gauss-Newton SDs within a factor 2 off a bin edge
    gn = np.sqrt(np.diagonal(sol.covariance, axis1=1, axis2=2))[order]
    ratio = t["angle_sd"].to_numpy() / gn[:, 1]
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    # only the chosen target sampled: the same draws for it (its key is its own), NaN elsewhere
    one = posterior.sample_posterior(ds, sol, radar=radar, targets=[int(order[0])]).to_frame()
    others = [i for i in range(len(one)) if i != int(order[0])]
    if [int(order[0])] in post.groups:
        assert one.range_m.iloc[int(order[0])] == t.range_m.iloc[0]
    assert np.isfinite(one.range_lo.iloc[int(order[0])])
    assert one.iloc[others][["range_m", "angle_lo", "tau", "chain_ok"]].isna().all().all()
    # a chain stopped far short of 50 autocorrelation times warns and marks its rows
    with pytest.warns(posterior.ChainTooShortWarning):
        cut = posterior.sample_posterior(
            ds, sol, radar=radar, targets=[int(order[0])], steps=40, burn=10, min_steps=None
        ).to_frame()
    assert not cut.chain_ok.iloc[int(order[0])]  # False (a NaN would be truthy)
    with pytest.raises(ValueError, match=r"targets \[7\] are not fitted targets"):
        posterior.sample_posterior(ds, sol, radar=radar, targets=[7])
    png = posterior.corner_plot(post, 0, tmp_path / "corner.png", truth=want[0])
    assert Path(png).stat().st_size > 10_000
