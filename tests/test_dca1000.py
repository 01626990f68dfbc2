"""Tests for rotsim.io.dca1000 (DCA1000 raw capture I/O)."""

from __future__ import annotations

import doctest
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rotsim.io import dca1000
from rotsim.io.dca1000 import (
    CaptureError,
    decode,
    encode,
    frame_nbytes,
    open_capture,
    write_capture,
)

LAYOUTS = ("4lane", "2lane")
GOLDEN = Path(__file__).parent / "golden" / "reference_small.bin"


def random_iq(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Complex array with int16-valued real and imaginary parts (full range)."""
    re = rng.integers(-32768, 32767, size=shape, endpoint=True)
    im = rng.integers(-32768, 32767, size=shape, endpoint=True)
    return (re + 1j * im).astype(np.complex64)


def hand_iq(frames: int, chirps: int, rx: int, samples: int) -> np.ndarray:
    """I = 1000 f + 100 c + 10 (r+1) + n, Q = -I: every sample is distinguishable."""
    f, c, r, n = np.meshgrid(
        np.arange(frames), np.arange(chirps), np.arange(rx), np.arange(samples), indexing="ij"
    )
    i = 1000 * f + 100 * c + 10 * (r + 1) + n
    return (i - 1j * i).astype(np.complex64)


# ---------------------------------------------------------------------------------------------
# frame size


def test_frame_nbytes() -> None:
    assert frame_nbytes(samples=256, chirps=128, rx=4) == 256 * 128 * 4 * 4
    assert frame_nbytes(samples=1, chirps=1, rx=1) == 4
    assert frame_nbytes(samples=np.int64(2), chirps=3, rx=1) == 24  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# hand-built word sequences, straight from the layout description


def test_4lane_hand_built_words() -> None:
    # 1 frame, 1 chirp, 4 rx, 2 samples: per sample time I of Rx1..Rx4 then Q of Rx1..Rx4.
    iq = hand_iq(1, 1, 4, 2)
    expected = [
        10, 20, 30, 40, -10, -20, -30, -40,  # n = 0
        11, 21, 31, 41, -11, -21, -31, -41,  # n = 1
    ]  # fmt: skip
    words = encode(iq, layout="4lane")
    assert words.dtype == np.int16
    assert words.tolist() == expected
    back = decode(np.array(expected, dtype=np.int16), samples=2, chirps=1, rx=4, layout="4lane")
    np.testing.assert_array_equal(back, iq)


def test_2lane_hand_built_words() -> None:
    # 1 frame, 1 chirp, 2 rx, 4 samples: Rx1 block then Rx2 block, each I(n) I(n+1) Q(n) Q(n+1).
    iq = hand_iq(1, 1, 2, 4)
    expected = [
        10, 11, -10, -11, 12, 13, -12, -13,  # Rx1
        20, 21, -20, -21, 22, 23, -22, -23,  # Rx2
    ]  # fmt: skip
    words = encode(iq, layout="2lane")
    assert words.dtype == np.int16
    assert words.tolist() == expected
    back = decode(np.array(expected, dtype=np.int16), samples=4, chirps=1, rx=2, layout="2lane")
    np.testing.assert_array_equal(back, iq)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_frames_then_chirps_order(layout: str) -> None:
    # 2 frames x 2 chirps x 1 rx x 2 samples: chirps back to back within a frame, then frames.
    iq = hand_iq(2, 2, 1, 2)
    if layout == "4lane":  # per sample: I, Q
        per_chirp = lambda b: [b, -b, b + 1, -(b + 1)]  # noqa: E731
    else:  # per pair: I(0) I(1) Q(0) Q(1)
        per_chirp = lambda b: [b, b + 1, -b, -(b + 1)]  # noqa: E731
    expected = per_chirp(10) + per_chirp(110) + per_chirp(1010) + per_chirp(1110)
    assert encode(iq, layout=layout).tolist() == expected  # type: ignore[arg-type]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_file_bytes_are_little_endian(tmp_path: Path, layout: str) -> None:
    iq = hand_iq(1, 1, 4, 2) * 300  # values above 255 so byte order matters
    path = write_capture(tmp_path / "adc_data.bin", iq, layout=layout)  # type: ignore[arg-type]
    raw = path.read_bytes()
    words = encode(iq, layout=layout)  # type: ignore[arg-type]
    assert raw == struct.pack(f"<{words.size}h", *words.tolist())


# ---------------------------------------------------------------------------------------------
# round trips and quantisation


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("shape", [(1, 1, 1, 2), (3, 5, 4, 8), (2, 3, 3, 6)])
def test_encode_decode_round_trip(layout: str, shape: tuple[int, int, int, int]) -> None:
    rng = np.random.default_rng(1234)
    iq = random_iq(rng, shape)
    words = encode(iq, layout=layout)  # type: ignore[arg-type]
    assert words.shape == (np.prod(shape) * 2,)
    out = decode(words, samples=shape[3], chirps=shape[1], rx=shape[2], layout=layout)  # type: ignore[arg-type]
    assert out.dtype == np.complex64
    assert out.shape == shape
    np.testing.assert_array_equal(out, iq)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_file_round_trip_and_decode_bytes(tmp_path: Path, layout: str) -> None:
    rng = np.random.default_rng(99)
    iq = random_iq(rng, (4, 3, 4, 16))
    path = write_capture(tmp_path / "cap.bin", iq, layout=layout)  # type: ignore[arg-type]
    assert path == tmp_path / "cap.bin"
    assert path.stat().st_size == 4 * frame_nbytes(samples=16, chirps=3, rx=4)
    with open_capture(path, samples=16, chirps=3, rx=4, layout=layout) as cap:  # type: ignore[arg-type]
        assert cap.frames == 4 and len(cap) == 4
        assert cap.shape == (4, 3, 4, 16)
        np.testing.assert_array_equal(cap.read(), iq)
    from_bytes = decode(path.read_bytes(), samples=16, chirps=3, rx=4, layout=layout)  # type: ignore[arg-type]
    np.testing.assert_array_equal(from_bytes, iq)


def test_quantisation_rule() -> None:
    vals = np.array([0.5, 1.5, 2.5, -0.5, -1.5, 0.49, 32767.4, 32767.6, 40000.0, -40000.0])
    iq = (vals + 1j * vals[::-1]).reshape(1, 1, vals.size // 2, 2)
    out = decode(encode(iq, layout="2lane"), samples=2, chirps=1, rx=vals.size // 2, layout="2lane")
    expected = np.array([0, 2, 2, -0, -2, 0, 32767, 32767, 32767, -32768], dtype=float)
    np.testing.assert_array_equal(out.real.ravel(), expected)
    np.testing.assert_array_equal(out.imag.ravel(), expected[::-1])


def test_real_and_integer_input() -> None:
    x = np.array([[[[3, -4]]]], dtype=np.int32)
    assert encode(x, layout="4lane").tolist() == [3, 0, -4, 0]
    big = np.array([[[[70000, -70000]]]], dtype=np.int64)
    assert encode(big, layout="4lane").tolist() == [32767, 0, -32768, 0]
    u = np.array([[[[5, 60000]]]], dtype=np.uint16)
    assert encode(u, layout="4lane").tolist() == [5, 0, 32767, 0]


def test_non_finite_rejected() -> None:
    iq = np.zeros((1, 1, 1, 2), dtype=np.complex128)
    iq[0, 0, 0, 1] = complex(np.nan, 0)
    with pytest.raises(ValueError, match="non-finite"):
        encode(iq, layout="4lane")


# ---------------------------------------------------------------------------------------------
# chunked reading, streaming writes, split files


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("n", [1, 3, 7])
def test_chunks_equal_whole_read(tmp_path: Path, layout: str, n: int) -> None:
    rng = np.random.default_rng(7)
    iq = random_iq(rng, (10, 2, 4, 6))
    path = write_capture(tmp_path / "cap.bin", iq, layout=layout)  # type: ignore[arg-type]
    cap = open_capture(path, samples=6, chirps=2, rx=4, layout=layout)  # type: ignore[arg-type]
    whole = cap.read()
    starts, blocks = zip(*cap.chunks(n), strict=True)
    assert list(starts) == list(range(0, 10, n))
    assert all(b.shape[0] == min(n, 10 - s) for s, b in zip(starts, blocks, strict=True))
    np.testing.assert_array_equal(np.concatenate(blocks), whole)
    np.testing.assert_array_equal(whole, iq)


def test_read_ranges(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    iq = random_iq(rng, (10, 1, 2, 4))
    cap = open_capture(
        write_capture(tmp_path / "c.bin", iq, layout="4lane"),
        samples=4,
        chirps=1,
        rx=2,
        layout="4lane",
    )
    np.testing.assert_array_equal(cap.read(2, 5), iq[2:5])
    np.testing.assert_array_equal(cap.read(-3), iq[-3:])
    np.testing.assert_array_equal(cap.read(8, 100), iq[8:])
    assert cap.read(5, 5).shape == (0, 1, 2, 4)
    assert cap.read(6, 2).shape == (0, 1, 2, 4)


def test_frames_argument_limits_view(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    iq = random_iq(rng, (6, 2, 1, 4))
    path = write_capture(tmp_path / "c.bin", iq, layout="2lane")
    cap = open_capture(path, samples=4, chirps=2, rx=1, layout="2lane", frames=4)
    assert cap.shape == (4, 2, 1, 4)
    np.testing.assert_array_equal(cap.read(), iq[:4])
    # A truncated trailing frame is an error even when frames= names only whole ones.
    fb = frame_nbytes(samples=4, chirps=2, rx=1)
    cut = tmp_path / "cut.bin"
    cut.write_bytes(path.read_bytes()[: 5 * fb + 6])
    with pytest.raises(CaptureError, match="remainder of 6 bytes"):
        open_capture(cut, samples=4, chirps=2, rx=1, layout="2lane", frames=5)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_streamed_write_equals_array_write(tmp_path: Path, layout: str) -> None:
    rng = np.random.default_rng(11)
    iq = random_iq(rng, (10, 2, 2, 4))

    def gen() -> Iterator[np.ndarray]:
        for lo in range(0, 10, 3):
            yield iq[lo : lo + 3]

    a = write_capture(tmp_path / "a.bin", iq, layout=layout)  # type: ignore[arg-type]
    b = write_capture(tmp_path / "b.bin", gen(), layout=layout)  # type: ignore[arg-type]
    c = write_capture(tmp_path / "c.bin", [iq[:0], iq[:4], iq[4:]], layout=layout)  # type: ignore[arg-type]
    assert a.read_bytes() == b.read_bytes() == c.read_bytes()


@pytest.mark.parametrize("layout", LAYOUTS)
def test_split_files_with_straddling_frame(tmp_path: Path, layout: str) -> None:
    rng = np.random.default_rng(2024)
    iq = random_iq(rng, (5, 2, 4, 4))
    fb = frame_nbytes(samples=4, chirps=2, rx=4)
    data = write_capture(tmp_path / "whole.bin", iq, layout=layout).read_bytes()  # type: ignore[arg-type]
    # Cuts: mid frame 1 on a word boundary, then inside one word of frame 2 (odd byte offset),
    # then a tiny part smaller than a frame, so frame 2 spans three files.
    cuts = [0, fb + fb // 2, 2 * fb + 7, 2 * fb + 20, len(data)]
    parts = []
    for k in range(len(cuts) - 1):
        p = tmp_path / f"adc_data_Raw_{k}.bin"
        p.write_bytes(data[cuts[k] : cuts[k + 1]])
        parts.append(p)
    cap = open_capture(parts, samples=4, chirps=2, rx=4, layout=layout)  # type: ignore[arg-type]
    assert cap.frames == 5
    assert cap.paths == tuple(parts)
    np.testing.assert_array_equal(cap.read(), iq)
    for n in (1, 2, 3):
        np.testing.assert_array_equal(np.concatenate([b for _, b in cap.chunks(n)]), iq)
    np.testing.assert_array_equal(cap.read(1, 3), iq[1:3])  # frames straddling every cut
    np.testing.assert_array_equal(cap.read(2, 3), iq[2:3])
    # str paths work too
    cap_str = open_capture([str(p) for p in parts], samples=4, chirps=2, rx=4, layout=layout)  # type: ignore[arg-type]
    np.testing.assert_array_equal(cap_str.read(4), iq[4:])


def test_split_files_size_error_counts_all_parts(tmp_path: Path) -> None:
    fb = frame_nbytes(samples=2, chirps=1, rx=1)
    a, b = tmp_path / "adc_data_Raw_0.bin", tmp_path / "adc_data_Raw_1.bin"
    a.write_bytes(b"\x00" * (fb + 2))
    b.write_bytes(b"\x00" * 4)
    with pytest.raises(CaptureError, match="2 files") as err:
        open_capture([a, b], samples=2, chirps=1, rx=1, layout="2lane")
    msg = str(err.value)
    assert f"{fb + 6} bytes" in msg and f"{fb} bytes per frame" in msg
    assert "remainder of 6 bytes" in msg


def test_close_and_context_manager(tmp_path: Path) -> None:
    path = write_capture(tmp_path / "c.bin", np.zeros((2, 1, 1, 2)), layout="4lane")
    with open_capture(path, samples=2, chirps=1, rx=1, layout="4lane") as cap:
        assert "shape=(2, 1, 1, 2)" in repr(cap)
    with pytest.raises(ValueError, match="closed"):
        cap.read()
    assert "closed" in repr(cap)


# ---------------------------------------------------------------------------------------------
# atomic writes


def test_atomic_write_leaves_nothing_when_iterable_raises(tmp_path: Path) -> None:
    iq = np.ones((2, 1, 4, 2), dtype=np.complex64)

    def gen() -> Iterator[np.ndarray]:
        yield iq
        yield iq
        raise RuntimeError("simulation crashed")

    target = tmp_path / "adc_data.bin"
    with pytest.raises(RuntimeError, match="simulation crashed"):
        write_capture(target, gen(), layout="4lane")
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_existing_file_on_error(tmp_path: Path) -> None:
    target = tmp_path / "adc_data.bin"
    target.write_bytes(b"old contents")
    good = np.ones((1, 1, 1, 2))
    bad = np.ones((1, 1, 1, 4))  # different samples per chirp
    with pytest.raises(CaptureError, match="chunk 1"):
        write_capture(target, [good, bad], layout="2lane")
    assert target.read_bytes() == b"old contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adc_data.bin"]


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ([], "0 frames"),
        ([np.ones((0, 1, 1, 2))], "0 frames"),
        ([np.ones((1, 2))], "2 dimensions"),
        (np.ones((1, 1, 1, 3)), "even number of samples"),
    ],
)
def test_write_errors_leave_nothing(tmp_path: Path, data: object, match: str) -> None:
    target = tmp_path / "adc_data.bin"
    with pytest.raises(CaptureError, match=match):
        write_capture(target, data, layout="2lane")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_write_unknown_layout_creates_nothing(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="4lane, 2lane"):
        write_capture(tmp_path / "x.bin", np.ones((1, 1, 1, 2)), layout="3lane")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# validation errors


DIMS = {"samples": 4, "chirps": 2, "rx": 4}
FB = frame_nbytes(**DIMS)


def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.bin"
    p.write_bytes(b"")
    with pytest.raises(CaptureError, match="empty") as err:
        open_capture(p, **DIMS, layout="4lane")
    msg = str(err.value)
    assert "0 bytes" in msg and f"{FB} bytes" in msg and str(p) in msg


def test_empty_part_of_split_capture(tmp_path: Path) -> None:
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(b"\x00" * FB)
    b.write_bytes(b"")
    with pytest.raises(CaptureError, match="empty") as err:
        open_capture([a, b], **DIMS, layout="4lane")
    assert str(b) in str(err.value)


def test_size_not_whole_frames(tmp_path: Path) -> None:
    p = tmp_path / "odd.bin"
    p.write_bytes(b"\x00" * (2 * FB + 10))
    with pytest.raises(CaptureError, match="not a whole number of frames") as err:
        open_capture(p, **DIMS, layout="4lane")
    msg = str(err.value)
    assert f"{2 * FB + 10} bytes" in msg  # actual
    assert f"{FB} bytes per frame" in msg  # expected per frame
    assert f"{2 * FB} bytes" in msg and "remainder of 10 bytes" in msg


def test_frames_larger_than_file(tmp_path: Path) -> None:
    p = tmp_path / "short.bin"
    p.write_bytes(b"\x00" * (3 * FB))
    with pytest.raises(CaptureError, match="frames=4") as err:
        open_capture(p, **DIMS, layout="4lane", frames=4)
    msg = str(err.value)
    assert f"{4 * FB} bytes" in msg and f"got {3 * FB} bytes" in msg and "3 whole" in msg


@pytest.mark.parametrize("layout", ["3lane", "", None, "4LANE"])
def test_unknown_layout(tmp_path: Path, layout: object) -> None:
    p = tmp_path / "c.bin"
    p.write_bytes(b"\x00" * FB)
    for call in (
        lambda: open_capture(p, **DIMS, layout=layout),  # type: ignore[arg-type]
        lambda: encode(np.zeros((1, 2, 4, 4)), layout=layout),  # type: ignore[arg-type]
        lambda: decode(np.zeros(FB // 2, np.int16), **DIMS, layout=layout),  # type: ignore[arg-type]
    ):
        with pytest.raises(CaptureError, match="unknown layout") as err:
            call()
        assert repr(layout) in str(err.value) and "4lane" in str(err.value)
        assert "2lane" in str(err.value)


def test_odd_samples_for_2lane(tmp_path: Path) -> None:
    p = tmp_path / "c.bin"
    p.write_bytes(b"\x00" * frame_nbytes(samples=3, chirps=1, rx=1))
    with pytest.raises(CaptureError, match="samples=3"):
        open_capture(p, samples=3, chirps=1, rx=1, layout="2lane")
    with pytest.raises(CaptureError, match="even"):
        encode(np.zeros((1, 1, 1, 3)), layout="2lane")
    with pytest.raises(CaptureError, match="even"):
        decode(np.zeros(6, np.int16), samples=3, chirps=1, rx=1, layout="2lane")
    # fine for 4lane
    cap = open_capture(p, samples=3, chirps=1, rx=1, layout="4lane")
    assert cap.shape == (1, 1, 1, 3)


@pytest.mark.parametrize("name", ["samples", "chirps", "rx"])
@pytest.mark.parametrize("bad", [0, -2, 2.0, True, "4", None])
def test_non_positive_or_non_integer_sizes(tmp_path: Path, name: str, bad: object) -> None:
    p = tmp_path / "c.bin"
    p.write_bytes(b"\x00" * FB)
    kw: dict[str, object] = {**DIMS, name: bad}
    with pytest.raises(CaptureError, match=f"{name} must be a positive integer, got"):
        open_capture(p, **kw, layout="4lane")  # type: ignore[arg-type]
    with pytest.raises(CaptureError, match=f"{name} must be a positive integer"):
        frame_nbytes(**kw)  # type: ignore[arg-type]
    with pytest.raises(CaptureError, match=f"{name} must be a positive integer"):
        decode(np.zeros(8, np.int16), **kw, layout="4lane")  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_bad_frames_and_chunk_size(tmp_path: Path, bad: object) -> None:
    p = tmp_path / "c.bin"
    p.write_bytes(b"\x00" * FB)
    with pytest.raises(CaptureError, match="frames must be a positive integer"):
        open_capture(p, **DIMS, layout="4lane", frames=bad)  # type: ignore[arg-type]
    cap = open_capture(p, **DIMS, layout="4lane")
    with pytest.raises(CaptureError, match="frames_per_chunk must be a positive integer"):
        next(cap.chunks(bad))  # type: ignore[arg-type]


def test_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.bin"
    with pytest.raises(FileNotFoundError, match="nope.bin") as err:
        open_capture(missing, **DIMS, layout="4lane")
    assert err.value.filename == str(missing)
    ok = tmp_path / "ok.bin"
    ok.write_bytes(b"\x00" * FB)
    with pytest.raises(FileNotFoundError, match="nope.bin"):
        open_capture([ok, missing], **DIMS, layout="4lane")


def test_directory_and_empty_path_list(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="not a regular file"):
        open_capture(tmp_path, **DIMS, layout="4lane")
    with pytest.raises(CaptureError, match="no capture files"):
        open_capture([], **DIMS, layout="4lane")


def test_decode_errors() -> None:
    per_frame = FB // 2
    with pytest.raises(CaptureError, match="0 bytes") as err:
        decode(np.zeros(0, np.int16), **DIMS, layout="4lane")
    assert f"{FB} bytes" in str(err.value)
    with pytest.raises(CaptureError, match="not a whole number of frames") as err:
        decode(np.zeros(per_frame + 3, np.int16), **DIMS, layout="4lane")
    msg = str(err.value)
    assert f"{FB + 6} bytes" in msg and f"{FB} bytes" in msg and "remainder of 3 words" in msg
    with pytest.raises(CaptureError, match="whole number of int16 words"):
        decode(b"\x00" * 3, samples=1, chirps=1, rx=1, layout="4lane")
    with pytest.raises(CaptureError, match="1-D"):
        decode(np.zeros((2, 4), np.int16), samples=1, chirps=1, rx=1, layout="4lane")
    with pytest.raises(CaptureError, match="int16"):
        decode(np.zeros(4), samples=1, chirps=1, rx=1, layout="4lane")
    with pytest.raises(CaptureError, match="outside the int16 range"):
        decode(np.array([0, 40000], np.int32), samples=1, chirps=1, rx=1, layout="4lane")
    ok = decode(np.array([1, 2], np.int32), samples=1, chirps=1, rx=1, layout="4lane")
    assert ok.tolist() == [[[[1 + 2j]]]]


def test_encode_shape_errors() -> None:
    with pytest.raises(CaptureError, match="3 dimensions"):
        encode(np.zeros((1, 4, 2)), layout="4lane")
    with pytest.raises(CaptureError, match="rx must be a positive integer, got 0"):
        encode(np.zeros((1, 1, 0, 2)), layout="4lane")
    assert encode(np.zeros((0, 1, 1, 2)), layout="4lane").shape == (0,)


# ---------------------------------------------------------------------------------------------
# the shipped golden capture and the docstring examples


def test_golden_capture_layout() -> None:
    """reference_small.bin (tests/golden/make_capture.py): 4-lane, 3 x 16 x 4 x 256, tones at
    beat bins 40.3, 61.7, 90.2 with per-Rx phase steps 0.9, -1.7, 2.4 rad. A swapped I/Q order
    would put the tones at negative frequencies; a wrong Rx order would break the phase steps.
    """
    cap = open_capture(GOLDEN, samples=256, chirps=16, rx=4, layout="4lane")
    assert cap.shape == (3, 16, 4, 256)
    x = cap.read()
    spec = np.fft.fft(x.astype(np.complex128), axis=-1)
    power = np.abs(spec[0, 0, 0]) ** 2
    power[:4] = power[-3:] = 0  # the near-range leakage tone at 1.5 bins
    assert int(np.argmax(power)) == 40
    assert power[40] > 100 * power[256 - 40]  # positive, not mirrored, frequency
    for bin_, step in ((40, 0.9), (62, -1.7), (90, 2.4)):
        rx_phase = np.angle(spec[:, :, 1:, bin_] * np.conj(spec[:, :, :-1, bin_]))
        assert np.allclose(np.angle(np.exp(1j * (rx_phase - step))), 0, atol=0.15)


def test_docstring_examples(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    result = doctest.testmod(dca1000, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0


def test_split_capture_errors_name_the_files(tmp_path: Path) -> None:
    # regression (tests/test_properties_capture.py): a split capture's size error said "3 files"
    # and neither named them nor said what was expected
    parts = [tmp_path / f"adc_data_Raw_{k}.bin" for k in range(3)]
    for p in parts:
        p.write_bytes(b"\x00" * 6)
    with pytest.raises(CaptureError) as err:
        open_capture(parts, samples=2, chirps=1, rx=1, layout="2lane")
    msg = str(err.value)
    assert str(parts[0]) in msg and str(parts[-1]) in msg and "expected a multiple of 8" in msg
