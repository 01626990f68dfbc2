"""DCA1000 packet recordings: UDP payloads kept with their headers, checked for lost packets.

The DCA1000 streams ADC data in UDP packets, each starting with a 10-byte header: a 4-byte
sequence number (little-endian, from 1) and a 6-byte byte count (little-endian: the bytes of
ADC data sent before this packet), then up to 1456 bytes of data. A recorder that keeps the
headers (a socket dump) writes ``header + data`` records back to back. :func:`read_packets`
puts every payload at its byte count, so a lost packet leaves a gap that is zero-filled and
reported, never closed up (which would shift every later sample into the wrong chirp).

Packets are taken to be ``packet_bytes`` long (the DCA1000's 1456 by default) except the last;
every record is checked: sequence numbers must increase and each byte count must match the
data before it, or the file is not a packet recording of that size and the error says where.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rotsim.io.dca1000 import CaptureError

__all__ = [
    "HEADER_BYTES",
    "PACKET_BYTES",
    "DroppedPacketsWarning",
    "PacketReport",
    "read_packets",
    "write_packets",
]

HEADER_BYTES = 10
PACKET_BYTES = 1456


class DroppedPacketsWarning(UserWarning):
    """A packet recording lost packets: their bytes were zero-filled."""


@dataclass
class PacketReport:
    """What :func:`read_packets` found."""

    packets: int  # records read
    dropped: int  # packets missing (sequence gaps)
    missing_bytes: int  # zero-filled
    gaps: list[tuple[int, int]] = field(default_factory=list)  # (byte offset, length) filled

    def __str__(self) -> str:
        if not self.dropped:
            return f"{self.packets} packets, none dropped"
        where = ", ".join(f"{o} (+{n})" for o, n in self.gaps[:5])
        more = f" and {len(self.gaps) - 5} more" if len(self.gaps) > 5 else ""
        return (
            f"{self.packets} packets, {self.dropped} dropped: {self.missing_bytes} bytes "
            f"zero-filled at byte {where}{more}"
        )


def _u48(b: bytes) -> int:
    return int.from_bytes(b, "little")


def read_packets(
    paths: str | os.PathLike[str] | list[str | os.PathLike[str]],
    *,
    packet_bytes: int = PACKET_BYTES,
    total_bytes: int | None = None,
) -> tuple[NDArray[np.uint8], PacketReport]:
    """The ADC byte stream of a packet recording (one file or split parts in order).

    ``total_bytes`` (e.g. frames x bytes per frame) extends the stream with zeros when the
    last packets were lost; without it the stream ends at the last packet received.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> data = np.arange(40, dtype=np.uint8)
    >>> p = write_packets(f"{tempfile.mkdtemp()}/rec.bin", data, packet_bytes=16, drop=[1])
    >>> stream, report = read_packets(p, packet_bytes=16)
    >>> print(report)
    2 packets, 1 dropped: 16 bytes zero-filled at byte 16 (+16)
    >>> stream[14:18].tolist()
    [14, 15, 0, 0]
    """
    if isinstance(packet_bytes, bool) or not isinstance(packet_bytes, int) or packet_bytes <= 0:
        raise CaptureError(f"packet_bytes is {packet_bytes!r}, expected a positive integer")
    files = [Path(paths)] if isinstance(paths, str | os.PathLike) else [Path(p) for p in paths]
    for p in files:
        if not p.is_file():
            raise FileNotFoundError(f"packet recording {str(p)!r} does not exist")
    raw = b"".join(p.read_bytes() for p in files)
    where = str(files[0]) if len(files) == 1 else f"{len(files)} files"
    if not raw:
        raise CaptureError(f"packet recording {where} is empty")
    records: list[tuple[int, int, int, int]] = []  # (seq, byte count, offset in raw, length)
    pos = 0
    while pos < len(raw):
        if len(raw) - pos <= HEADER_BYTES:
            raise CaptureError(
                f"{where}: {len(raw) - pos} bytes at offset {pos} are too short for a packet "
                f"({HEADER_BYTES}-byte header and data)"
            )
        seq = int.from_bytes(raw[pos : pos + 4], "little")
        count = _u48(raw[pos + 4 : pos + HEADER_BYTES])
        n = min(packet_bytes, len(raw) - pos - HEADER_BYTES)
        if records:
            pseq, pcount, _, plen = records[-1]
            if plen != packet_bytes:
                raise CaptureError(
                    f"{where}: the packet at offset {pos} follows a short one ({plen} bytes): "
                    f"expected packets of {packet_bytes} bytes (packet_bytes)"
                )
            gap = seq - pseq
            if gap < 1 or count != pcount + gap * packet_bytes:
                raise CaptureError(
                    f"{where}: the packet at offset {pos} has sequence {seq} and byte count "
                    f"{count} after sequence {pseq} at byte count {pcount}: expected a higher "
                    f"sequence s with byte count {pcount} + (s - {pseq}) x {packet_bytes}; "
                    "not a DCA1000 packet recording with this packet size (packet_bytes), or "
                    "the packets are out of order"
                )
        elif count % packet_bytes or count // packet_bytes != seq - 1:
            raise CaptureError(
                f"{where}: the first packet has sequence {seq} and byte count {count}: expected "
                f"byte count (sequence - 1) x {packet_bytes}; not a DCA1000 packet recording "
                "with this packet size (packet_bytes)?"
            )
        records.append((seq, count, pos + HEADER_BYTES, n))
        pos += HEADER_BYTES + n
    end = records[-1][1] + records[-1][3]
    if total_bytes is not None:
        if total_bytes < end:
            raise CaptureError(
                f"{where}: the packets hold {end} bytes, more than the {total_bytes} expected"
            )
        end = total_bytes
    out = np.zeros(end, dtype=np.uint8)
    have = np.zeros(end, dtype=bool)
    buf = np.frombuffer(raw, dtype=np.uint8)
    for _, count, off, n in records:
        out[count : count + n] = buf[off : off + n]
        have[count : count + n] = True
    gaps = _runs(~have)
    dropped = sum(-(-length // packet_bytes) for _, length in gaps)
    report = PacketReport(
        packets=len(records), dropped=dropped, missing_bytes=int((~have).sum()), gaps=gaps
    )
    return out, report


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b - a)) for a, b in zip(starts, stops, strict=True)]


def write_packets(
    path: str | os.PathLike[str],
    data: NDArray[np.uint8] | bytes,
    *,
    packet_bytes: int = PACKET_BYTES,
    drop: list[int] | tuple[int, ...] = (),
) -> Path:
    """Write ``data`` as a packet recording (headers and payloads), leaving out the packets
    whose 0-based indices are in ``drop`` (to test a reader); atomically."""
    from rotsim.atomic import atomic_path

    b = np.frombuffer(bytes(data), dtype=np.uint8) if isinstance(data, bytes) else data
    b = np.asarray(b, dtype=np.uint8).ravel()
    parts = []
    for k, start in enumerate(range(0, b.size, packet_bytes)):
        if k in drop:
            continue
        head = (k + 1).to_bytes(4, "little") + start.to_bytes(6, "little")
        parts.append(head + b[start : start + packet_bytes].tobytes())
    p = Path(path)
    with atomic_path(p) as tmp:
        Path(tmp).write_bytes(b"".join(parts))
    return p
