"""The physics' shape annotations checked at run time: jaxtyping's checker with beartype.

An annotation such as ``Float[Array, "frames bins"]`` is a contract: inside one checked call
every named dimension has one size across the arguments and the result, and the dtype is of
its kind. Each test wraps a function with ``jaxtyped(typechecker=beartype)`` at call time and
calls it on real inputs, so a contract that the code does not keep fails here. The package is
not import-hooked for the whole run: the hook would have to be installed before conftest
imports rotsim, and Python numbers passed where annotations say ``Array`` would need
``ArrayLike`` annotations throughout.
"""

from __future__ import annotations

import beartype
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import no_clutter_radar
from jaxtyping import TypeCheckError, jaxtyped

from rotsim import echoes, expected, geometry, maps, signal
from rotsim.targets import Person, PointTarget, scene_scatterers


def checked(f):
    """``f`` (the Python function under a ``jax.jit``) with its annotations enforced."""
    return jaxtyped(typechecker=beartype.beartype)(getattr(f, "__wrapped__", f))


@pytest.fixture(scope="module")
def scene():
    radar = no_clutter_radar()
    scat = scene_scatterers([PointTarget(6.0, 40.0), Person(9.0, 70.0)])
    return radar, scat


def test_echoes_and_delays_keep_their_per_time_and_scatterer_shapes(scene):
    radar, scat = scene
    t = jnp.linspace(0.0, 1e-3, 5)
    e = checked(echoes.echoes)(radar.config, radar.beam, scat, t)
    k = scat.pos.shape[0]
    assert e.delay_s.shape == e.amplitude.shape == (5, k)
    assert e.rx_phase.shape == (5, k, radar.config.rx)
    dd = checked(echoes.delay_change)(radar.config, scat, t)
    np.testing.assert_array_equal(np.asarray(dd), np.asarray(e.ddelay_s))
    pos = checked(geometry.antenna_position)(radar.config, jnp.zeros((3, 2)))
    assert pos.shape == (3, 2, 3)


def test_the_map_model_keeps_frames_and_bins_through_power_mean_and_cross_term(scene):
    radar, _ = scene
    targets = expected.MapTargets(
        range_m=jnp.array([6.0, 9.0]), angle_deg=jnp.array([40.0, 70.0]), rcs_dbsm=jnp.zeros(2)
    )
    frames, bins = jnp.arange(100, 131), jnp.arange(20, 32)
    power = checked(expected.signal_power)(radar, targets, frames=frames, bins=bins)
    assert power.shape == (31, 12)
    consts = checked(expected.map_constants)(radar, "reference", "hann")
    m = checked(expected.map_from_power)(radar, power, bins=bins, constants=consts)
    m0 = checked(expected.map_from_power)(radar, power, bins=bins)
    np.testing.assert_allclose(np.asarray(m.mean), np.asarray(m0.mean), rtol=1e-6)
    xy = checked(expected.leakage_cross)(radar, targets, frames=frames, bins=bins)
    xy_c = checked(expected.leakage_cross)(
        radar, targets, frames=frames, bins=bins, constants=consts
    )
    assert xy.shape == (2, 2, 31, 12)
    np.testing.assert_allclose(np.asarray(xy_c), np.asarray(xy), rtol=1e-5, atol=1e-6)


def test_the_authors_processing_keeps_its_frame_receiver_and_sample_axes():
    x = jax.random.normal(jax.random.key(0), (2, 4, 3, 16)) + 0j
    out = checked(maps.reference_frames)(x)
    assert out.shape == (2, 3, 16)
    out = checked(maps.calibrated_frames)(x, jnp.hanning(16))
    assert out.shape == (2, 3, 16)


def test_a_broken_contract_is_caught(scene):
    radar, _ = scene
    cfg = radar.config
    amp = jnp.ones((7, 2))
    # the delays' "frames k" must match the amplitudes'
    with pytest.raises(TypeCheckError):
        checked(expected.tone_power)(cfg, amp, jnp.full((7, 3), 4e-8), "rect")
    # a complex spectrum where the annotation says Float
    with pytest.raises(TypeCheckError):
        checked(maps.calibrated_frames)(jnp.zeros((2, 4, 3, 16), jnp.complex64), jnp.ones(16) + 0j)
    assert checked(expected.tone_power)(cfg, amp, jnp.full((7, 2), 4e-8), "rect").shape == (
        7,
        cfg.samples,
    )


def test_every_concrete_beam_noise_and_target_is_its_abstract_base():
    # the checker tests each argument against its annotated base: a beam that was a bare
    # eqx.Module (as all three were) fails every call annotated ``AbstractBeam``
    from rotsim import beam, targets

    for base, kinds in (
        (beam.AbstractBeam, (beam.GaussianBeam, beam.CosineBeam, beam.TabulatedBeam)),
        (signal.AbstractNoise, (signal.ThermalNoise, signal.NoNoise)),
        (targets.AbstractTarget, (targets.PointTarget, targets.Person, targets.Car, targets.Drone)),
    ):
        for kind in kinds:
            assert issubclass(kind, base), f"{kind.__name__} is not a {base.__name__}"
