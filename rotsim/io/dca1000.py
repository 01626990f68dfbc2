"""Raw ADC capture files of the TI DCA1000 capture card (numpy only).

A DCA1000 capture is a flat stream of little-endian ``int16`` words, with frames back to
back and, within a frame, chirps back to back. Two complex layouts are supported:

``"4lane"``
    AWR1243 / AWR2243 (4 LVDS lanes, one per receiver). For each chirp and each sample time
    ``n`` there are ``2 * rx`` words: I of every enabled receiver in order, then Q of every
    enabled receiver (TI mmWave Studio with ``iqSwapSel = 0`` puts I first). With all four
    receivers enabled that is 8 words: I Rx1..Rx4, Q Rx1..Rx4.
``"2lane"``
    xWR16xx / xWR18xx (2 LVDS lanes). For each chirp, one receiver block after another
    (all of Rx1's samples, then Rx2's, ...). Within a receiver block the samples come in
    groups of 4 words ``I(n) I(n+1) Q(n) Q(n+1)`` for ``n = 0, 2, 4, ...``, so the number of
    samples per chirp must be even.

Everywhere in this module complex data has shape ``(frames, chirps, rx, samples)``.

The files must hold ADC words only, in order: no UDP packet headers and no gaps from dropped
packets. If a capture tool kept headers or lost packets, :mod:`rotsim.io.packets` strips,
reorders and zero-fills them; this module does not detect it (a wrong size is reported,
misplaced data are not: every bit pattern is a valid word).

Quantisation rule (used by :func:`encode` and :func:`write_capture`): the real and imaginary
parts are rounded to the nearest integer with ties to even (``numpy.rint``), then clipped to
the ``int16`` range ``[-32768, 32767]`` (saturation, as a real ADC does; no warning is
given). Non-finite values (NaN, inf) raise :class:`ValueError`.
"""

from __future__ import annotations

import bisect
import errno
import os
import uuid
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LAYOUTS",
    "ByteStream",
    "Capture",
    "CaptureError",
    "Layout",
    "as_words",
    "check_positive_int",
    "describe_files",
    "decode",
    "encode",
    "file_size",
    "frame_nbytes",
    "open_capture",
    "quantise",
    "write_capture",
]

Layout = Literal["4lane", "2lane"]
LAYOUTS: tuple[str, ...] = ("4lane", "2lane")

_INT16_MIN = -32768
_INT16_MAX = 32767
_WORD = np.dtype("<i2")  # on-disk word: little-endian int16
_WORD_NBYTES = 2

PathLike = str | os.PathLike[str]


class CaptureError(ValueError):
    """A raw capture (file, word stream or its description) is not valid."""


# ---------------------------------------------------------------------------------------------
# validation helpers


def check_positive_int(name: str, value: Any) -> int:
    """``value`` as an int, or a :class:`CaptureError` naming ``name`` unless it is a positive
    integer (a bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise CaptureError(f"{name} must be a positive integer, got {value!r}")
    if value <= 0:
        raise CaptureError(f"{name} must be a positive integer, got {int(value)}")
    return int(value)


def describe_files(paths: Sequence[Path]) -> str:
    """How messages name a capture: its file, or the count and the first and last parts."""
    if len(paths) == 1:
        return str(paths[0])
    return f"{len(paths)} files {paths[0]} ... {paths[-1]}"


def _check_layout(layout: Any) -> Layout:
    if layout == "4lane":
        return "4lane"
    if layout == "2lane":
        return "2lane"
    raise CaptureError(f"unknown layout {layout!r}; expected one of {', '.join(LAYOUTS)}")


def _check_dims(*, samples: Any, chirps: Any, rx: Any, layout: Any) -> tuple[int, int, int, Layout]:
    s = check_positive_int("samples", samples)
    c = check_positive_int("chirps", chirps)
    r = check_positive_int("rx", rx)
    lay = _check_layout(layout)
    if lay == "2lane" and s % 2:
        raise CaptureError(
            f"layout '2lane' needs an even number of samples per chirp "
            f"(samples come in I(n) I(n+1) Q(n) Q(n+1) groups), got samples={s}"
        )
    return s, c, r, lay


def frame_nbytes(*, samples: int, chirps: int, rx: int) -> int:
    """Number of bytes of one frame of a complex DCA1000 capture.

    Parameters
    ----------
    samples, chirps, rx : int
        ADC samples per chirp, chirps per frame and receivers; all positive.

    Returns
    -------
    int
        ``samples * chirps * rx * 2 * 2`` (two int16 words, I and Q, per complex sample).

    Raises
    ------
    CaptureError
        If a size is not a positive integer.

    Examples
    --------
    >>> frame_nbytes(samples=256, chirps=128, rx=4)
    524288
    """
    s = check_positive_int("samples", samples)
    c = check_positive_int("chirps", chirps)
    r = check_positive_int("rx", rx)
    return s * c * r * 2 * _WORD_NBYTES


# ---------------------------------------------------------------------------------------------
# pure transforms


def quantise(x: NDArray[Any], what: str) -> NDArray[np.int16]:
    """ADC words of real values ``x``: rounded half to even, clipped to int16 (see the module
    docstring); ``what`` names ``x`` in the errors (non-finite or non-numeric values)."""
    if x.dtype.kind == "u":
        return np.minimum(x, _INT16_MAX).astype(np.int16)
    if x.dtype.kind == "i":
        if x.dtype.itemsize <= 2:
            return x.astype(np.int16)
        return np.clip(x, _INT16_MIN, _INT16_MAX).astype(np.int16)
    if x.dtype.kind == "b":
        return x.astype(np.int16)
    if x.dtype.kind != "f":
        raise CaptureError(f"{what} must be numeric, got dtype {x.dtype}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what} contains non-finite values (NaN or inf); cannot quantise")
    return np.clip(np.rint(x), _INT16_MIN, _INT16_MAX).astype(np.int16)


def encode(iq: ArrayLike, *, layout: Layout) -> NDArray[np.int16]:
    """Interleave complex samples into the DCA1000 word stream.

    Parameters
    ----------
    iq : array_like, shape (frames, chirps, rx, samples)
        Complex (or real, then Q = 0) samples in ADC counts. Real and imaginary parts are
        rounded half to even and clipped to ``[-32768, 32767]``.
    layout : {"4lane", "2lane"}
        Word order, see the module docstring.

    Returns
    -------
    numpy.ndarray of int16, shape (frames * chirps * rx * samples * 2,)
        The words in stream order (native byte order; :func:`write_capture` writes them
        little-endian).

    Raises
    ------
    CaptureError
        Wrong number of dimensions, empty chirp/rx/sample axis, unknown layout, or an odd
        number of samples with ``"2lane"``.
    ValueError
        Non-finite input.

    Examples
    --------
    >>> import numpy as np
    >>> iq = np.array([1 + 5j, 2 + 6j]).reshape(1, 1, 1, 2)
    >>> encode(iq, layout="2lane").tolist()
    [1, 2, 5, 6]
    >>> encode(iq, layout="4lane").tolist()
    [1, 5, 2, 6]
    """
    lay = _check_layout(layout)
    x = np.asarray(iq)
    if x.ndim != 4:
        raise CaptureError(
            f"iq must have shape (frames, chirps, rx, samples), got {x.ndim} dimensions "
            f"with shape {x.shape}"
        )
    f, c, r, s = x.shape
    _check_dims(samples=s, chirps=c, rx=r, layout=lay)
    if np.iscomplexobj(x):
        i_part = quantise(np.real(x), "iq")
        q_part = quantise(np.imag(x), "iq")
    else:
        i_part = quantise(x, "iq")
        q_part = np.zeros_like(i_part)

    if lay == "4lane":
        # (frames, chirps, samples, [I/Q], rx)
        out = np.empty((f, c, s, 2, r), dtype=np.int16)
        out[..., 0, :] = i_part.transpose(0, 1, 3, 2)
        out[..., 1, :] = q_part.transpose(0, 1, 3, 2)
    else:
        # (frames, chirps, rx, sample pair, [I/Q], sample within pair)
        out = np.empty((f, c, r, s // 2, 2, 2), dtype=np.int16)
        out[..., 0, :] = i_part.reshape(f, c, r, s // 2, 2)
        out[..., 1, :] = q_part.reshape(f, c, r, s // 2, 2)
    return out.reshape(-1)


def as_words(words: Any) -> NDArray[np.int16]:
    """``words`` as int16 words: bytes read little-endian, or a 1-D integer array whose values
    fit int16 (:class:`CaptureError` otherwise)."""
    if isinstance(words, bytes | bytearray | memoryview):
        buf = memoryview(words).cast("B")
        if buf.nbytes % _WORD_NBYTES:
            raise CaptureError(
                f"byte buffer length must be a whole number of int16 words (2 bytes each), "
                f"got {buf.nbytes} bytes"
            )
        return np.frombuffer(buf, dtype=_WORD)
    w = np.asarray(words)
    if w.ndim != 1:
        raise CaptureError(f"words must be 1-D, got shape {w.shape}")
    if w.dtype.kind not in "iu":
        raise CaptureError(f"words must be int16, got dtype {w.dtype}")
    if w.dtype.itemsize != 2 or w.dtype.kind != "i":
        if w.size and (w.min() < _INT16_MIN or w.max() > _INT16_MAX):
            raise CaptureError(
                f"words of dtype {w.dtype} hold values outside the int16 range "
                f"[{_INT16_MIN}, {_INT16_MAX}]"
            )
        w = w.astype(np.int16)
    return w


def decode(
    words: ArrayLike | bytes | bytearray | memoryview,
    *,
    samples: int,
    chirps: int,
    rx: int,
    layout: Layout,
) -> NDArray[np.complex64]:
    """De-interleave a DCA1000 word stream into complex samples.

    Parameters
    ----------
    words : array_like of int16, shape (n,), or bytes
        Whole frames of words in stream order. A ``bytes``-like object is read as
        little-endian int16.
    samples, chirps, rx : int
        ADC samples per chirp, chirps per frame, receivers.
    layout : {"4lane", "2lane"}
        Word order, see the module docstring.

    Returns
    -------
    numpy.ndarray of complex64, shape (frames, chirps, rx, samples)
        ``I + 1j * Q`` in ADC counts.

    Raises
    ------
    CaptureError
        Empty input, a length that is not a whole number of frames, bad sizes or layout.

    Examples
    --------
    >>> import numpy as np
    >>> words = np.array([1, 2, 5, 6], dtype=np.int16)
    >>> decode(words, samples=2, chirps=1, rx=1, layout="2lane").ravel().tolist()
    [(1+5j), (2+6j)]
    """
    s, c, r, lay = _check_dims(samples=samples, chirps=chirps, rx=rx, layout=layout)
    w = as_words(words)
    per_frame = s * c * r * 2
    fb = per_frame * _WORD_NBYTES
    if w.size == 0:
        raise CaptureError(
            f"no words to decode (0 bytes); expected a whole number of frames of "
            f"{per_frame} words ({fb} bytes) each"
        )
    f, rem = divmod(w.size, per_frame)
    if rem:
        raise CaptureError(
            f"{w.size} words ({w.size * _WORD_NBYTES} bytes) is not a whole number of frames: "
            f"expected a multiple of {per_frame} words ({fb} bytes) per frame, got {f} frames "
            f"and a remainder of {rem} words ({rem * _WORD_NBYTES} bytes)"
        )
    out = np.empty((f, c, r, s), dtype=np.complex64)
    if lay == "4lane":
        v = w.reshape(f, c, s, 2, r)
        out.real = v[..., 0, :].transpose(0, 1, 3, 2)
        out.imag = v[..., 1, :].transpose(0, 1, 3, 2)
    else:
        v = w.reshape(f, c, r, s // 2, 2, 2)
        out.real = v[..., 0, :].reshape(f, c, r, s)
        out.imag = v[..., 1, :].reshape(f, c, r, s)
    return out


# ---------------------------------------------------------------------------------------------
# writing


def _iter_chunks(data: Any) -> Iterator[Any]:
    if isinstance(data, np.ndarray) or hasattr(data, "__array__"):
        yield data
    else:
        yield from data


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_capture(path: PathLike, iq: ArrayLike | Iterable[ArrayLike], *, layout: Layout) -> Path:
    """Write complex samples as a DCA1000 raw capture file, atomically.

    The data are written to a temporary file in the same folder as ``path``, flushed to
    disk and moved onto ``path`` with :func:`os.replace`. If anything fails (including an
    exception raised by the iterable), the temporary file is removed and ``path`` is left
    as it was before the call: absent if it did not exist, untouched otherwise.

    Parameters
    ----------
    path : str or os.PathLike
        Output file. Its folder must exist.
    iq : array_like or iterable of array_like
        One array of shape (frames, chirps, rx, samples), or an iterable of such chunks
        (all with the same chirps, rx and samples) so that a long simulation can be
        streamed chunk by chunk. Quantised as described for :func:`encode`.
    layout : {"4lane", "2lane"}
        Word order, see the module docstring.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    CaptureError
        Bad layout or chunk shape, chunks that disagree in shape, or no frames at all.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> folder = tempfile.mkdtemp()
    >>> iq = np.ones((2, 3, 4, 8), dtype=np.complex64)
    >>> p = write_capture(f"{folder}/adc_data.bin", iq, layout="4lane")
    >>> p.stat().st_size == 2 * frame_nbytes(samples=8, chirps=3, rx=4)
    True
    """
    lay = _check_layout(layout)
    target = Path(path)
    folder = target.parent
    tmp = folder / f".{target.name}.{uuid.uuid4().hex}.tmp"
    # O_EXCL: never clobber; mode 0o666 is reduced by the umask like any normally made file.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            inner: tuple[int, ...] | None = None
            frames = 0
            for k, chunk in enumerate(_iter_chunks(iq)):
                x = np.asarray(chunk)
                if x.ndim != 4:
                    raise CaptureError(
                        f"chunk {k} must have shape (frames, chirps, rx, samples), got "
                        f"{x.ndim} dimensions with shape {x.shape} (a single frame can be "
                        f"passed as frame[None])"
                    )
                if inner is None:
                    inner = x.shape[1:]
                elif x.shape[1:] != inner:
                    raise CaptureError(
                        f"chunk {k} has (chirps, rx, samples) = {x.shape[1:]}, expected "
                        f"{inner} like the first chunk"
                    )
                if x.shape[0] == 0:
                    continue
                words = np.ascontiguousarray(encode(x, layout=lay), dtype=_WORD)
                fh.write(words.data)
                frames += x.shape[0]
            if frames == 0:
                raise CaptureError("nothing to write: the data hold 0 frames (0 bytes)")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(folder)
    return target


# ---------------------------------------------------------------------------------------------
# reading


class Capture:
    """An open DCA1000 capture, one file or several split files read as one stream.

    Made by :func:`open_capture`; nothing is read into memory until :meth:`read` or
    :meth:`chunks` asks for frames. Usable as a context manager (:meth:`close` on exit).

    Attributes
    ----------
    paths : tuple of pathlib.Path
        The files, in stream order.
    samples, chirps, rx : int
        ADC samples per chirp, chirps per frame, receivers.
    layout : {"4lane", "2lane"}
        Word order.
    frames : int
        Number of frames exposed.
    frame_nbytes : int
        Bytes per frame.
    """

    def __init__(
        self,
        paths: Sequence[Path],
        stream: ByteStream,
        *,
        samples: int,
        chirps: int,
        rx: int,
        layout: Layout,
        frames: int,
    ) -> None:
        self.paths: tuple[Path, ...] = tuple(paths)
        self.samples = samples
        self.chirps = chirps
        self.rx = rx
        self.layout: Layout = layout
        self.frames = frames
        self.frame_nbytes = frame_nbytes(samples=samples, chirps=chirps, rx=rx)
        self._stream = stream
        self._closed = False

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(frames, chirps, rx, samples)``."""
        return (self.frames, self.chirps, self.rx, self.samples)

    def __len__(self) -> int:
        return self.frames

    def __repr__(self) -> str:
        files = str(self.paths[0]) if len(self.paths) == 1 else f"{len(self.paths)} files"
        state = ", closed" if self._closed else ""
        return (
            f"Capture({files}, layout={self.layout!r}, shape={self.shape}"
            f" (frames, chirps, rx, samples){state})"
        )

    def __enter__(self) -> Capture:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the files."""
        self._stream.close()
        self._closed = True

    def _bytes(self, lo: int, hi: int) -> NDArray[np.uint8]:
        """Bytes ``[lo, hi)`` of the concatenated stream."""
        return self._stream.read(lo, hi)

    def read(self, start: int = 0, stop: int | None = None) -> NDArray[np.complex64]:
        """Read frames ``start:stop`` (slice semantics: negative indices count from the end,
        out-of-range bounds are clipped).

        Returns
        -------
        numpy.ndarray of complex64, shape (stop - start, chirps, rx, samples)

        Examples
        --------
        >>> import tempfile, numpy as np
        >>> p = write_capture(f"{tempfile.mkdtemp()}/a.bin",
        ...                   np.arange(4 * 2).reshape(4, 1, 1, 2), layout="2lane")
        >>> cap = open_capture(p, samples=2, chirps=1, rx=1, layout="2lane")
        >>> cap.read(1, 3).real.ravel().tolist()
        [2.0, 3.0, 4.0, 5.0]
        """
        if self._closed:
            raise ValueError("capture is closed")
        lo, hi, _ = slice(start, stop).indices(self.frames)
        hi = max(hi, lo)
        if hi == lo:
            return np.empty((0, self.chirps, self.rx, self.samples), dtype=np.complex64)
        raw = self._bytes(lo * self.frame_nbytes, hi * self.frame_nbytes)
        words = np.frombuffer(raw, dtype=_WORD)
        return decode(
            words, samples=self.samples, chirps=self.chirps, rx=self.rx, layout=self.layout
        )

    def read_words(self, start: int = 0, stop: int | None = None) -> NDArray[np.int16]:
        """The raw int16 words of frames ``start:stop`` in stream order, undecoded (for decoders
        that run elsewhere, e.g. fused with the FFT in :mod:`rotsim.maps`)."""
        if self._closed:
            raise ValueError("capture is closed")
        lo, hi, _ = slice(start, stop).indices(self.frames)
        hi = max(hi, lo)
        raw = self._bytes(lo * self.frame_nbytes, hi * self.frame_nbytes) if hi > lo else b""
        return np.frombuffer(raw, dtype=_WORD).astype(np.int16, copy=False)

    def chunks(self, frames_per_chunk: int) -> Iterator[tuple[int, NDArray[np.complex64]]]:
        """Iterate over the capture in blocks of frames.

        Parameters
        ----------
        frames_per_chunk : int
            Frames per block (the last block may be shorter).

        Yields
        ------
        start_frame : int
            Index of the first frame of the block.
        iq : numpy.ndarray of complex64, shape (n, chirps, rx, samples)

        Examples
        --------
        >>> import tempfile, numpy as np
        >>> p = write_capture(f"{tempfile.mkdtemp()}/a.bin",
        ...                   np.zeros((5, 2, 4, 8)), layout="4lane")
        >>> cap = open_capture(p, samples=8, chirps=2, rx=4, layout="4lane")
        >>> [(start, block.shape[0]) for start, block in cap.chunks(2)]
        [(0, 2), (2, 2), (4, 1)]
        """
        n = check_positive_int("frames_per_chunk", frames_per_chunk)
        if self._closed:
            raise ValueError("capture is closed")
        for start in range(0, self.frames, n):
            yield start, self.read(start, min(start + n, self.frames))


class ByteStream:
    """Files read as one byte stream, a span at a time, each span read into a new array.

    Each read copies its span into a new array, and nothing else stays in the process: a memory
    map would keep every page it has read mapped (and counted in the process's resident
    memory) until it is dropped, so reading a 5 GB capture through one costs 5 GB of RSS.

    Parameters
    ----------
    paths : sequence of pathlib.Path
        The parts in stream order (a span may straddle two parts).
    sizes : sequence of int
        Their sizes in bytes, as checked by the caller (the stream is their concatenation).

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / "a").write_bytes(b"abc"), (folder / "b").write_bytes(b"defg")
    >>> s = ByteStream([folder / "a", folder / "b"], [3, 4])
    >>> bytes(s.read(2, 5))
    b'cde'
    >>> s.close()
    """

    def __init__(self, paths: Sequence[Path], sizes: Sequence[int]) -> None:
        self._files: dict[int, Any] = {}  # part -> its open file, opened on first read
        if len(paths) != len(sizes):
            raise ValueError(f"{len(paths)} paths but {len(sizes)} sizes")
        self.paths = tuple(Path(p) for p in paths)
        self.sizes = tuple(int(n) for n in sizes)
        self.size = sum(self.sizes)
        self._starts = [sum(self.sizes[:k]) for k in range(len(self.sizes))]

    def read(self, lo: int, hi: int) -> NDArray[np.uint8]:
        """Bytes ``[lo, hi)`` of the stream (``0 <= lo <= hi <= size``)."""
        if not 0 <= lo <= hi <= self.size:
            raise ValueError(f"span [{lo}, {hi}) is outside the stream of {self.size} bytes")
        out = np.empty(hi - lo, dtype=np.uint8)
        k = max(bisect.bisect_right(self._starts, lo) - 1, 0)
        at = 0
        while lo < hi:
            base = self._starts[k]
            a = lo - base
            b = min(hi - base, self.sizes[k])
            if b > a:
                fh = self._files.get(k)
                if fh is None:
                    fh = self._files[k] = open(self.paths[k], "rb")  # noqa: SIM115 (kept open)
                fh.seek(a)
                view = memoryview(out.data)[at : at + b - a]  # type: ignore[arg-type]
                got = fh.readinto(view)
                if got != b - a:  # the file shrank after it was checked
                    raise CaptureError(
                        f"{self.paths[k]}: expected {b - a} bytes at offset {a}, read {got}: "
                        "the file changed while it was read"
                    )
                at += b - a
            lo = base + b
            k += 1
        return out

    def close(self) -> None:
        """Close the files (a later read opens them again)."""
        for fh in self._files.values():
            fh.close()
        self._files.clear()

    def __enter__(self) -> ByteStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


def file_size(p: Path) -> int:
    """The size of capture file ``p`` in bytes, with a clear error where it is missing or not a
    regular file."""
    try:
        st = p.stat()
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, "capture file not found", str(p)) from None
    if not p.is_file():
        raise CaptureError(f"capture path is not a regular file: {p}")
    return st.st_size


def open_capture(
    path: PathLike | Sequence[PathLike],
    *,
    samples: int,
    chirps: int,
    rx: int,
    layout: Layout,
    frames: int | None = None,
) -> Capture:
    """Open a DCA1000 raw capture for reading, a span of frames at a time (bounded memory).

    Parameters
    ----------
    path : str, os.PathLike or sequence of them
        One file, or the parts of a split capture in stream order, e.g. mmWave Studio's
        ``adc_data_Raw_0.bin``, ``adc_data_Raw_1.bin``, ... (sort numerically, not as
        strings: ``_10`` comes after ``_9``). The parts are read as one byte stream, so a
        frame (or even a word) may straddle two files.
    samples, chirps, rx : int
        ADC samples per chirp, chirps per frame, receivers.
    layout : {"4lane", "2lane"}
        Word order, see the module docstring.
    frames : int, optional
        Number of frames to expose (the first ones). By default all of them. Either way the
        total size must be a whole number of frames, and ``frames`` must not exceed them.

    Returns
    -------
    Capture

    Raises
    ------
    FileNotFoundError
        A file does not exist.
    CaptureError
        Bad sizes or layout, an odd ``samples`` with ``"2lane"``, an empty file, a total size
        that is not a whole number of frames, or ``frames`` larger than the file(s) hold.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> p = write_capture(f"{tempfile.mkdtemp()}/adc_data.bin",
    ...                   np.zeros((10, 2, 4, 8), dtype=np.complex64), layout="4lane")
    >>> cap = open_capture(p, samples=8, chirps=2, rx=4, layout="4lane")
    >>> cap.shape
    (10, 2, 4, 8)
    """
    s, c, r, lay = _check_dims(samples=samples, chirps=chirps, rx=rx, layout=layout)
    if frames is not None:
        frames = check_positive_int("frames", frames)
    if isinstance(path, str | os.PathLike):
        paths = [Path(path)]
    else:
        paths = [Path(p) for p in path]
        if not paths:
            raise CaptureError("no capture files given (empty list of paths)")
    fb = frame_nbytes(samples=s, chirps=c, rx=r)

    sizes = [file_size(p) for p in paths]
    for p, n in zip(paths, sizes, strict=True):
        if n == 0:
            raise CaptureError(
                f"capture file is empty (0 bytes): {p}; expected a whole number of frames "
                f"of {fb} bytes each"
            )
    total = sum(sizes)
    where = describe_files(paths)
    whole, rem = divmod(total, fb)
    if rem:
        # a partial frame means wrong sizes or a cut capture: never read past it silently
        raise CaptureError(
            f"capture size {total} bytes ({where}) is not a whole number of frames: expected a "
            f"multiple of {fb} bytes per frame (samples={s}, chirps={c}, rx={r}), got {whole} "
            f"frames ({whole * fb} bytes) and a remainder of {rem} bytes; check samples, chirps "
            "and rx, or cut the capture to whole frames"
        )
    if frames is None:
        n_frames = whole
    else:
        if frames > whole:
            raise CaptureError(
                f"frames={frames} asked for, but the capture ({where}) holds only {whole} whole "
                f"frames: expected at least {frames * fb} bytes ({fb} bytes per frame), "
                f"got {total} bytes"
            )
        n_frames = frames

    stream = ByteStream(paths, sizes)
    return Capture(paths, stream, samples=s, chirps=c, rx=r, layout=lay, frames=n_frames)
