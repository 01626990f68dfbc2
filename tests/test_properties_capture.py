"""Property-based tests (Hypothesis) of the raw-capture readers: DCA1000 captures
(:mod:`rotsim.io.dca1000`), mmWave Studio set-ups and word formats (:mod:`rotsim.io.setup`),
packet recordings (:mod:`rotsim.io.packets`, :func:`rotsim.pipeline.lost_chirps`) and the
``rotsim process`` command line on bad input.

Every property is derandomised (``tests/conftest.py``), so a failure reproduces from the
example it prints. The ``@example`` cases are the failures these properties found, kept as
regressions, and the packet losses users report.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rotsim import config as cfgmod
from rotsim.io import dca1000
from rotsim.io.dca1000 import CaptureError, encode, open_capture, write_capture
from rotsim.io.packets import HEADER_BYTES, read_packets, write_packets
from rotsim.io.setup import (
    CaptureSetup,
    decode_words,
    encode_words,
    read_setup,
    setup_dict,
    write_setup,
)
from rotsim.pipeline import lost_chirps

LAYOUTS = ("4lane", "2lane")
INT16 = st.integers(-32768, 32767)


def _split(raw: bytes, cuts: list[int], folder: Path, stem: str = "adc_data") -> list[Path]:
    """``raw`` cut at the byte offsets ``cuts`` into files ``stem_Raw_0.bin``, ..."""
    edges = [0, *sorted(set(cuts)), len(raw)]
    paths = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        p = folder / f"{stem}_Raw_{k}.bin"
        p.write_bytes(raw[a:b])
        paths.append(p)
    return paths


def _cuts(draw: Any, size: int, most: int = 3) -> list[int]:
    """Up to ``most`` distinct offsets strictly inside ``size`` bytes (no empty part)."""
    if size < 2:
        return []
    return sorted(draw(st.sets(st.integers(1, size - 1), max_size=most)))


# ---------------------------------------------------------------------------------------------
# 1. round trips


@st.composite
def captures(draw: Any) -> tuple[str, np.ndarray]:
    layout = draw(st.sampled_from(LAYOUTS))
    frames = draw(st.integers(1, 5))
    chirps = draw(st.integers(1, 3))
    rx = draw(st.integers(1, 4))
    samples = draw(st.integers(1, 4)) * (2 if layout == "2lane" else 1)
    shape = (frames, chirps, rx, samples)
    i = draw(hnp.arrays(np.int16, shape, elements=INT16))
    q = draw(hnp.arrays(np.int16, shape, elements=INT16))
    return layout, (i + 1j * q.astype(np.float32)).astype(np.complex64)


@given(cap=captures(), data=st.data())
def test_capture_round_trip_exact(cap: tuple[str, np.ndarray], data: st.DataObject) -> None:
    """Chunked writes, files split anywhere (even mid-word): read, chunks and read_words give
    back exactly the data."""
    layout, iq = cap
    frames, chirps, rx, samples = iq.shape
    bounds = sorted(data.draw(st.lists(st.integers(0, frames), max_size=4), label="chunk ends"))
    edges = [0, *bounds, frames]
    chunks = [iq[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]  # some empty
    as_generator = data.draw(st.booleans(), label="generator")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        one = write_capture(folder / "one.bin", (c for c in chunks) if as_generator else chunks,
                            layout=layout)  # fmt: skip
        raw = one.read_bytes()
        assert len(raw) == frames * dca1000.frame_nbytes(samples=samples, chirps=chirps, rx=rx)
        assert raw == encode(iq, layout=layout).astype("<i2").tobytes()
        parts = _split(raw, _cuts(data.draw, len(raw)), folder)  # even mid-word
        dims = dict(samples=samples, chirps=chirps, rx=rx, layout=layout)
        with open_capture(parts if len(parts) > 1 else parts[0], **dims) as c:
            assert c.shape == iq.shape
            np.testing.assert_array_equal(c.read(), iq)
            k = data.draw(st.integers(1, frames + 1), label="frames per chunk")
            got = list(c.chunks(k))
            assert [s for s, _ in got] == list(range(0, frames, k))
            np.testing.assert_array_equal(np.concatenate([x for _, x in got]), iq)
            np.testing.assert_array_equal(c.read_words(), encode(iq, layout=layout))
            a = data.draw(st.integers(-frames - 1, frames + 1), label="start")
            b = data.draw(st.integers(-frames - 1, frames + 1), label="stop")
            np.testing.assert_array_equal(c.read(a, b), iq[a:b])
            part = iq[a:b]
            words = encode(part, layout=layout) if len(part) else np.empty(0, np.int16)
            np.testing.assert_array_equal(c.read_words(a, b), words)
            n = data.draw(st.integers(1, frames), label="frames")
            with open_capture(parts, frames=n, **dims) as first:
                np.testing.assert_array_equal(first.read(), iq[:n])


def _setup(bits: int, complex_adc: bool, iq_swap: bool, lanes: int, shape: tuple[int, ...]):
    _, chirps, rx, samples = shape
    return CaptureSetup(77e9, 30e12, 1e-4, 6e-6, 6e-5, samples, 1e7, chirps, None, 0.04,
                        tuple(range(rx)), (0,), iq_swap=iq_swap, complex_adc=complex_adc,
                        adc_bits=bits, lanes=lanes)  # fmt: skip


@given(
    bits=st.sampled_from([12, 14, 16]),
    complex_adc=st.booleans(),
    iq_swap=st.booleans(),
    lanes=st.sampled_from([2, 4]),
    data=st.data(),
)
def test_setup_words_round_trip(
    bits: int, complex_adc: bool, iq_swap: bool, lanes: int, data: st.DataObject
) -> None:
    """encode_words then decode_words gives the samples back: exactly for complex ADC data
    within the ADC's range (saturated outside it), the real part for real ADC data (whose
    decoding is the analytic signal); 12/14-bit words sit in their low bits."""
    rx = 4 if lanes == 4 else data.draw(st.integers(1, 4), label="rx")
    even = lanes == 2 and complex_adc
    samples = data.draw(st.integers(1, 5), label="samples") * (2 if even else 1)
    samples = max(samples, 2)
    shape = (data.draw(st.integers(1, 3)), data.draw(st.integers(1, 3)), rx, samples)
    setup = _setup(bits, complex_adc, iq_swap, lanes, shape)
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    i = data.draw(hnp.arrays(np.int32, shape, elements=INT16), label="I").astype(np.float64)
    q = data.draw(hnp.arrays(np.int32, shape, elements=INT16), label="Q").astype(np.float64)
    iq = i + 1j * q if complex_adc else i
    words = encode_words(iq, setup)
    assert words.dtype == np.int16 and words.size == shape[0] * setup.words_per_frame
    if bits < 16:
        assert ((words.astype(np.int32) & 0xFFFF) < 1 << bits).all()  # the low bits only
    back = decode_words(words, setup)
    assert back.shape == shape and back.dtype == np.complex64
    want_re, want_im = np.clip(i, lo, hi), np.clip(q, lo, hi)
    if complex_adc:
        np.testing.assert_array_equal(back.real, want_re)
        np.testing.assert_array_equal(back.imag, want_im)
    else:
        np.testing.assert_array_equal(np.rint(back.real), want_re)
    # the same words as little-endian bytes (what a file holds)
    np.testing.assert_array_equal(decode_words(words.astype("<i2").tobytes(), setup), back)


@example(shape=(1, 3, 1, 4), lanes=2).via("encode_words took an iq of another shape")
@given(
    shape=st.tuples(st.integers(1, 2), st.integers(1, 3), st.integers(1, 4), st.integers(1, 4)),
    lanes=st.sampled_from([2, 4]),
)
def test_encode_words_rejects_another_shape(shape: tuple[int, int, int, int], lanes: int) -> None:
    """An iq whose (chirps, rx, samples) are not the set-up's is refused: before the fix
    encode_words wrote words that decode_words read as other samples (or could not read)."""
    setup = _setup(16, True, False, lanes, (1, 2, 4 if lanes == 4 else 2, 4))
    iq = np.zeros(shape)
    if shape[1:] == (setup.chirps, setup.rx, setup.samples):
        assert encode_words(iq, setup).size == shape[0] * setup.words_per_frame
        return
    with pytest.raises(CaptureError, match=r"iq has shape .* expected \(frames, 2, "):
        encode_words(iq, setup)


@st.composite
def radar_configs(draw: Any) -> tuple[cfgmod.RadarConfig, dict[str, Any]]:
    """A valid RadarConfig on mmWave Studio's grid (the export's precision) and the options of
    its set-up (lanes, IQ swap, real or complex ADC)."""
    lanes = draw(st.sampled_from([2, 4]))
    complex_adc = draw(st.booleans())
    rx = 4 if lanes == 4 else draw(st.integers(1, 4))
    samples = draw(st.integers(1, 256)) * (2 if lanes == 2 and complex_adc else 1)
    samples = max(samples, 2)
    chirps = draw(st.integers(1, 255))
    rate_ksps = draw(st.integers(1000, 25000))
    idle_ns = draw(st.integers(0, 200_000))
    adc_start_ns = draw(st.integers(0, 20_000))
    # the ramp holds the samples: ramp end >= adc start + samples / rate (in ns, rounded up)
    ramp_ns = adc_start_ns + math.ceil(samples * 1e6 / rate_ksps) + draw(st.integers(1, 50_000))
    chirp_100ns = math.ceil(chirps * (idle_ns + ramp_ns) / 100)
    period_100ns = chirp_100ns + draw(st.integers(1, 100_000))
    cfg = cfgmod.RadarConfig(
        samples=samples,
        chirps=chirps,
        frames=draw(st.integers(1, 2000)),
        rx=rx,
        adc_bits=draw(st.sampled_from([12, 14, 16])),
        f0_hz=draw(st.integers(76_000_000, 81_000_000)) * 1e3,
        slope_hz_per_s=draw(st.integers(1_000, 100_000)) * 1e9,
        idle_s=idle_ns * 1e-9,
        adc_start_s=adc_start_ns * 1e-9,
        ramp_end_s=ramp_ns * 1e-9,
        sample_rate_hz=rate_ksps * 1e3,
        frame_period_s=period_100ns * 1e-7,
        hpf1_hz=draw(st.sampled_from([175e3, 235e3, 350e3, 700e3])),
        hpf2_hz=draw(st.sampled_from([350e3, 700e3, 1.4e6, 2.8e6])),
        if_gain_db=float(draw(st.integers(0, 63))),
    )
    options = {"lanes": lanes, "iq_swap": draw(st.booleans()), "complex_adc": complex_adc}
    return cfg, options


CHIRP_FIELDS = ("f0_hz", "slope_hz_per_s", "idle_s", "adc_start_s", "ramp_end_s",
                "sample_rate_hz", "frame_period_s", "hpf1_hz", "hpf2_hz", "if_gain_db")  # fmt: skip


def _cf_json(lanes: int, bits: int, max_mb: float = 1024) -> dict[str, Any]:
    return {
        "DCA1000Config": {
            "lvdsMode": 1 if lanes == 4 else 2,
            "dataFormatMode": {12: 1, 14: 2, 16: 3}[bits],
            "captureConfig": {"filePrefix": "adc_data", "maxRecFileSize_MB": max_mb},
        }
    }


@given(made=radar_configs(), max_mb=st.integers(1, 4096))
def test_write_setup_read_setup_round_trip(
    made: tuple[cfgmod.RadarConfig, dict[str, Any]], max_mb: int
) -> None:
    """write_setup then read_setup (with the DCA1000's cf.json) gives back every field."""
    cfg, options = made
    with tempfile.TemporaryDirectory() as tmp:
        p = write_setup(Path(tmp) / "c.mmwave.json", cfg, **options)
        cf = Path(tmp) / "cf.json"
        cf.write_text(json.dumps(_cf_json(options["lanes"], cfg.adc_bits, max_mb)))
        s = read_setup(p, dca_config=cf)
    assert (s.samples, s.chirps, s.frames, s.rx) == (cfg.samples, cfg.chirps, cfg.frames, cfg.rx)
    assert s.rx_channels == tuple(range(cfg.rx)) and s.tx_channels == (0,)
    assert (s.lanes, s.iq_swap, s.complex_adc) == (
        options["lanes"],
        options["iq_swap"],
        options["complex_adc"],
    )
    assert s.adc_bits == cfg.adc_bits and s.max_file_mb == max_mb and s.source == str(p)
    assert s.rx_gain_db == float(cfg.if_gain_db)
    back = s.radar_config(cfg)
    for name in CHIRP_FIELDS:
        assert math.isclose(float(getattr(back, name)), float(getattr(cfg, name)),
                            rel_tol=1e-9, abs_tol=1e-15), name  # fmt: skip


# ---------------------------------------------------------------------------------------------
# 2. bad bytes: the documented error, naming the file and the byte count


@given(
    layout=st.sampled_from(LAYOUTS),
    dims=st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(1, 3)),
    sizes=st.lists(st.integers(0, 200), min_size=1, max_size=3),
    frames=st.none() | st.integers(1, 6),
    data=st.data(),
)
def test_capture_bad_sizes_give_capture_error(
    layout: str,
    dims: tuple[int, int, int],
    sizes: list[int],
    frames: int | None,
    data: st.DataObject,
) -> None:
    """Random bytes in files of random sizes: a capture of whole frames reads back exactly
    those bytes; anything else (an empty part, a fractional frame count, ``frames`` beyond
    the files) is a CaptureError naming the file and the byte count."""
    chirps, rx, half = dims
    samples = 2 * half if layout == "2lane" else half
    fb = dca1000.frame_nbytes(samples=samples, chirps=chirps, rx=rx)
    raw = [data.draw(st.binary(min_size=n, max_size=n), label=f"part {k}")
           for k, n in enumerate(sizes)]  # fmt: skip
    total = sum(sizes)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for k, b in enumerate(raw):
            paths.append(Path(tmp) / f"adc_data_Raw_{k}.bin")
            paths[-1].write_bytes(b)
        opened = None
        try:
            opened = open_capture(
                paths, samples=samples, chirps=chirps, rx=rx, layout=layout, frames=frames
            )
        except CaptureError as exc:
            msg = str(exc)
            empty = [p for p, n in zip(paths, sizes, strict=True) if n == 0]
            if empty:
                assert str(empty[0]) in msg and "0 bytes" in msg
            else:
                assert total % fb or (frames or 0) > total // fb
                assert str(paths[0]) in msg and f"{total} bytes" in msg and "expected" in msg
        if opened is not None:
            assert 0 not in sizes and total % fb == 0 and (frames or 0) <= total // fb
            joined = b"".join(raw)[: (frames or total // fb) * fb]
            want = dca1000.decode(joined, samples=samples, chirps=chirps, rx=rx, layout=layout)
            np.testing.assert_array_equal(opened.read(), want)
            opened.close()
    # the same bytes given to decode directly
    joined = b"".join(raw)
    try:
        x = dca1000.decode(joined, samples=samples, chirps=chirps, rx=rx, layout=layout)
    except CaptureError as exc:
        assert total == 0 or total % fb
        assert f"{total} bytes" in str(exc)
    else:
        assert x.shape == (total // fb, chirps, rx, samples)


@given(cap=captures(), data=st.data())
def test_capture_truncated_or_flipped(cap: tuple[str, np.ndarray], data: st.DataObject) -> None:
    """A capture cut short by any number of bytes is a CaptureError naming the file and its
    size; a flipped bit changes exactly one sample, by the bit's weight (nothing is shifted)."""
    layout, iq = cap
    frames, chirps, rx, samples = iq.shape
    dims = dict(samples=samples, chirps=chirps, rx=rx, layout=layout)
    with tempfile.TemporaryDirectory() as tmp:
        p = write_capture(Path(tmp) / "adc_data.bin", iq, layout=layout)
        raw = p.read_bytes()
        cut = data.draw(st.integers(1, len(raw) - 1) if len(raw) > 1 else st.just(1))
        p.write_bytes(raw[:-cut])
        fb = len(raw) // frames
        if cut % fb:
            with pytest.raises(CaptureError) as err:
                open_capture(p, **dims)
            assert str(p) in str(err.value) and f"{len(raw) - cut} bytes" in str(err.value)
        offset = data.draw(st.integers(0, len(raw) - 1), label="byte")
        bit = data.draw(st.integers(0, 7), label="bit")
        flipped = bytearray(raw)
        flipped[offset] ^= 1 << bit
        p.write_bytes(bytes(flipped))
        with open_capture(p, **dims) as c:
            diff = c.read() - iq
    changed = np.flatnonzero(diff)
    assert changed.size == 1  # one sample, where the word is: nothing shifted
    assert abs(diff.ravel()[changed[0]]) == 1 << (bit + 8 * (offset % 2))


@given(
    kind=st.sampled_from(["shape", "nan", "dims", "odd", "raises"]),
    k=st.integers(0, 3),
    layout=st.sampled_from(LAYOUTS),
)
def test_write_capture_failure_leaves_nothing(kind: str, k: int, layout: str) -> None:
    """A bad chunk after ``k + 1`` good ones (or the iterable raising) is an error and leaves
    no file, not even a partial one, and no temporary file."""
    good = np.ones((2, 2, 2, 4), dtype=np.complex64)
    bad = {
        "shape": np.ones((2, 3, 2, 4)),
        "nan": np.full((1, 2, 2, 4), np.nan),
        "dims": np.ones((2, 2, 4)),
        "odd": np.ones((1, 2, 2, 3)),
    }
    error = {"nan": ValueError, "raises": OSError}.get(kind, CaptureError)

    def chunks():
        yield from [good] * (k + 1)
        if kind == "raises":
            raise OSError("the simulation failed")
        yield bad[kind]

    with tempfile.TemporaryDirectory() as tmp:
        with pytest.raises(error):
            write_capture(Path(tmp) / "adc_data.bin", chunks(), layout=layout)
        assert list(Path(tmp).iterdir()) == []


# ---------------------------------------------------------------------------------------------
# set-up files: random bytes, mutated values, missing keys, wrong types


SEED_CFG = cfgmod.RadarConfig(samples=16, chirps=4, frames=6, rx=4)


def _seed(lanes: int = 2) -> dict[str, Any]:
    return setup_dict(SEED_CFG, lanes=lanes)


@example(raw=b"\xff\xfe\x00").via("random bytes: UnicodeDecodeError, not CaptureError")
@example(raw=b"1" * 5000).via("an int of 5000 digits: ValueError from json, not CaptureError")
@example(raw=b"[" * 100_000).via("deep nesting: RecursionError")
@example(raw=b"\xef\xbb\xbf{}").via("a UTF-8 BOM: the JSON after it is read (and lacks keys)")
@given(raw=st.binary(max_size=200) | st.text(max_size=60).map(str.encode))
def test_setup_random_bytes_give_capture_error(raw: bytes) -> None:
    """Random bytes as the set-up or as the cf.json: a CaptureError naming the file."""
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "capture.mmwave.json"
        p.write_bytes(raw)
        with pytest.raises(CaptureError) as err:
            read_setup(p)
        assert str(p) in str(err.value) and "\n" not in str(err.value)
        good = Path(tmp) / "good.mmwave.json"
        good.write_text(json.dumps(_seed()))
        with pytest.raises(CaptureError) as err:
            read_setup(good, dca_config=p)
        assert str(p) in str(err.value)


BAD_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["0xZZ", "-0x1", "0x10000", "1e3", "NaN"]),
    st.lists(st.integers(0, 3), max_size=2),
    st.dictionaries(st.sampled_from(["a", "fmt"]), st.integers(), max_size=1),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 10**30, -(10**30), 2**64]),
    st.sampled_from([10**400, -1, -1.5, 0, 0.5, 1e300]),
    st.integers(-5, 70000),
    st.floats(-1e6, 1e6, allow_nan=False),
)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path into ``doc`` (keys and list indices), containers included."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def _dotted(path: tuple) -> str:
    """A path as the reader's messages write it: ``mmWaveDevices[0].rfConfig.rlChanCfg_t``."""
    return "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in path).lstrip(".")


@st.composite
def mutations(draw: Any) -> tuple[dict, dict, list[tuple[str, tuple, Any]]]:
    lanes = draw(st.sampled_from([2, 4]))
    doc, cf = _seed(lanes), _cf_json(lanes, 16)
    edits = []
    for _ in range(draw(st.integers(1, 2))):
        which = draw(st.sampled_from(["setup", "setup", "setup", "cf"]))
        target = doc if which == "setup" else cf
        paths = _paths(target)
        if not paths:
            continue  # an earlier edit emptied it
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["delete", "replace", "replace"]))
        value = draw(BAD_VALUES) if op == "replace" else None
        parent = target
        try:
            for key in path[:-1]:
                parent = parent[key]
            if op == "delete":
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed or replaced the path
        edits.append((which, path, value))
    return doc, cf, edits


def _json(doc: Any) -> str:
    return json.dumps(doc, allow_nan=True)


PROF = ("mmWaveDevices", 0, "rfConfig", "rlProfiles", 0, "rlProfileCfg_t")
CHAN = ("mmWaveDevices", 0, "rfConfig", "rlChanCfg_t")


def _edited(*edits: tuple[str, tuple, Any]) -> tuple[dict, dict, list[tuple[str, tuple, Any]]]:
    """The seed set-up (2 lanes) and cf.json with values replaced: an explicit example."""
    doc, cf = _seed(2), _cf_json(2, 16)
    for which, path, value in edits:
        parent = doc if which == "setup" else cf
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = value
    return doc, cf, list(edits)


# what the property found (each was read without an error, or raised another exception)
@example(_edited(("setup", (*PROF, "startFreqConst_GHz"), 10**30))).via(
    "TypeError from np.isfinite on an int beyond float's range"
)
@example(_edited(("setup", (*PROF, "idleTimeConst_usec"), -1.0))).via(
    "read, then ConfigError in the pipeline naming neither the file nor the field"
)
@example(_edited(("setup", (*PROF, "adcStartTimeConst_usec"), 59))).via(
    "read, then ConfigError: the samples end after the ramp"
)
@example(_edited(("setup", (*CHAN, "txChannelEn"), -1))).via("read as Tx 0-15")
@example(_edited(("setup", (*CHAN, "txChannelEn"), "0x100"))).via("read as Tx 9")
@example(_edited(("cf", ("DCA1000Config", "captureConfig", "maxRecFileSize_MB"), -5))).via(
    "a negative file size read"
)
@example(
    made=(
        {"mmWaveDevices": []},
        _cf_json(2, 16),
        [("setup", ("mmWaveDevices",), [])],
    )
).via("an empty device list")
@given(made=mutations())
def test_setup_mutations_give_capture_error_naming_the_field(
    made: tuple[dict, dict, list[tuple[str, tuple, Any]]],
) -> None:
    """A real set-up (write_setup's) and cf.json with keys deleted or values replaced by
    strings, lists, dicts, null, NaN, huge or negative numbers: either read into a set-up the
    pipeline can run, or a CaptureError naming the file, the path of a field edited (or of a
    field inside it), and what was expected; never another exception."""
    doc, cf, edits = made
    with tempfile.TemporaryDirectory() as tmp:
        p, q = Path(tmp) / "capture.mmwave.json", Path(tmp) / "cf.json"
        p.write_text(_json(doc))
        q.write_text(_json(cf))
        try:
            s = read_setup(p, dca_config=q)
        except CaptureError as exc:
            msg = str(exc)
            assert "\n" not in msg
            files = {str(p) if w == "setup" else str(q) for w, _, _ in edits}
            assert any(f in msg for f in files), msg
            assert any(_dotted(path) in msg for _, path, _ in edits), (msg, edits)
            assert any(w in msg for w in ("expected", "missing", "must be")), msg
            return
    # accepted: a set-up the pipeline can run
    for name in ("f0_hz", "slope_hz_per_s", "idle_s", "adc_start_s", "ramp_end_s",
                 "sample_rate_hz", "frame_period_s"):  # fmt: skip
        assert math.isfinite(getattr(s, name)), name
    assert s.samples >= 2 and s.chirps >= 1 and (s.frames is None or s.frames >= 1)
    assert set(s.rx_channels) <= {0, 1, 2, 3} and s.rx >= 1
    assert s.tx_channels and set(s.tx_channels) <= {0, 1, 2}
    assert s.adc_bits in (12, 14, 16) and s.lanes in (2, 4)
    assert s.rx_gain_db is None or 0 <= s.rx_gain_db <= 63
    assert s.max_file_mb is None or s.max_file_mb > 0
    s.radar_config()


# ---------------------------------------------------------------------------------------------
# 3. packet recordings: decoded exactly, or the lost bytes reported


@dataclass
class Recording:
    """A packet recording to build: data, packet size, the records in file order as
    ``(sequence, variant)`` (variant 0: the packet's data, k > 0: altered), a cut (the file's
    length, None: whole), the parts it is split into, and the frame shape."""

    data: bytes
    packet_bytes: int
    records: list[tuple[int, int]]
    cut: int | None
    known_total: bool
    chirp_bytes: int
    chirps: int
    splits: list[int]
    pad: bool = False

    def __repr__(self) -> str:  # the examples' data by name, not 10 kB of bytes
        n = len(self.data)
        data = f"STORY[:{n}]" if self.data == STORY[:n] and n > 64 else repr(self.data)
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if k != "data")
        return f"Recording(data={data}, {fields})"

    def _repr_pretty_(self, printer: Any, cycle: bool) -> None:  # Hypothesis prints this
        printer.text(repr(self))

    def payload(self, seq: int, variant: int) -> bytes:
        pb = self.packet_bytes
        b = bytearray(self.data[(seq - 1) * pb : seq * pb])
        if variant:
            b[(7 * variant) % len(b)] ^= 1 + (37 * variant) % 255
        return bytes(b)

    def raw(self) -> bytes:
        pb = self.packet_bytes
        out = b"".join(
            seq.to_bytes(4, "little") + ((seq - 1) * pb).to_bytes(6, "little")
            + self.payload(seq, v)
            for seq, v in self.records
        )  # fmt: skip
        return out if self.cut is None else out[: self.cut]


def recording(pb, data, records, *, cut=None, known=True, chirp_bytes=None, chirps=1, pad=False):
    return Recording(data, pb, records, cut, known, chirp_bytes or len(data), chirps, [], pad)


@st.composite
def recordings(draw: Any) -> Recording:
    pb = draw(st.integers(1, 40))
    chirp_bytes = draw(st.integers(1, 3 * pb))
    chirps = draw(st.integers(1, 4))
    frames = draw(st.integers(1, 4))
    size = chirp_bytes * chirps * frames
    data = draw(st.binary(min_size=size, max_size=size))
    last = -(-size // pb)
    seqs = list(range(1, last + 1))
    drop = draw(st.sets(st.sampled_from(seqs), max_size=min(4, last)))
    dups = draw(st.lists(st.tuples(st.sampled_from(seqs), st.integers(0, 3)), max_size=4))
    # an altered copy only beside the packet's own (alone it would just be other data)
    dups = [(s, 0 if s in drop else v) for s, v in dups]
    records = draw(st.permutations([(s, 0) for s in seqs if s not in drop] + dups))
    known = draw(st.booleans())
    if not known and size % pb:
        # without the capture's size a short packet can only be the last record
        records = [r for r in records if r[0] != last]
        if last not in drop:
            records.append((last, 0))
    rec = Recording(data, pb, list(records), None, known, chirp_bytes, chirps, [])
    n = len(rec.raw())
    if n and draw(st.booleans()):
        rec.cut = draw(st.integers(1, n))
    rec.splits = _cuts(draw, len(rec.raw()), 2)
    rec.pad = draw(st.booleans())
    return rec


def _model(rec: Recording) -> dict[str, Any] | None:
    """What a correct reader returns, worked out from the records (None: no complete packet)."""
    pb, size = rec.packet_bytes, len(rec.data)
    length = len(rec.raw())
    pos, present, cut = 0, [], 0  # present: (seq, payload received) in file order
    for seq, v in rec.records:
        body = rec.payload(seq, v)
        whole = HEADER_BYTES + len(body)
        if pos >= length:
            break
        got = min(whole, length - pos)
        if got < whole:
            cut = got
        if got > HEADER_BYTES:
            present.append((seq, body[: got - HEADER_BYTES]))
        pos += whole
    if not present:
        return None
    copies: dict[int, list[bytes]] = {}
    reordered = top = 0
    for seq, body in present:
        if seq not in copies:
            reordered += seq < top
            top = max(top, seq)
            copies[seq] = []
        copies[seq].append(body)
    if not rec.known_total and cut > HEADER_BYTES:
        seq, body = present[-1]
        ends = (seq - 1) * pb + len(body)
        on_frame = not rec.pad or ends % (rec.chirp_bytes * rec.chirps) == 0
        if seq == top and len(body) == max(len(b) for b in copies[seq]) and on_frame:
            cut = 0  # a short last record ending a frame: the final packet, as far as known
    kept = {}
    for seq, bodies in copies.items():
        longest = max(bodies, key=len)
        if all(longest[: len(b)] == b for b in bodies):
            kept[seq] = longest
    if rec.known_total:
        end = size
    else:
        end = max((s - 1) * pb + len(max(b, key=len)) for s, b in copies.items())
        unit = rec.chirp_bytes * rec.chirps
        if rec.pad and cut and end % unit:
            end += unit - end % unit
    good = np.zeros(end, dtype=bool)
    expect = np.zeros(end, dtype=np.uint8)  # the data, or an altered copy the cut left alone
    for seq, body in kept.items():
        good[(seq - 1) * pb : (seq - 1) * pb + len(body)] = True
        expect[(seq - 1) * pb : (seq - 1) * pb + len(body)] = np.frombuffer(body, np.uint8)
    final = -(-size // pb) if rec.known_total else top
    return {
        "end": end,
        "good": good,
        "expect": expect,
        "packets": len(present),
        "dropped": final - len(copies),
        "duplicates": sum(len(b) - 1 for s, b in copies.items() if s in kept),
        "conflicts": len(copies) - len(kept),
        "reordered": reordered,
        "truncated": cut,
    }


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    out, k = [], 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j < mask.size and mask[j]:
                j += 1
            out.append((k, j - k))
            k = j
        else:
            k += 1
    return out


STORY = bytes(range(256)) * 40  # 10240 bytes: 7 DCA1000 packets and a short one


@example(recording(1456, STORY[:4096], [(1, 0), (2, 0), (3, 0)], chirp_bytes=1024, chirps=2))
@example(  # a frame split across a packet boundary, the packet after it lost
    recording(1456, STORY[:6144], [(1, 0), (2, 0), (4, 0), (5, 0)], chirp_bytes=1024, chirps=3)
)
@example(  # a packet lost exactly at a frame boundary (frames of 1456 bytes)
    recording(1456, STORY[: 4 * 1456], [(1, 0), (3, 0), (4, 0)], chirp_bytes=728, chirps=2)
)
@example(  # out of order: was "not a DCA1000 packet recording ... or out of order"
    recording(
        1456,
        STORY,
        [(1, 0), (3, 0), (2, 0), (4, 0), (8, 0), (5, 0), (6, 0), (7, 0)],
        chirp_bytes=1024,
        chirps=2,
    )  # fmt: skip
)
@example(  # an identical duplicate, and one with other data
    recording(
        1456,
        STORY,
        [(1, 0), (2, 0), (2, 0), (3, 0), (3, 1), (4, 0), (5, 0), (6, 0), (7, 0), (8, 0)],
        chirp_bytes=1024,
        chirps=2,
    )  # fmt: skip
)
@example(  # cut mid-header: was "too short for a packet"
    recording(
        1456, STORY[:4096], [(1, 0), (2, 0), (3, 0)], cut=2 * 1466 + 4, chirp_bytes=1024, chirps=2
    )  # fmt: skip
)
@example(  # cut mid-packet, the capture's size known
    recording(
        1456, STORY[:4096], [(1, 0), (2, 0), (3, 0)], cut=1466 + 700, chirp_bytes=1024, chirps=2
    )  # fmt: skip
)
@example(  # cut mid-header, size unknown: the cut frame is zero-filled to its end
    recording(
        16,
        STORY[:48],
        [(1, 0), (2, 0), (3, 0)],
        cut=26 + 26 + 5,
        known=False,
        chirp_bytes=12,
        chirps=2,
        pad=True,
    )  # fmt: skip
)
@given(rec=recordings())
def test_packet_recording_decoded_or_gaps_reported(rec: Recording) -> None:
    """Drops, permutations, duplicates (equal or not) and a cut anywhere: the stream equals
    the data outside the reported gaps, every lost byte is in a gap (zero-filled), the report
    counts what happened, and lost_chirps marks exactly the chirps a gap touches."""
    want = _model(rec)
    unit = rec.chirp_bytes * rec.chirps
    total = len(rec.data) if rec.known_total else None
    with tempfile.TemporaryDirectory() as tmp:
        raw = rec.raw()
        parts = _split(raw, rec.splits, Path(tmp), "rec")
        if want is None:
            with pytest.raises(CaptureError) as err:
                read_packets(parts, packet_bytes=rec.packet_bytes, total_bytes=total,
                             frame_nbytes=unit if rec.pad else None)  # fmt: skip
            assert str(parts[0]) in str(err.value)
            return
        stream, report = read_packets(
            parts,
            packet_bytes=rec.packet_bytes,
            total_bytes=total,
            frame_nbytes=unit if rec.pad else None,
        )
    good = want["good"]
    assert stream.size == want["end"]
    np.testing.assert_array_equal(stream[good], want["expect"][good])
    if all(v == 0 for _, v in rec.records):
        data = np.frombuffer(rec.data, dtype=np.uint8)[: stream.size]
        np.testing.assert_array_equal(
            stream[: data.size][good[: data.size]], data[good[: data.size]]
        )
    assert not stream[~good].any()
    assert report.gaps == _runs(~good)
    assert report.missing_bytes == int((~good).sum())
    assert (report.packets, report.dropped, report.duplicates, report.conflicts) == (
        want["packets"],
        want["dropped"],
        want["duplicates"],
        want["conflicts"],
    )
    assert report.reordered == want["reordered"]
    assert report.truncated_bytes == want["truncated"]
    text = str(report)
    for count, words in ((report.dropped, "dropped"), (report.duplicates, "duplicates ignored"),
                         (report.conflicts, "received twice with different data"),
                         (report.reordered, "out of order")):  # fmt: skip
        said = re.search(rf"\b(\d+) {words}", text)
        assert (int(said.group(1)) if said else 0) == count, text
    assert ("ends inside a packet" in text) == bool(report.truncated_bytes), text
    if report.missing_bytes:
        assert f"{report.missing_bytes} bytes zero-filled at byte {report.gaps[0][0]}" in text
    frames = stream.size // unit
    ok = lost_chirps(report.gaps, frames=frames, chirps=rec.chirps, frame_nbytes=unit)
    per = rec.chirp_bytes
    touched = [bool(good[k * per : (k + 1) * per].all()) for k in range(frames * rec.chirps)]
    assert ok.ravel().tolist() == touched


@given(
    pb=st.integers(1, 40),
    size=st.integers(1, 200),
    known=st.booleans(),
    data=st.data(),
)
def test_packet_header_corruption_names_offset(
    pb: int, size: int, known: bool, data: st.DataObject
) -> None:
    """A flipped bit in any header is a CaptureError naming the file and that header's offset
    (in the part it lies in); random bytes are an error naming the file, or a recording."""
    payload = data.draw(st.binary(min_size=size, max_size=size), label="data")
    last = -(-size // pb)
    rec = recording(pb, payload, [(s, 0) for s in range(1, last + 1)], known=known)
    raw = bytearray(rec.raw())
    k = data.draw(st.integers(0, last - 1), label="header")
    at = k * (HEADER_BYTES + pb)
    raw[at + data.draw(st.integers(0, HEADER_BYTES - 1))] ^= 1 << data.draw(st.integers(0, 7))
    splits = _cuts(data.draw, len(raw), 2)
    with tempfile.TemporaryDirectory() as tmp:
        parts = _split(bytes(raw), splits, Path(tmp), "rec")
        with pytest.raises(CaptureError) as err:
            read_packets(parts, packet_bytes=pb, total_bytes=size if known else None)
        edges = [0, *splits]
        j = max(i for i, e in enumerate(edges) if e <= at)
        assert f"{parts[j]}: offset {at - edges[j]}" in str(err.value), str(err.value)
        noise = data.draw(st.binary(max_size=60), label="noise")
        (Path(tmp) / "noise.bin").write_bytes(noise)
        try:
            stream, report = read_packets(Path(tmp) / "noise.bin", packet_bytes=pb)
        except CaptureError as exc:
            assert str(Path(tmp) / "noise.bin") in str(exc)
        else:  # noise that is a packet recording (a valid header first)
            assert report.packets >= 1 and stream.size >= 1


# ---------------------------------------------------------------------------------------------
# 4. the command line on bad captures and set-ups: exit status 2 and one line


CLI_CFG = cfgmod.RadarConfig(samples=8, chirps=2, frames=3, rx=4)
READ_PROFILE = ["startFreqConst_GHz", "idleTimeConst_usec", "adcStartTimeConst_usec",
                "rampEndTime_usec", "freqSlopeConst_MHz_usec", "numAdcSamples",
                "digOutSampleRate"]  # fmt: skip


@st.composite
def bad_inputs(draw: Any) -> tuple[str, int, int, dict[str, Any]]:
    """(kind, lanes, seed, what to spoil): a capture or set-up that ``rotsim process``
    must refuse."""
    kind = draw(st.sampled_from(["setup-bytes", "setup-field", "setup-chirp", "capture-cut",
                                 "capture-noise", "packets-flip", "packets-lost-and-cut",
                                 "cf", "missing"]))  # fmt: skip
    n = 3 * 2 * 4 * 8 * 4  # CLI_CFG's capture: 768 bytes
    spoil: dict[str, Any] = {
        "setup-bytes": lambda: {"bytes": draw(st.binary(max_size=80))},
        "setup-field": lambda: {
            "field": draw(st.sampled_from([*READ_PROFILE, "(all)"])),
            "value": draw(st.one_of(st.none(), st.text(max_size=4), st.lists(st.none()))),
        },
        "setup-chirp": lambda: {
            "field": (f := draw(st.sampled_from(sorted(BAD_CHIRP)))),
            "value": draw(st.sampled_from(BAD_CHIRP[f])),
        },
        "capture-cut": lambda: {"cut": draw(st.integers(1, n - 1))},
        "capture-noise": lambda: {"size": draw(st.integers(1, 3 * n).filter(lambda k: k != n))},
        "packets-flip": lambda: {"byte": draw(st.integers(0, 9)), "bit": draw(st.integers(0, 7))},
        # cut on a packet boundary (768 - cut a multiple of 100) that is no frame boundary:
        # nothing says a packet was cut, so the data are not whole frames (a cut inside a
        # packet is zero-filled to the frame's end instead, and processed)
        "packets-lost-and-cut": lambda: {"cut": 68 + 100 * draw(st.integers(0, 6))},
        "cf": lambda: {
            "key": draw(st.sampled_from(["lvdsMode", "dataFormatMode"])),
            "value": draw(st.sampled_from([0, 4, "1", None, [1]])),
        },
        "missing": dict,
    }[kind]()
    return kind, draw(st.sampled_from([2, 4])), draw(st.integers(0, 2**16)), spoil


# values that are numbers of the right type but not a chirp the device (or the pipeline) runs
BAD_CHIRP = {
    "idleTimeConst_usec": [-1.0, 2e6],
    "adcStartTimeConst_usec": [59.5, -3.0],
    "startFreqConst_GHz": [10**30, 0.5, 1e300],
    "rampEndTime_usec": [1e-3],
    "digOutSampleRate": [1.0],
}


@settings(max_examples=10, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                  HealthCheck.too_slow])  # fmt: skip
@example(case=("setup-chirp", 2, 0, {"field": "idleTimeConst_usec", "value": -1.0})).via(
    "accepted by read_setup; ConfigError from the pipeline, naming neither file nor field"
)
@example(case=("capture-cut", 4, 0, {"cut": 5})).via("the size error did not name the file")
@example(case=("packets-lost-and-cut", 2, 0, {"cut": 168})).via(
    "DroppedPacketsWarning before the size error: a traceback (or two more lines)"
)
@given(case=bad_inputs())
def test_cli_bad_inputs_one_line_exit_2(
    case: tuple[str, int, int, dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    """``rotsim process CAPTURE --setup FILE`` on a bad capture, set-up or cf.json: exit
    status 2 and exactly one line on stderr, naming the file at fault."""
    from experiments.cli import main

    kind, lanes, seed, spoil = case
    capsys.readouterr()
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        setup_path = write_setup(folder / "adc_data.mmwave.json", CLI_CFG, lanes=lanes)
        setup = read_setup(setup_path)
        shape = (CLI_CFG.frames, CLI_CFG.chirps, CLI_CFG.rx, CLI_CFG.samples)
        iq = rng.integers(-500, 500, shape) + 1j * rng.integers(-500, 500, shape)
        raw = encode_words(iq, setup).astype("<i2").tobytes()
        capture = folder / "adc_data.bin"
        capture.write_bytes(raw)
        doc = json.loads(setup_path.read_text())
        prof = doc["mmWaveDevices"][0]["rfConfig"]["rlProfiles"][0]["rlProfileCfg_t"]
        extra: list[str] = []
        at_fault = setup_path if kind.startswith("setup") else capture
        if kind == "setup-bytes":
            setup_path.write_bytes(spoil["bytes"])
        elif kind in ("setup-field", "setup-chirp"):
            if spoil["field"] == "(all)":
                doc["mmWaveDevices"][0]["rfConfig"]["rlProfiles"] = spoil["value"]
            else:
                prof[spoil["field"]] = spoil["value"]
            setup_path.write_text(json.dumps(doc))
        elif kind == "capture-cut":
            capture.write_bytes(raw[: -spoil["cut"]])
        elif kind == "capture-noise":
            capture.write_bytes(rng.integers(0, 256, spoil["size"], dtype=np.uint8).tobytes())
        elif kind == "packets-flip":
            rec = recording(1456, raw, [(1, 0)])
            b = bytearray(rec.raw())
            b[spoil["byte"]] ^= 1 << spoil["bit"]
            capture.write_bytes(bytes(b))
            extra = ["--packets"]
        elif kind == "packets-lost-and-cut":
            # numFrames 0 (until stopped), a packet lost and the data not whole frames (cut
            # where a packet ends)
            doc["mmWaveDevices"][0]["rfConfig"]["rlFrameCfg_t"]["numFrames"] = 0
            setup_path.write_text(json.dumps(doc))
            short = raw[: -spoil["cut"]]
            last = -(-len(short) // 100)
            rec = recording(100, short, [(s, 0) for s in range(1, last + 1) if s != 2])
            capture.write_bytes(rec.raw())
            extra = ["--packets", "--packet-bytes", "100"]
        elif kind == "cf":
            cf = _cf_json(lanes, 16)
            cf["DCA1000Config"][spoil["key"]] = spoil["value"]
            at_fault = folder / "cf.json"
            at_fault.write_text(json.dumps(cf))
            extra = ["--dca-config", str(at_fault)]
        else:
            capture.unlink()
        out = folder / "map.nc"
        argv = ["process", str(capture), "--setup", str(setup_path), "--out", str(out), "--quiet"]
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a warning before the error would be more lines
            code = main([*argv, *extra])
        err = capsys.readouterr().err
        assert code == 2, err
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("rotsim process: error: "), err
        assert str(at_fault) in lines[0], (kind, lines[0])
        assert not out.exists()


def test_setup_dict_refuses_what_a_set_up_cannot_hold() -> None:
    # regression: an IF gain of 70 dB was written as rxGain_dB 0x6 (70 & 0x3F): read back
    # as 6 dB without a word; and 8 receivers as rxChannelEn 0xff, which read_setup refuses
    with pytest.raises(ValueError, match="rxGain_dB holds 0-63 dB"):
        setup_dict(cfgmod.replace(SEED_CFG, if_gain_db=70.0), lanes=2)
    with pytest.raises(ValueError, match="4 receivers"):
        setup_dict(cfgmod.replace(SEED_CFG, rx=8), lanes=2)


def test_real_adc_words_refuse_non_finite() -> None:
    # regression: a real set-up's words cast NaN to an arbitrary int16 (numpy's cast warning
    # only); the complex path already raised ValueError
    setup = _setup(16, False, False, 2, (1, 1, 1, 4))
    with pytest.raises(ValueError, match="non-finite"):
        encode_words(np.full((1, 1, 1, 4), np.nan), setup)


def test_a_cut_inside_the_last_packets_data_is_reported_with_frame_nbytes(tmp_path) -> None:
    """Regression (found in review): without total_bytes, a recording cut inside its last
    packet's data looked like a short final packet, so frame_nbytes never filled the cut
    frame and the capture was refused as not whole frames. A capture is whole frames: a
    last packet ending off a frame boundary was cut."""
    data = np.arange(100, dtype=np.uint8)
    path = write_packets(tmp_path / "rec.bin", data, packet_bytes=16)
    raw = path.read_bytes()
    path.write_bytes(raw[: 3 * (HEADER_BYTES + 16) + HEADER_BYTES + 5])  # 5 bytes into packet 4
    stream, report = read_packets(path, packet_bytes=16, frame_nbytes=40)
    assert stream.size == 80  # the frame the cut fell in, filled to its end
    np.testing.assert_array_equal(stream[:53], data[:53])
    assert report.gaps == [(53, 27)] and not stream[53:].any()
    assert report.truncated_bytes > 0
    # a last packet that ends a frame is the capture's final one, as far as can be told
    path.write_bytes(raw[: 5 * (HEADER_BYTES + 16)])  # 80 bytes: two whole frames
    stream, report = read_packets(path, packet_bytes=16, frame_nbytes=40)
    assert stream.size == 80 and report.gaps == [] and report.truncated_bytes == 0
