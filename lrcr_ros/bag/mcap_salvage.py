"""Read the whole messages of an MCAP file whose recording stopped mid-write (no summary, footer or end magic).

rosbags' reader needs the footer; this scanner walks the data section record by record (schemas, channels,
messages, chunks -- uncompressed, zstd or lz4) and stops at the first record that is cut off. Inside a chunk
that is cut off it decompresses what is there and keeps the messages that are complete.
"""
from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F


class _Cut(Exception):
    """A record runs past the end of the available bytes."""


def _string(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    if pos + 4 + n > len(buf):
        raise _Cut
    return bytes(buf[pos + 4: pos + 4 + n]).decode("utf-8", "replace"), pos + 4 + n


def _records(buf: memoryview, pos: int, end: int) -> Iterator[tuple[int, memoryview]]:
    """(opcode, content) of each whole record in ``buf[pos:end]``; :class:`_Cut` at a cut-off one."""
    while pos + 9 <= end:
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        start = pos + 9
        if start + length > end:
            raise _Cut
        yield op, buf[start: start + length]
        pos = start + length
    if pos != end:
        raise _Cut


def _partial_decompress(data: bytes, compression: str) -> bytes:
    """As many bytes as a (possibly cut off) compressed chunk yields."""
    if compression == "":
        return data
    try:
        if compression == "zstd":
            try:
                from compression import zstd  # type: ignore[import-not-found]
            except ImportError:
                from backports import zstd  # type: ignore[no-redef]
            return zstd.ZstdDecompressor().decompress(data)
        if compression == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data)
    except Exception:  # noqa: BLE001 - a cut-off frame yields nothing usable: keep what came before
        return b""
    return b""


class SalvageReader:
    """Topics and whole messages of an MCAP file, with or without its summary and footer.

    ``topics`` (topic -> message type), ``message_counts``, ``complete`` (a footer was found) and
    ``stopped_at`` (bytes read before the first cut-off record) are filled on construction by one scan;
    :meth:`messages` scans again and yields ``(topic, log_time_ns, cdr_bytes)`` in file order.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        with self.path.open("rb") as f:
            if f.read(8) != MAGIC:
                raise ValueError(f"{self.path} does not start with the MCAP magic bytes")
        self.size = self.path.stat().st_size
        self.topics: dict[str, str] = {}
        self.message_counts: dict[str, int] = {}
        self.complete = False
        self.stopped_at = 0
        for topic, _, _ in self._scan(None, copy=False):
            self.message_counts[topic] = self.message_counts.get(topic, 0) + 1

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        yield from self._scan(topics, copy=True)

    # -- the scan ------------------------------------------------------------------------------------------
    def _scan(self, wanted: set[str] | None, copy: bool) -> Iterator[tuple[str, int, bytes]]:
        schemas: dict[int, str] = {}
        channels: dict[int, str] = {}
        with self.path.open("rb") as f:
            buf = memoryview(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ))
        pos = 8
        while pos + 9 <= len(buf):
            op = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            start = pos + 9
            whole = start + length <= len(buf)
            if op == OP_FOOTER and whole:
                self.complete, pos = True, start + length
                break
            try:
                rec = buf[start: start + length] if whole else buf[start:]
                if op == OP_CHUNK:
                    yield from self._chunk(rec, not whole, schemas, channels, wanted, copy)
                elif whole:
                    yield from self._record(op, rec, schemas, channels, wanted, copy)
            except (_Cut, struct.error):
                break
            if not whole:
                break
            pos = start + length
        self.stopped_at = pos

    def _record(self, op: int, rec: memoryview, schemas: dict[int, str], channels: dict[int, str],
                wanted: set[str] | None, copy: bool) -> Iterator[tuple[str, int, bytes]]:
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", rec, 0)
            schemas[sid], _ = _string(rec, 2)
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", rec, 0)
            topic, pos = _string(rec, 4)
            encoding, _ = _string(rec, pos)
            if encoding == "cdr" and schemas.get(sid):
                channels[cid] = topic
                self.topics.setdefault(topic, schemas[sid])
        elif op == OP_MESSAGE:
            cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", rec, 0)
            topic = channels.get(cid)
            if topic is not None and (wanted is None or topic in wanted):
                yield topic, log_time, bytes(rec[22:]) if copy else b""

    def _chunk(self, rec: memoryview, cut: bool, schemas: dict[int, str], channels: dict[int, str],
               wanted: set[str] | None, copy: bool) -> Iterator[tuple[str, int, bytes]]:
        """Records of a chunk; when the chunk itself is cut off, its whole messages and then :class:`_Cut`."""
        compression, pos = _string(rec, 28)
        (size,) = struct.unpack_from("<Q", rec, pos)
        data = bytes(rec[pos + 8: pos + 8 + size])
        inner = memoryview(_partial_decompress(data, compression))
        for op, sub in _records_lenient(inner) if cut else _records(inner, 0, len(inner)):
            yield from self._record(op, sub, schemas, channels, wanted, copy)
        if cut:
            raise _Cut


def _records_lenient(buf: memoryview) -> Iterator[tuple[int, memoryview]]:
    """The whole records at the start of a cut-off buffer."""
    try:
        yield from _records(buf, 0, len(buf))
    except _Cut:
        return
