import math

import numpy as np
import pytest

from rotsim import config as c
from rotsim.config import ConfigError, RadarConfig


def test_derived_quantities_from_table1():
    cfg = RadarConfig()
    # Table 1: 1798.92 MHz ramp; sampled sweep 767.5 MHz; 0.19529 m bins; 49.995 m; 0.225 deg
    assert float(c.ramp_bandwidth(cfg)) == pytest.approx(1798.92e6, rel=1e-6)
    assert float(c.sampled_bandwidth(cfg)) == pytest.approx(29.982e12 * 25.6e-6, rel=1e-6)
    assert float(c.range_bin(cfg)) == pytest.approx(299792458.0 / (2 * 767.5392e6), rel=1e-6)
    assert float(c.range_bin(cfg)) == pytest.approx(0.19529, abs=1e-5)
    assert float(c.max_range(cfg)) == pytest.approx(49.995, abs=1e-3)
    assert float(c.angle_bin(cfg)) == pytest.approx(0.225, rel=1e-6)
    assert float(c.rotor_speed(cfg)) == pytest.approx(180.0 / 32.0, rel=1e-6)
    assert float(c.rx_spacing(cfg)) == pytest.approx(0.5 * 299792458.0 / 77e9, rel=1e-6)


def test_beat_frequency_is_eq6():
    cfg = RadarConfig()
    r = 12.3
    assert float(c.beat_frequency(cfg, np.float32(r))) == pytest.approx(
        2 * 29.982e12 * r / 299792458.0, rel=1e-6
    )


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"slope_hz_per_s": -1e12}, ["slope_hz_per_s", "-1e+12"]),
        ({"frames": 0}, ["frames", "0"]),
        ({"fov_deg": 400.0}, ["fov_deg", "400"]),
        ({"adc_bits": 10}, ["adc_bits", "10"]),
        ({"samples": 1024}, ["sampling ends", "ramp_end_s"]),
    ],
)
def test_invalid_configurations_name_field_and_value(kwargs, words):
    with pytest.raises(ConfigError) as err:
        RadarConfig(**kwargs)
    for w in words:
        assert w in str(err.value)


def test_target_beyond_unambiguous_range_is_rejected():
    cfg = RadarConfig()
    c.check_ranges(cfg, np.array([10.0, 49.9]))
    with pytest.raises(ConfigError, match=r"target 1 at slant range 50 m .*sampling rate 10 MHz"):
        c.check_ranges(cfg, np.array([10.0, 50.0]))


def test_from_dict_rejects_unknown_and_wrong_types():
    with pytest.raises(ConfigError, match="unknown radar field 'slope'"):
        c.from_dict({"slope": 1.0})
    with pytest.raises(ConfigError, match="'frames' must be an integer"):
        c.from_dict({"frames": 2.5})
    cfg = c.from_dict({"frames": 400, "fov_deg": 90.0})
    assert cfg.frames == 400 and float(c.angle_bin(cfg)) == pytest.approx(0.225)
    assert c.to_dict(cfg)["frames"] == 400
    assert math.isnan(c.to_dict(RadarConfig())["rx_spacing_m"])


def test_a_value_no_float32_holds_is_refused_not_stored_as_inf(tmp_path):
    # slope_hz_per_s has no upper bound: inf, and 1e39 (inf in float32), were accepted
    for value in (math.inf, 1e39, 10**400):
        with pytest.raises(ConfigError, match="slope_hz_per_s = .* expected a finite value > 0"):
            c.from_dict({"slope_hz_per_s": value})
    # an integer field's count must fit an array dimension (10**30 frames were accepted)
    with pytest.raises(ConfigError, match="frames must be an integer >= 1 and <= 2147483647"):
        c.from_dict({"frames": 10**30})
    # not a table: an AttributeError
    with pytest.raises(ConfigError, match="must be a table"):
        c.from_dict([1, 2])  # type: ignore[arg-type]


def test_load_config_reads_a_radar_table_or_plain_fields_and_names_the_file(tmp_path):
    path = tmp_path / "radar.toml"
    path.write_text("[radar]\nframes = 400\n")
    assert c.load_config(path).frames == 400
    path.write_text("frames = 200\nfov_deg = 90.0\n")
    assert c.load_config(path).frames == 200
    for text, message in (
        ("[radar]\nframes = 0\n", r"radar.toml: \[radar\]: frames must be an integer >= 1"),
        ("frames = 4\x00", "radar.toml: not valid TOML"),
        ("[radar]\n[beam]\n", r"radar.toml: a config file holds one \[radar\] table"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            c.load_config(path)
    path.write_bytes(b"\xff")
    with pytest.raises(ConfigError, match="radar.toml: not a UTF-8 text file"):
        c.load_config(path)
