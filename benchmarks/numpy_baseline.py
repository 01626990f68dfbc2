"""A straightforward vectorised complex64 numpy version of the same steps, for benchmarks.

The per-frame IF synthesis is ``NumpySim`` of ``tests/numpy_reference.py`` (point scatterers
with an exact per-chirp beat tone, the IF high-pass chain, ground clutter from the same
sweep-level field, leakage, the noise-like floor shaped per range bin, ADC), which the tests
also use as an independent re-implementation; this module adds the authors' reference
processing, reading a capture by memory map in the same chunks. Both take their numbers from
rotsim's configuration and sweep draws, so the two do the same work.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from numpy_reference import NumpySim  # noqa: E402

__all__ = ["NumpySim", "read_chunks", "reference_profiles"]


def reference_profiles(x: np.ndarray) -> np.ndarray:
    """The authors' steps on (n, chirps, rx, samples) complex64: conj, FFT, flip, |.|, max, mean."""
    mag = np.abs(np.fft.fft(np.conj(x), axis=-1))[..., ::-1]
    mag /= mag.max(axis=-1, keepdims=True)
    return mag.mean(axis=1)


def read_chunks(
    path: Path, *, samples: int, chirps: int, rx: int, chunk: int
) -> Iterator[np.ndarray]:
    """4-lane capture by memory map in chunks of frames, decoded to complex64."""
    words = np.memmap(path, dtype="<i2", mode="r")
    per = samples * chirps * rx * 2
    frames = words.size // per
    for start in range(0, frames, chunk):
        stop = min(start + chunk, frames)
        w = np.asarray(words[start * per : stop * per]).reshape(
            stop - start, chirps, samples, 2, rx
        )
        x = (w[:, :, :, 0, :] + 1j * w[:, :, :, 1, :].astype(np.float32)).astype(np.complex64)
        yield np.ascontiguousarray(x.transpose(0, 1, 3, 2))
