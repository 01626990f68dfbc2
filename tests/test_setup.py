"""mmWave Studio set-ups, word formats (lanes, IQ swap, real ADC, 12/14 bits) and packet
recordings with dropped packets."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from experiments.cli import main
from rotsim import config as cfgmod
from rotsim.dataset import load_map
from rotsim.io import dca1000
from rotsim.io.dca1000 import CaptureError
from rotsim.io.packets import DroppedPacketsWarning, read_packets, write_packets
from rotsim.io.setup import CaptureSetup, decode_words, encode_words, read_setup, write_setup
from rotsim.pipeline import process_capture, process_setup_capture

# the shape of a mmWave Studio 2.x export for the paper's Table 1 chirp on an AWR1843 (2 lanes),
# written out by hand so the reader is tested against the file format, not against our writer
MMWAVE_JSON = {
    "configUsed": "mmWave Studio 2.1.1.0",
    "currentVersion": {"jsonCfgVersion": {"major": 1, "minor": 0, "year": 2019}},
    "mmWaveDevices": [
        {
            "mmWaveDeviceId": 0,
            "rfConfig": {
                "waveformType": "legacyFrameChirp",
                "MIMOScheme": "TDM",
                "rlChanCfg_t": {"rxChannelEn": "0xF", "txChannelEn": "0x1", "cascading": 0},
                "rlAdcOutCfg_t": {"fmt": {"b2AdcBits": 2, "b2AdcOutFmt": 1}},
                "rlProfiles": [
                    {
                        "rlProfileCfg_t": {
                            "profileId": 0,
                            "pfVcoSelect": "0x0",
                            "startFreqConst_GHz": 77.0,
                            "idleTimeConst_usec": 100.0,
                            "adcStartTimeConst_usec": 6.0,
                            "rampEndTime_usec": 60.0,
                            "txOutPowerBackoffCode": "0x0",
                            "freqSlopeConst_MHz_usec": 29.982,
                            "txStartTime_usec": 0.0,
                            "numAdcSamples": 256,
                            "digOutSampleRate": 10000.0,
                            "hpfCornerFreq1": 0,
                            "hpfCornerFreq2": 0,
                            "rxGain_dB": "0x1E",
                        }
                    }
                ],
                "rlChirps": [{"rlChirpCfg_t": {"chirpStartIdx": 0, "chirpEndIdx": 0}}],
                "rlFrameCfg_t": {
                    "chirpStartIdx": 0,
                    "chirpEndIdx": 0,
                    "numLoops": 128,
                    "numFrames": 800,
                    "numAdcSamples": 512,
                    "framePeriodicity_msec": 40.0,
                    "triggerSelect": 1,
                    "frameTriggerDelay": 0.0,
                },
            },
            "rawDataCaptureConfig": {
                "rlDevDataFmtCfg_t": {
                    "iqSwapSel": 0,
                    "chInterleave": 1,
                    "rxChannelEn": "0xF",
                    "adcFmt": 1,
                    "adcBits": 2,
                },
                "rlDevDataPathCfg_t": {"intfSel": 1, "transferFmtPkt0": "0x1"},
                "rlDevLaneEnable_t": {"laneEn": "0x3"},
                "rlDevDataPathClkCfg_t": {"laneClkCfg": 1, "dataRate": 1},
            },
            "monitoringConfig": {},
        }
    ],
}
CF_JSON = {
    "DCA1000Config": {
        "dataLoggingMode": "raw",
        "dataTransferMode": "LVDSCapture",
        "dataCaptureMode": "ethernetStream",
        "lvdsMode": 2,
        "dataFormatMode": 3,
        "packetDelay_us": 10,
        "captureConfig": {"filePrefix": "adc_data", "maxRecFileSize_MB": 1024},
    }
}


def _write(tmp_path, doc, name="capture.mmwave.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def _edit(path, value):
    doc = copy.deepcopy(MMWAVE_JSON)
    cur = doc
    keys = path.split(".")
    for k in keys[:-1]:
        cur = cur[int(k)] if k.isdigit() else cur[k]
    if value is None:
        del cur[keys[-1]]
    else:
        cur[keys[-1]] = value
    return doc


PROFILE = "mmWaveDevices.0.rfConfig.rlProfiles.0.rlProfileCfg_t"
FMT = "mmWaveDevices.0.rawDataCaptureConfig.rlDevDataFmtCfg_t"


def test_reads_the_paper_chirp_from_a_mmwave_studio_export(tmp_path):
    s = read_setup(_write(tmp_path, MMWAVE_JSON), dca_config=_write(tmp_path, CF_JSON, "cf.json"))
    assert (s.samples, s.chirps, s.frames, s.rx, s.lanes, s.layout) == (
        256,
        128,
        800,
        4,
        2,
        "2lane",
    )
    assert s.complex_adc and not s.iq_swap and s.adc_bits == 16
    assert s.slope_hz_per_s == pytest.approx(29.982e12)
    assert s.sample_rate_hz == pytest.approx(10e6) and s.f0_hz == pytest.approx(77e9)
    assert (s.idle_s, s.adc_start_s, s.ramp_end_s) == pytest.approx((100e-6, 6e-6, 60e-6))
    assert s.frame_period_s == pytest.approx(0.04) and s.rx_gain_db == 30.0
    assert (s.hpf1_hz, s.hpf2_hz) == (175e3, 350e3) and s.max_file_mb == 1024
    assert s.frame_nbytes == 256 * 128 * 4 * 4
    cfg = s.radar_config()
    # Table 1: 767.5 MHz sampled, 0.195 m bins
    assert float(cfgmod.range_bin(cfg)) == pytest.approx(0.1953, abs=1e-4)
    assert cfg.frames == 800 and float(cfg.if_gain_db) == 30.0


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (f"{PROFILE}.numAdcSamples", None, r"rlProfileCfg_t\.numAdcSamples is missing"),
        (f"{PROFILE}.numAdcSamples", "256", r"numAdcSamples is '256', expected an integer"),
        (f"{PROFILE}.freqSlopeConst_MHz_usec", True, r"freqSlopeConst_MHz_usec is true"),
        (f"{FMT}.adcBits", 3, r"b2AdcBits is 2 but .*adcBits is 3"),
        (
            "mmWaveDevices.0.rfConfig.rlAdcOutCfg_t.fmt.b2AdcBits",
            3,
            r"b2AdcBits is 3 but .*adcBits is 2: expected the same",
        ),
        (f"{FMT}.chInterleave", 0, r"chInterleave is 0 with 2 lanes .* expected 1"),
        (f"{PROFILE}.digOutSampleRate", 0, r"rlProfileCfg_t\.digOutSampleRate is 0\.0, expected"),
        (f"{FMT}.rxChannelEn", "0x3", r"rxChannelEn is 0x3 but .* is 0xf"),
        (
            "mmWaveDevices.0.rawDataCaptureConfig.rlDevLaneEnable_t.laneEn",
            "0x1",
            r"laneEn is 0x1, expected 0x3",
        ),
        (
            "mmWaveDevices.0.rfConfig.rlFrameCfg_t.numAdcSamples",
            256,
            r"numAdcSamples is 256, expected 512",
        ),
    ],
)
def test_bad_fields_are_named(tmp_path, path, value, message):
    with pytest.raises(CaptureError, match=message):
        read_setup(_write(tmp_path, _edit(path, value)))


def test_reads_a_four_lane_awr2243_export(tmp_path):
    """AWR1243/2243 on 4 LVDS lanes: interleaved (chInterleave 0), 12 bits, the ADC format only
    in rlAdcOutCfg_t (as TI's reader takes it)."""
    doc = copy.deepcopy(MMWAVE_JSON)
    dev = doc["mmWaveDevices"][0]
    dev["rawDataCaptureConfig"]["rlDevLaneEnable_t"]["laneEn"] = "0xF"
    fmt = dev["rawDataCaptureConfig"]["rlDevDataFmtCfg_t"]
    fmt["chInterleave"] = 0
    del fmt["adcFmt"], fmt["adcBits"]
    dev["rfConfig"]["rlAdcOutCfg_t"]["fmt"]["b2AdcBits"] = 0
    s = read_setup(_write(tmp_path, doc))
    assert (s.lanes, s.layout, s.adc_bits, s.complex_adc) == (4, "4lane", 12, True)
    fmt["chInterleave"] = 1
    with pytest.raises(CaptureError, match=r"chInterleave is 1 with 4 lanes .* expected 0"):
        read_setup(_write(tmp_path, doc))
    del dev["rfConfig"]["rlAdcOutCfg_t"]["fmt"]["b2AdcBits"]
    fmt["chInterleave"] = 0
    with pytest.raises(CaptureError, match=r"b2AdcBits is missing \(and so is .*adcBits\)"):
        read_setup(_write(tmp_path, doc))


def test_dca_config_must_agree(tmp_path):
    cf = copy.deepcopy(CF_JSON)
    cf["DCA1000Config"]["lvdsMode"] = 1
    with pytest.raises(CaptureError, match=r"lvdsMode is 1 \(4 lanes\) but .* enables 2 lanes"):
        read_setup(_write(tmp_path, MMWAVE_JSON), dca_config=_write(tmp_path, cf, "cf.json"))
    cf = copy.deepcopy(CF_JSON)
    cf["DCA1000Config"]["dataFormatMode"] = 1
    with pytest.raises(CaptureError, match=r"dataFormatMode is 1 \(12 bits\)"):
        read_setup(_write(tmp_path, MMWAVE_JSON), dca_config=_write(tmp_path, cf, "cf.json"))


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        # regressions (tests/test_properties_capture.py): each was read without an error
        (
            "mmWaveDevices.0.rfConfig.rlChanCfg_t.txChannelEn",
            -1,
            r"txChannelEn is -1, expected a bit mask",
        ),
        ("mmWaveDevices.0.rfConfig.rlChanCfg_t.txChannelEn", "0x100", r"is 0x100, expected a mask"),
        (f"{PROFILE}.rxGain_dB", -1, r"rxGain_dB is -1, expected a bit mask"),  # was 63 dB
        (f"{PROFILE}.rxGain_dB", "0x1000", r"rxGain_dB is 0x1000, expected a byte"),  # was 0 dB
        (f"{PROFILE}.idleTimeConst_usec", -1.0, r"idleTimeConst_usec: not a chirp .*idle_s"),
        (f"{PROFILE}.startFreqConst_GHz", 10**30, r"startFreqConst_GHz: not a chirp .*f0_hz"),
        (f"{PROFILE}.startFreqConst_GHz", 10**400, r"startFreqConst_GHz is 1000.*, expected a fin"),
        (f"{PROFILE}.freqSlopeConst_MHz_usec", -30.0, r"freqSlopeConst_MHz_usec: not a chirp"),
        (
            "mmWaveDevices.0.rfConfig.rlFrameCfg_t.framePeriodicity_msec",
            0.001,
            r"numLoops, .*framePeriodicity_msec: not a chirp .*expected the chirps to fit",
        ),
    ],
)
def test_values_out_of_range_are_named(tmp_path, path, value, message):
    with pytest.raises(CaptureError, match=message) as err:
        read_setup(_write(tmp_path, _edit(path, value)))
    assert str(tmp_path / "capture.mmwave.json") in str(err.value)


def test_receiver_mask_bits_above_rx4_are_refused(tmp_path):
    # regression: 0x10003 was read as Rx1-Rx2 (bits above 15 ignored) when both masks agreed
    doc = _edit(f"{FMT}.rxChannelEn", "0x10003")
    doc["mmWaveDevices"][0]["rfConfig"]["rlChanCfg_t"]["rxChannelEn"] = "0x10003"
    with pytest.raises(CaptureError, match=r"rxChannelEn is 0x10003, expected a mask in 0x1-0xF"):
        read_setup(_write(tmp_path, doc))


def test_set_up_files_that_are_not_json_text(tmp_path):
    # regressions: bytes that are not UTF-8 raised UnicodeDecodeError, an int of 5000 digits
    # ValueError and deep nesting RecursionError, none of them CaptureError; a folder given as
    # the cf.json was "does not exist"; a UTF-8 BOM (Windows tools write one) is read
    p = tmp_path / "capture.mmwave.json"
    for raw, message in ((b"\xff\xfe\x00", "not a JSON text"), (b"1" * 5000, "not valid JSON"),
                         (b"[" * 100_000, "not valid JSON")):  # fmt: skip
        p.write_bytes(raw)
        with pytest.raises(CaptureError, match=message):
            read_setup(p)
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps(MMWAVE_JSON).encode())
    assert read_setup(p).samples == 256
    with pytest.raises(CaptureError, match="DCA1000 config is not a regular file"):
        read_setup(p, dca_config=tmp_path)
    cf = copy.deepcopy(CF_JSON)
    cf["DCA1000Config"]["captureConfig"]["maxRecFileSize_MB"] = -5  # was read as -5 MB
    with pytest.raises(CaptureError, match=r"maxRecFileSize_MB is -5, expected a positive"):
        read_setup(p, dca_config=_write(tmp_path, cf, "cf.json"))


def _setup(**kw):
    base = dict(
        f0_hz=77e9,
        slope_hz_per_s=30e12,
        idle_s=1e-4,
        adc_start_s=6e-6,
        ramp_end_s=6e-5,
        samples=2,
        sample_rate_hz=1e7,
        chirps=1,
        frames=None,
        frame_period_s=0.04,
        rx_channels=(0, 1),
        tx_channels=(0,),
        iq_swap=False,
        complex_adc=True,
        adc_bits=16,
        lanes=2,
    )
    base.update(kw)
    return CaptureSetup(**base)


def test_two_lane_and_iq_swapped_words_by_hand():
    # 2 lanes: per chirp, Rx blocks; in a block I(n) I(n+1) Q(n) Q(n+1)
    words = np.array([1, 2, 5, 6, 3, 4, 7, 8], np.int16)
    x = decode_words(words, _setup())
    np.testing.assert_array_equal(x[0, 0], [[1 + 5j, 2 + 6j], [3 + 7j, 4 + 8j]])
    # iqSwapSel = 1: Q where I was
    x = decode_words(words, _setup(iq_swap=True))
    np.testing.assert_array_equal(x[0, 0], [[5 + 1j, 6 + 2j], [7 + 3j, 8 + 4j]])
    # 4 lanes: per sample time I of Rx1..Rx4 then Q of Rx1..Rx4; swapped: Q first
    s4 = _setup(rx_channels=(0, 1, 2, 3), lanes=4, iq_swap=True)
    words = np.array([10, 20, 30, 40, 1, 2, 3, 4, 11, 21, 31, 41, 5, 6, 7, 8], np.int16)
    x = decode_words(words, s4)[0, 0]
    np.testing.assert_array_equal(x[:, 0], [1 + 10j, 2 + 20j, 3 + 30j, 4 + 40j])
    np.testing.assert_array_equal(x[:, 1], [5 + 11j, 6 + 21j, 7 + 31j, 8 + 41j])


def test_twelve_and_fourteen_bit_words_are_sign_extended():
    s12 = _setup(rx_channels=(0,), adc_bits=12)
    # stored unsigned in the low 12 bits: 0x0FFF is -1, 0x0800 the most negative
    x = decode_words(np.array([0x0FFF, 0x07FF, 0x0800, 0x0001], np.int16), s12)
    np.testing.assert_array_equal(x.ravel(), [-1 - 2048j, 2047 + 1j])
    s14 = _setup(rx_channels=(0,), adc_bits=14)
    x = decode_words(np.array([0x3FFF, 0x2000, 0x1FFF, 5], np.int16), s14)
    np.testing.assert_array_equal(x.ravel(), [-1 + 8191j, -8192 + 5j])
    # and the writer puts values back in the low bits
    iq = np.array([-1 - 2048j, 2047 + 1j]).reshape(1, 1, 1, 2)
    np.testing.assert_array_equal(decode_words(encode_words(iq, s12), s12), iq)


def test_real_adc_gives_the_analytic_signal_without_a_mirror():
    n = 64
    s = _setup(samples=n, rx_channels=(0, 1, 2, 3), lanes=4, complex_adc=False)
    t = np.arange(n)
    tone = np.round(1000 * np.cos(2 * np.pi * 10 * t / n)).astype(np.int16)
    real = np.broadcast_to(tone, (1, 1, 4, n))
    words = real.transpose(0, 1, 3, 2).reshape(-1)  # per sample time, every receiver
    x = decode_words(words, s)
    spec = np.abs(np.fft.fft(x[0, 0, 2]))
    assert np.argmax(spec) == 10
    assert spec[n - 10] < 1e-3 * spec[10]  # the mirror is gone
    np.testing.assert_allclose(x.real, real, atol=1e-3)


def test_packets_with_a_dropped_packet_are_zero_filled_not_shifted(tmp_path):
    rng = np.random.default_rng(0)
    data = rng.integers(0, 256, size=10_000, dtype=np.uint8)
    p = write_packets(tmp_path / "rec.bin", data, packet_bytes=1456, drop=[2])
    stream, report = read_packets(p, total_bytes=data.size)
    assert report.dropped == 1 and report.missing_bytes == 1456
    assert report.gaps == [(2 * 1456, 1456)]
    np.testing.assert_array_equal(stream[: 2 * 1456], data[: 2 * 1456])
    assert not stream[2 * 1456 : 3 * 1456].any()
    np.testing.assert_array_equal(stream[3 * 1456 :], data[3 * 1456 :])
    # the last packet lost: the stream is still as long as the capture says
    p = write_packets(tmp_path / "rec2.bin", data, packet_bytes=1456, drop=[6])
    stream, report = read_packets(p, total_bytes=data.size)
    assert stream.size == data.size and report.dropped == 1
    # a file that is not a packet recording of this size says so
    with pytest.raises(CaptureError, match="not a DCA1000 packet recording"):
        read_packets(p, packet_bytes=1000)


SMALL = cfgmod.RadarConfig(samples=64, chirps=8, frames=12, fov_deg=30.0)


def _iq(cfg, seed=0):
    rng = np.random.default_rng(seed)
    shape = (cfg.frames, cfg.chirps, cfg.rx, cfg.samples)
    return (rng.normal(0, 300, shape) + 1j * rng.normal(0, 300, shape)).round()


@pytest.mark.parametrize(("lanes", "iq_swap"), [(2, True), (4, False)])
def test_setup_capture_gives_the_same_map_as_the_plain_capture(tmp_path, lanes, iq_swap):
    iq = _iq(SMALL)
    setup_path = write_setup(tmp_path / "c.mmwave.json", SMALL, lanes=lanes, iq_swap=iq_swap)
    setup = read_setup(setup_path)
    words = encode_words(iq, setup)
    # split over two files mid-frame, as mmWave Studio's _Raw_0, _Raw_1 parts may be
    raw = words.astype("<i2").tobytes()
    (tmp_path / "adc_Raw_0.bin").write_bytes(raw[: len(raw) // 3 + 6])
    (tmp_path / "adc_Raw_1.bin").write_bytes(raw[len(raw) // 3 + 6 :])
    ds = process_setup_capture(
        [tmp_path / "adc_Raw_0.bin", tmp_path / "adc_Raw_1.bin"], setup, SMALL, chunk=5
    )
    plain = dca1000.write_capture(tmp_path / "plain.bin", iq, layout="4lane")
    ref = process_capture(plain, SMALL, layout="4lane")
    np.testing.assert_allclose(ds["intensity"].values, ref["intensity"].values, rtol=1e-5)


def test_packets_out_of_order_duplicated_and_cut_leave_out_only_the_lost_chirps(tmp_path):
    # regression: out-of-order packets and a recording cut inside a header were errors; now
    # the swapped packets are placed by byte count, the identical duplicate dropped, the
    # packet received twice with different data and the cut final packet zero-filled, and
    # only the chirps they touch are left out of the means
    iq = _iq(SMALL, seed=2)
    setup = read_setup(write_setup(tmp_path / "c.mmwave.json", SMALL, lanes=2))
    data = encode_words(iq, setup).astype("<i2").tobytes()  # 1024 bytes a chirp, 8 a frame
    pb = 1456
    last = -(-len(data) // pb)  # 68

    def record(seq, payload=None):
        body = data[(seq - 1) * pb : seq * pb] if payload is None else payload
        return seq.to_bytes(4, "little") + ((seq - 1) * pb).to_bytes(6, "little") + body

    order = [1, 2, 4, 3, *range(5, last + 1)]
    records = [record(s) for s in order]
    records.insert(10, record(10))  # identical duplicate
    other = bytearray(data[19 * pb : 20 * pb])
    other[5] ^= 0xFF
    records.insert(21, record(20, bytes(other)))  # packet 20 again, other data
    rec = b"".join(records)
    rec = rec[: len(rec) - len(records[-1]) + 5]  # cut 5 bytes into the final packet's header
    (tmp_path / "rec.bin").write_bytes(rec)
    with pytest.warns(DroppedPacketsWarning, match="1 received twice with different data"):
        ds = process_setup_capture(tmp_path / "rec.bin", setup, SMALL, packets=True, chunk=5)
    report = json.loads(ds.attrs["config"])["packets"]
    assert "1 dropped" in report and "1 duplicates ignored" in report
    assert "1 out of order" in report and "ends inside a packet (5 bytes of it)" in report
    # packet 20 is bytes 27664-29119: chirps 3-4 of frame 3; packet 68 chirp 7 of frame 11
    used = ds["chirps_used"].values.tolist()
    assert used == [8, 8, 8, 6] + [8] * 7 + [7]
    assert json.loads(ds.attrs["config"])["lost_chirps"] == 3
    intact = process_capture(
        dca1000.write_capture(tmp_path / "plain.bin", iq, layout="4lane"), SMALL
    )
    good = [f for f in range(SMALL.frames) if f not in (3, 11)]
    np.testing.assert_allclose(
        ds["intensity"].values[:, good], intact["intensity"].values[:, good], rtol=1e-5
    )


def test_packet_header_errors_name_the_file_and_offset(tmp_path):
    # regression: the first header's error named no offset, and a split recording's errors
    # said "2 files" without naming the part
    data = np.arange(64, dtype=np.uint8)
    rec = write_packets(tmp_path / "rec.bin", data, packet_bytes=16).read_bytes()
    bad = bytearray(rec)
    bad[0] ^= 0x02  # sequence 1 -> 3
    (tmp_path / "a.bin").write_bytes(bytes(bad))
    with pytest.raises(CaptureError, match=r"a\.bin: offset 0: packet header with sequence 3"):
        read_packets(tmp_path / "a.bin", packet_bytes=16)
    bad = bytearray(rec)
    bad[2 * 26 + 4] ^= 0x01  # the third packet's byte count
    (tmp_path / "p0.bin").write_bytes(bytes(bad[:40]))
    (tmp_path / "p1.bin").write_bytes(bytes(bad[40:]))
    with pytest.raises(CaptureError, match=r"p1\.bin: offset 12: packet header with sequence 3"):
        read_packets([tmp_path / "p0.bin", tmp_path / "p1.bin"], packet_bytes=16)
    # a capture size the packets overrun, or one no memory holds (a set-up's numFrames typo)
    with pytest.raises(CaptureError, match=r"rec\.bin: offset 26: packet with sequence 2 .*"):
        read_packets(tmp_path / "rec.bin", packet_bytes=16, total_bytes=16)
    with pytest.raises(CaptureError, match=r"would be 10{20} bytes \(total_bytes\)"):
        read_packets(tmp_path / "rec.bin", packet_bytes=16, total_bytes=10**20)


def test_process_cli_with_setup_and_packets(tmp_path, capsys):
    iq = _iq(SMALL, seed=1)
    setup_path = write_setup(tmp_path / "c.mmwave.json", SMALL, lanes=2)
    setup = read_setup(setup_path)
    data = np.frombuffer(encode_words(iq, setup).astype("<i2").tobytes(), np.uint8)
    rec = write_packets(tmp_path / "rec.bin", data, drop=[5])
    out = tmp_path / "map.nc"
    args = ["process", str(rec), "--setup", str(setup_path), "--packets", "--out", str(out)]
    with pytest.warns(DroppedPacketsWarning, match="1 dropped"):
        assert main([*args, "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "1 dropped: 1456 bytes zero-filled at byte 7280" in printed
    ds = load_map(out)
    assert "1 dropped" in json.loads(ds.attrs["config"])["packets"]
    # the frames after the lost packet are where they belong: equal to the intact capture's
    frame = setup.frame_nbytes
    first_bad, last_bad = 5 * 1456 // frame, (6 * 1456 - 1) // frame
    intact = process_capture(
        dca1000.write_capture(tmp_path / "plain.bin", iq, layout="4lane"), SMALL
    )
    good = [f for f in range(SMALL.frames) if not first_bad <= f <= last_bad]
    np.testing.assert_allclose(
        ds["intensity"].values[:, good], intact["intensity"].values[:, good], rtol=1e-5
    )
    # the lost bytes 7280-8735 are chirp 7 of frame 0 and chirp 0 of frame 1 (1024 bytes a
    # chirp): left out of those frames' means, which are the authors' profile (numpy here)
    # of the chirps that arrived
    used = ds["chirps_used"].values
    assert json.loads(ds.attrs["config"])["lost_chirps"] == 2
    assert used.tolist() == [7, 7] + [8] * (SMALL.frames - 2)
    for f, gone in ((0, 7), (1, 0)):
        x = np.delete(iq[f], gone, axis=0)  # (chirps, rx, samples)
        mag = np.abs(np.fft.fft(x, axis=-1))
        prof = np.roll(np.mean(mag / mag.max(axis=-1, keepdims=True), axis=0), -1, axis=-1)
        prof[:, :24] = 0.0
        np.testing.assert_allclose(ds["intensity"].values[:, f], prof, rtol=1e-4, atol=1e-6)
    # without --packets the size is wrong and the error says what it looks like
    assert (
        main(["process", str(rec), "--setup", str(setup_path), "--out", str(out), "--quiet"]) == 2
    )
    err = capsys.readouterr().err
    assert "not a whole number of frames" in err and "try --packets" in err
    # a set-up whose frame count the file does not hold
    doc = json.loads(setup_path.read_text())
    doc["mmWaveDevices"][0]["rfConfig"]["rlFrameCfg_t"]["numFrames"] = 13
    bad = _write(tmp_path, doc, "bad.mmwave.json")
    plain = tmp_path / "plain.bin"
    assert main(["process", str(plain), "--setup", str(bad), "--out", str(out), "--quiet"]) == 2
    assert "numFrames is 13 but the capture holds 12 frames" in capsys.readouterr().err
