"""Reading rosbag2 bags (MCAP storage), intact or truncated, with the ``mcap`` library.

The one reader of every tool (dz-analyze, its replay, dz-identify --from-bag, recovery). Every
file is walked record by record with the ``mcap`` library's record parsers, every chunk
CRC-checked (and the data section CRC, when the writer stored one): a corrupt chunk is skipped,
reported by file and byte offset, and the rest of the file is still read. A closed file's summary
(its own CRC checked) supplies the schemas and channels when those records are the ones
damaged, the chunk offsets to resume at after a damaged record header, and the message count
to compare with. A file without summary (its writer was killed) is read up to its last complete
record. The :class:`~dz_control.bag.report.BagReport` says what was lost; nothing raises on
damaged content, only on a file that is not MCAP at all.
"""
from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Iterator, Sequence

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, McapRecord, Message, Metadata, Schema
from mcap.summary import Summary
from mcap.stream_reader import breakup_chunk
from rosbags.typesys import TypesysError, get_types_from_msg

from dz_control.bag.common import DZ_METADATA, typestore
from dz_control.bag.report import BagReport, FileReport
from dz_control.errors import BagReadError, ParameterError
from dz_control.paramyaml import safe_load_limited

try:
    from zstandard import ZstdError
except ImportError:  # mcap reads zstd chunks only when zstandard is installed
    ZstdError = McapError

__all__ = ['BagMessage', 'BagReader']

_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA = 2, 3, 4, 5, 6, 12
_OP_DATA_END = 15
_FOOTER_RECORD = 9 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
#: Largest ``metadata.yaml`` read (its custom_data holds the run's parameter files).
_MAX_METADATA_BYTES = 16 << 20
# What a torn or corrupt record raises: CRC mismatch (McapError), short or garbled fields,
# zstd (ZstdError) and lz4 (RuntimeError) decompression failures.
_DECODE_ERRORS = (McapError, ValueError, zlib.error, struct.error, EOFError, ZstdError,
                  RuntimeError)


@dataclass(frozen=True)
class BagMessage:
    """One recorded message.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 type name.
        log_time: Receive time (ns).
        publish_time: Publisher send time (ns).
        sequence: Publisher sequence number (0 when unknown).
        data: CDR bytes.
    """

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    def decode(self) -> Any:
        """Deserialize with the Jazzy typestore (types the bag defines are registered on read)."""
        return typestore().deserialize_cdr(self.data, self.msgtype)


def _read_summary(stream: BinaryIO, size: int, report: FileReport) -> Summary | None:
    """The summary of a closed file, or None (no footer, no summary, or a summary whose CRC
    does not match: then the file is walked without it and the report says why)."""
    if size < 2 * len(_MAGIC) + _FOOTER_RECORD:
        return None
    stream.seek(size - len(_MAGIC) - _FOOTER_RECORD)
    tail = stream.read(_FOOTER_RECORD + len(_MAGIC))
    if tail[-len(_MAGIC):] != _MAGIC or tail[0] != _OP_FOOTER:
        return None
    summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
    if summary_start == 0:
        return None
    if not len(_MAGIC) <= summary_start < size - len(_MAGIC) - _FOOTER_RECORD:
        report.errors.append(f'footer at byte {size - len(_MAGIC) - _FOOTER_RECORD}: summary '
                             f'offset {summary_start} outside the file; summary not used')
        report.bad_chunks += 1
        return None
    if summary_crc:
        stream.seek(summary_start)
        crc = zlib.crc32(stream.read(size - len(_MAGIC) - 4 - summary_start))
        if crc != summary_crc:
            report.errors.append(f'summary at byte {summary_start}: CRC mismatch (stored '
                                 f'{summary_crc:#010x}, computed {crc:#010x}); not used')
            report.bad_chunks += 1
            return None
    stream.seek(0)
    try:
        return make_reader(stream).get_summary()
    except _DECODE_ERRORS + (OSError, KeyError, IndexError) as err:
        report.errors.append(f'summary at byte {summary_start}: {type(err).__name__}: {err}')
        report.bad_chunks += 1
        return None


def _walk_records(stream: BinaryIO, size: int, report: FileReport,
                  chunk_offsets: Sequence[int] = ()) -> Iterator[McapRecord]:
    """Records of the data section in file order, chunks opened and CRC-checked.

    A chunk whose CRC, compression or records do not check out is skipped and reported by its
    byte offset; the walk goes on with the next record. A record header that does not fit the
    file ends the walk like a truncation, unless the summary's chunk index (``chunk_offsets``)
    gives the next chunk to resume at. The data section CRC (``DataEnd``) is checked when the
    walk read the whole section and the writer stored one.

    Args:
        stream: The file.
        size: File size (bytes).
        report: Filled: ``complete`` (a ``DataEnd`` or footer was reached), ``truncated_bytes``,
            ``bad_chunks`` and ``errors``.
        chunk_offsets: Start offsets of the chunks listed in an intact summary (to resume after
            a damaged record header and to report chunks never reached).

    Raises:
        BagReadError: The file does not start with the MCAP magic.
    """
    stream.seek(0)
    magic = stream.read(len(_MAGIC))
    if magic != _MAGIC:
        raise BagReadError(f'{report.path}: not an MCAP file ({size} bytes, bad magic)')
    pos, crc, crc_valid = len(_MAGIC), zlib.crc32(magic), True
    pending = sorted(chunk_offsets)
    seen: set[int] = set()
    report.complete = False

    def resume(after: int, why: str) -> int | None:
        """Offset of the next listed chunk after ``after``, reporting the skipped bytes."""
        nxt = next((o for o in pending if o > after), None)
        report.bad_chunks += 1
        report.errors.append(f'record at byte {after}: {why}'
                             + (f'; resumed at chunk {nxt}' if nxt is not None else ''))
        return nxt

    while True:
        stream.seek(pos)
        head = stream.read(9)
        if len(head) < 9:
            break
        opcode, length = struct.unpack('<BQ', head)
        if pos + 9 + length > size:
            if not pending or pos >= pending[-1]:
                break  # torn tail: a truncation, reported as such
            nxt = resume(pos, f'record length {length} runs past the end of the file')
            if nxt is None:
                break
            pos, crc_valid = nxt, False
            continue
        body = stream.read(length)
        if opcode == _OP_DATA_END:
            report.complete = True
            stored = struct.unpack_from('<I', body)[0] if len(body) >= 4 else 0
            if stored and crc_valid and crc != stored:
                report.bad_chunks += 1
                report.errors.append(f'data section CRC mismatch (stored {stored:#010x}, '
                                     f'computed {crc:#010x}): a record outside the chunks '
                                     'is corrupt')
            break
        if opcode == _OP_FOOTER:
            report.complete = True
            break
        crc = zlib.crc32(body, zlib.crc32(head, crc))
        record_pos, pos = pos, pos + 9 + length
        sub = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == _OP_CHUNK:
                records = breakup_chunk(Chunk.read(sub), validate_crc=True)
                seen.add(record_pos)
                yield from records  # type: ignore[misc]
            elif opcode == _OP_SCHEMA:
                yield Schema.read(sub)
            elif opcode == _OP_CHANNEL:
                yield Channel.read(sub)
            elif opcode == _OP_MESSAGE:
                yield Message.read(sub, length)
            elif opcode == _OP_METADATA:
                yield Metadata.read(sub)
        except _DECODE_ERRORS + (KeyError, IndexError, MemoryError) as err:
            report.bad_chunks += 1
            kind = 'chunk' if opcode == _OP_CHUNK else f'record (opcode {opcode:#04x})'
            report.errors.append(f'{kind} at byte {record_pos}: {type(err).__name__}: {err}')
            seen.add(record_pos)
    lost = [o for o in pending if o not in seen and o < size]
    if lost:
        report.bad_chunks += len(lost)
        report.errors.append(f'chunk(s) listed in the summary never read, at byte(s) '
                             f'{", ".join(map(str, lost[:10]))}{" ..." if len(lost) > 10 else ""}')
    report.truncated_bytes = 0 if report.complete else size - pos


def _register_schema(schema: Schema, path: Path) -> None:
    """Add the types of a ros2msg schema to the typestore when the Jazzy store lacks them.

    Raises:
        BagReadError: The schema text of the file at ``path`` does not parse.
    """
    store = typestore()
    if schema.name in store.fielddefs or schema.encoding != 'ros2msg':
        return
    types: dict[str, Any] = {}
    try:
        sections = schema.data.decode().split('=' * 80 + '\n')
        types.update(get_types_from_msg(sections[0], schema.name))
        for section in sections[1:]:
            first, _, body = section.partition('\n')
            name = first.removeprefix('MSG: ').strip()
            if '/msg/' not in name and name.count('/') == 1:
                name = name.replace('/', '/msg/')
            types.update(get_types_from_msg(body, name))
        store.register(types)
    except (TypesysError, ValueError, KeyError, IndexError, TypeError) as err:
        raise BagReadError(f'{path}: bad schema {schema.name!r}: {err}') from None


def _file_index(path: Path) -> tuple[int, str]:
    """Sort key of ``<bag>_<n>.mcap``: (n, name)."""
    stem = path.stem.rpartition('_')[2]
    return (int(stem), path.name) if stem.isdigit() else (0, path.name)


class BagReader:
    """Read a bag directory (or a single ``.mcap``) with the ``mcap`` library.

    Intact files are read through their index; a file without summary (writer killed) is
    walked record by record up to its last complete chunk, and :attr:`report` says what was lost.

    Args:
        path: Bag directory or MCAP file.

    Attributes:
        path: The bag.
        report: Integrity report, filled by :meth:`messages`.
        offered_qos: Topic -> the ``offered_qos_profiles`` YAML text of its channel (see
            :func:`~dz_control.bag.common.parse_qos_yaml`), filled by :meth:`messages` for
            every channel of the files read, whatever the topic filter.

    Raises:
        BagReadError: Path missing, unreadable ``metadata.yaml``, or no MCAP file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise BagReadError(f'Bag {self.path} does not exist')
        self.report = BagReport(self.path)
        self.offered_qos: dict[str, str] = {}
        meta_path = self.path / 'metadata.yaml'
        files: list[Path] = []
        if self.path.is_dir() and meta_path.exists():
            try:
                text = meta_path.read_bytes()[:_MAX_METADATA_BYTES + 1].decode('utf-8')
                info = safe_load_limited(text, str(meta_path), max_bytes=_MAX_METADATA_BYTES,
                                         max_nodes=1_000_000)['rosbag2_bagfile_information']
                self.report.version = int(info['version'])
                files = [self.path / Path(p).name for p in info['relative_file_paths']]
                for entry in info['topics_with_message_count']:
                    meta = entry['topic_metadata']
                    self.report.topics[meta['name']] = meta['type']
                    self.report.expected_counts[meta['name']] = int(entry['message_count'])
                self.report.custom_data = dict(info.get('custom_data') or {})
                self.report.has_metadata = True
            except (OSError, ParameterError, KeyError, TypeError, ValueError) as err:
                raise BagReadError(f'Could not read metadata at {meta_path}: {err}') from None
        self.report.single_file = self.path.is_file()
        if not files:
            files = (sorted(self.path.glob('*.mcap'), key=_file_index) if self.path.is_dir()
                     else [self.path])
        if not files:
            raise BagReadError(f'No MCAP file in {self.path}')
        self._files = files

    @property
    def files(self) -> tuple[Path, ...]:
        """The MCAP files of the bag, in order (those listed in the metadata may be missing)."""
        return tuple(self._files)

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order per file, files in order; fills :attr:`report`.

        A file listed in ``metadata.yaml`` but absent is reported incomplete, not an error.

        Args:
            topics: Only these topics (all when None).

        Raises:
            BagReadError: A file cannot be opened or is not MCAP. Damaged content (CRC,
                compression, torn records, a schema that does not parse) is skipped and
                reported in :attr:`report`, never raised.
        """
        self.report.files = []
        self.report.counts = {}
        wanted = set(topics) if topics is not None else None
        self.report.read_topics = wanted
        for path in self._files:
            rep = FileReport(path)
            self.report.files.append(rep)
            if not path.exists():
                rep.complete = False
                continue
            yield from self._read_file(path, rep, wanted)

    def read_all(self, topics: Sequence[str] | None = None) -> list[BagMessage]:
        """All messages as a list (see :meth:`messages`)."""
        return list(self.messages(topics))

    def _read_file(self, path: Path, rep: FileReport,
                   wanted: set[str] | None) -> Iterator[BagMessage]:
        try:
            size = path.stat().st_size
            stream = path.open('rb')
        except OSError as err:
            raise BagReadError(f'Cannot read {path}: {err.strerror or err}') from None
        with stream:
            try:
                summary = _read_summary(stream, size, rep)
            except OSError as err:
                raise BagReadError(f'Cannot read {path}: {err.strerror or err}') from None
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            offsets: list[int] = []
            if summary is not None:
                if summary.statistics is not None:
                    rep.summary_messages = summary.statistics.message_count
                schemas.update(summary.schemas)
                for schema in summary.schemas.values():
                    self._register(schema, path, rep)
                channels.update(summary.channels)
                for channel in summary.channels.values():
                    self._add_qos(channel)
                offsets = [c.chunk_start_offset for c in summary.chunk_indexes]
            for rec in _walk_records(stream, size, rep, offsets):
                if isinstance(rec, Schema):
                    schemas.setdefault(rec.id, rec)
                    self._register(rec, path, rep)
                elif isinstance(rec, Channel):
                    self._add_qos(rec)
                    channels.setdefault(rec.id, rec)
                elif isinstance(rec, Metadata):
                    if rec.name == DZ_METADATA and not self.report.custom_data:
                        self.report.custom_data = dict(rec.metadata)
                elif isinstance(rec, Message):
                    channel = channels.get(rec.channel_id)
                    schema = schemas.get(channel.schema_id) if channel is not None else None
                    if channel is None or schema is None:
                        rep.orphans += 1  # its channel or schema was in a corrupt chunk
                        continue
                    if wanted is not None and channel.topic not in wanted:
                        continue
                    self.report.topics.setdefault(channel.topic, schema.name)
                    yield self._count(rep, BagMessage(channel.topic, schema.name, rec.log_time,
                                                      rec.publish_time, rec.sequence, rec.data))

    def _register(self, schema: Schema, path: Path, rep: FileReport) -> None:
        """Register a schema's types; a schema that does not parse is reported, not raised
        (its topic's messages then fail to decode, and the analysis says so)."""
        try:
            _register_schema(schema, path)
        except BagReadError as err:
            if str(err) not in rep.errors:
                rep.errors.append(str(err))

    def _add_qos(self, channel: Channel) -> None:
        self.offered_qos.setdefault(channel.topic,
                                    channel.metadata.get('offered_qos_profiles', ''))

    def _count(self, rep: FileReport, msg: BagMessage) -> BagMessage:
        rep.messages += 1
        rep.last_log_time = max(rep.last_log_time, msg.log_time)
        self.report.counts[msg.topic] = self.report.counts.get(msg.topic, 0) + 1
        return msg
