"""The ``.rrd`` file of a recording, written from Rerun's encoded bytes.

A recording is one Rerun stream: a header of :data:`RRD_HEADER_BYTES` and then messages.
:class:`RrdFile` appends the messages that a ``rr.RecordingStream``'s binary stream
encodes, so that a write error is an exception here (Rerun's own file sink logs it and
later flushes hang) and the length of the file at every flush is known exactly
(checkpoints cut a continued recording back to one). A file of a killed process ends at
its last complete flush and reads as it is; :meth:`RrdFile.add_footer` rewrites a
completed one with Rerun's footer (its index).
"""

from __future__ import annotations

import os
import struct
import warnings
from collections import deque
from collections.abc import Callable
from pathlib import Path

import rerun as rr

from ..errors import RecordingError
from .schema import APPLICATION_ID, PATH_STATUS, PROPERTIES_PATH
from .style import make_blueprint

__all__ = ["RRD_HEADER_BYTES", "FOOTER_MAX_BYTES", "RrdFile", "check_output_path",
           "check_append_path", "rrd_messages"]


def check_output_path(path: str | os.PathLike[str]) -> Path:
    """Check that a recording can be written at ``path``; return it as a ``Path``.

    Raises :class:`tigrain.errors.RecordingError` naming the problem when the suffix is not
    ``.rrd``, the path is a directory, its parent folder is missing or not a folder, or the file
    cannot be opened for writing. Called before any simulation starts.
    """
    p = Path(path)
    if p.is_dir():
        raise RecordingError(f"recording path '{p}' is a directory; give a file name such as '{p / 'run.rrd'}'")
    if p.suffix != ".rrd":
        raise RecordingError(f"recording path '{p}' must end in .rrd (Rerun's file format)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise RecordingError(f"cannot write recording '{p}': folder '{parent}' does not exist (create it first)")
    if not parent.is_dir():
        raise RecordingError(f"cannot write recording '{p}': '{parent}' is not a folder")
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise RecordingError(f"cannot write recording '{p}': {exc.strerror or exc}") from exc
    if not existed:
        p.unlink(missing_ok=True)
    return p


#: Length of the header every ``.rrd`` stream starts with: ``RRF2``, SDK version, options.
RRD_HEADER_BYTES = 12

#: A completed recording up to this size is rewritten once, compacted and with Rerun's footer
#: (its index); the rewrite holds several times the file in memory (``docs/recording.md``).
FOOTER_MAX_BYTES = 384 * 1024 * 1024


def check_append_path(path: str | os.PathLike[str], keep: int) -> Path:
    """Check that the recording at ``path`` can be continued after its first ``keep`` bytes.

    Raises :class:`tigrain.errors.RecordingError` when the file is missing, not an ``.rrd``,
    shorter than ``keep`` bytes, or cannot be opened for writing.
    """
    p = Path(path)
    if p.suffix != ".rrd":
        raise RecordingError(f"recording path '{p}' must end in .rrd (Rerun's file format)")
    if not p.is_file():
        raise RecordingError(f"cannot continue recording '{p}': no such file")
    size = p.stat().st_size
    if size < max(int(keep), RRD_HEADER_BYTES):
        raise RecordingError(f"cannot continue recording '{p}': it holds {size} bytes, fewer than the "
                             f"{keep} written before the checkpoint")
    try:
        with open(p, "r+b") as f:
            head = f.read(RRD_HEADER_BYTES)
    except OSError as exc:
        raise RecordingError(f"cannot write recording '{p}': {exc.strerror or exc}") from exc
    if not head.startswith(b"RRF"):
        raise RecordingError(f"cannot continue '{p}': it is not a Rerun recording")
    return p


def rrd_messages(blob: bytes, header: bytes | None = None) -> bytes:
    """The messages of one encoded ``.rrd`` stream: without its header, end-of-stream message and footer.

    Framing (rerun-sdk 0.41): a :data:`RRD_HEADER_BYTES` header, then messages of a 16-byte
    header (kind u64, payload length u64, little-endian) and the payload; kind 0 ends the
    stream and carries the footer. Messages of streams with the same header can be appended
    to an open stream: the result is one stream with more messages. ``header``, when given,
    must equal the stream's header (same encoding options).
    """
    if len(blob) < RRD_HEADER_BYTES or not blob.startswith(b"RRF"):
        raise RecordingError("Rerun produced an encoded stream without an RRD header")
    if header is not None and blob[:RRD_HEADER_BYTES] != header:
        raise RecordingError(f"Rerun encodes with header {blob[:RRD_HEADER_BYTES]!r}, the file has "
                             f"{header!r}: the recording was written by another encoder version")
    off = RRD_HEADER_BYTES
    while off + 16 <= len(blob):
        kind, length = struct.unpack_from("<QQ", blob, off)
        if kind == 0:
            return blob[RRD_HEADER_BYTES:off]
        off += 16 + length
    if off != len(blob):
        raise RecordingError("Rerun produced an encoded stream that ends inside a message")
    return blob[RRD_HEADER_BYTES:off]


def _compacted(chunks: list) -> list:
    """A recording's chunks compacted (Rerun's ``LIVE`` profile) with its properties and
    status where the run wrote them: the static chunks written before the first data on a
    timeline first, as they were (a file cut short still says what it is), the later
    properties and the status last (a file cut short anywhere before its end never reads
    as finished). Only the data between are merged."""
    def meta(chunk) -> bool:
        return chunk.entity_path.startswith((PROPERTIES_PATH, PATH_STATUS))

    k = next((i for i, c in enumerate(chunks) if not c.is_static), len(chunks))
    data = [c for c in chunks[k:] if not meta(c)]
    store = rr.chunk.LazyChunkStream.from_iter(data).collect(
        optimize=rr.chunk.OptimizationProfile.LIVE)
    return chunks[:k] + list(store.stream()) + [c for c in chunks[k:] if meta(c)]


class RrdFile:
    """One recording's file: opened new (or cut back to ``append_after`` bytes and
    continued), appended to at each flush, closed, and once completed rewritten with a
    footer.

    ``size`` is the file's length at the last complete flush; ``boundaries`` the (length,
    last logged time) of the flushes since the last pinned one, oldest first: where a file
    that can no longer be written is cut back to say why it stopped.
    """

    def __init__(self, path: str | os.PathLike[str], append_after: int | None = None):
        self.path = (check_output_path(path) if append_after is None
                     else check_append_path(path, append_after))
        self.append_after = append_after
        self.header: bytes | None = None
        self.fd: int | None = None
        self.size = 0
        self.boundaries: deque[tuple[int, float | None]] = deque(maxlen=256)

    @property
    def is_new(self) -> bool:
        """Whether this file starts a recording (not the continuation of one)."""
        return self.append_after is None

    def open(self) -> None:
        """Create (or truncate) the file, or cut the continued one back to ``append_after``."""
        if self.is_new:
            self.fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            self.size = 0
        else:
            with open(self.path, "rb") as f:
                self.header = f.read(RRD_HEADER_BYTES)
            self.fd = os.open(self.path, os.O_WRONLY)
            os.ftruncate(self.fd, int(self.append_after))
            self.size = int(self.append_after)
        os.lseek(self.fd, 0, os.SEEK_END)

    def append(self, blob: bytes | None) -> None:
        """Append the messages of an encoded stream (from the header on, for a new file)."""
        if not blob:
            return
        if self.header is None:  # a new file: it starts with the stream's header
            self.header = bytes(blob[:RRD_HEADER_BYTES])
            data = memoryview(self.header + rrd_messages(blob, self.header))
        else:
            data = memoryview(rrd_messages(blob, self.header))
        while data:
            n = os.write(self.fd, data)
            data = data[n:]
        self.size = os.lseek(self.fd, 0, os.SEEK_CUR)

    def mark(self, t: float | None, pin: bool) -> None:
        """Note a complete flush at ``size`` (``pin``: the bytes so far are kept for good)."""
        if pin:
            self.boundaries.clear()
        if not self.boundaries or self.boundaries[-1][0] != self.size:
            self.boundaries.append((self.size, t))

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def write_at_end(self, data: bytes) -> bool:
        """Append ``data`` (messages) after ``size`` with a plain write; False if it fails."""
        try:
            with open(self.path, "r+b") as f:
                f.seek(self.size)
                f.write(data)
                f.flush()
        except OSError:
            os.truncate(self.path, self.size)
            return False
        self.size += len(data)
        return True

    def fail(self, reason: Callable[[], bytes], t: float | None) -> tuple[bool, float | None]:
        """The file cannot be written further: close it, drop a message cut off by the
        failed write, and append the messages ``reason()`` at the last flush when there is
        room for them, else after an earlier one (the newest unpinned data give way to the
        reason, pinned bytes never do). Returns (whether the reason was written, the last
        logged time the file keeps)."""
        self.close()
        said = False
        try:
            os.truncate(self.path, self.size)
            while self.size >= RRD_HEADER_BYTES:
                said = self.write_at_end(reason())
                if said or len(self.boundaries) < 2:
                    break
                self.boundaries.pop()
                self.size, t = self.boundaries[-1]
                os.truncate(self.path, self.size)
        except OSError:
            pass
        return said, t

    def add_footer(self, recording_id: str, start_time_ns: int) -> bool:
        """Rewrite the closed file as one stream ending in Rerun's footer; False if skipped.

        The chunks are read back, compacted (Rerun's own merging of small chunks into larger
        ones, its ``LIVE`` profile: the same rows, fewer and larger chunks; the properties
        and ``/run/status`` stay where they were, :func:`_compacted`) and encoded again in
        one go (in memory, so only up to :data:`FOOTER_MAX_BYTES`), written beside the
        file and renamed over it: the file is whole at every moment. Skipped, keeping the
        file as it is, when the folder has less free space than twice the file or anything
        goes wrong.
        """
        import resource

        size = self.size
        if size > FOOTER_MAX_BYTES:
            return False
        try:
            st = os.statvfs(self.path.parent)
            soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        except (OSError, ValueError):
            return False
        if st.f_bavail * st.f_frsize < 2 * size or (soft != resource.RLIM_INFINITY and soft < 2 * size):
            return False
        tmp = self.path.with_name(self.path.name + ".footer")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "no footer" (that is the point)
                reader = rr.chunk.RrdReader(self.path)
                store = next(s for s in reader.recordings() if s.recording_id == recording_id)
                rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
                stream = rec.binary_stream()
                rec.send_blueprint(make_blueprint(), make_active=False, make_default=True)
                for chunk in _compacted(list(reader.stream(store=store))):
                    rec.send_chunks(chunk)
                rec.send_recording_start_time_nanos(start_time_ns)
                blob = stream.read(flush=True)
                rec.disconnect()
            if not blob or b"RRF2FOOT" not in blob[-16:]:
                return False
            with open(tmp, "wb") as f:
                f.write(blob)
            os.replace(tmp, self.path)
        except BaseException as exc:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            if not isinstance(exc, Exception):
                raise  # an interrupt: the file is as it was
            return False
        self.size = len(blob)
        return True
