"""Reading rosbag2 bags (MCAP storage), intact or truncated, with the ``mcap`` library.

A closed file is read through its summary and indexes (chunk CRCs checked). A file without
summary (its writer was killed) is walked record by record up to its last complete record;
chunks are CRC-checked, a corrupt one is skipped and counted, and the
:class:`~dz_control.bag.report.BagReport` says what was lost.
"""
from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.typesys import TypesysError, get_types_from_msg

from dz_control.bag.common import DZ_METADATA, typestore
from dz_control.bag.report import BagReport, FileReport
from dz_control.errors import BagReadError

try:
    from zstandard import ZstdError
except ImportError:  # mcap reads zstd chunks only when zstandard is installed
    ZstdError = McapError

__all__ = ['BagMessage', 'BagReader']

_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA = 2, 3, 4, 5, 6, 12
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


def _walk_records(stream: io.BufferedReader, size: int,
                  report: FileReport) -> Iterator[Schema | Channel | Message | Metadata]:
    """Records of an MCAP file in order, chunks opened, stopping cleanly at a truncation.

    Args:
        stream: The file, at offset 0.
        size: File size (bytes).
        report: Filled: ``complete``, ``truncated_bytes``, ``bad_chunks`` and ``errors``.

    Raises:
        BagReadError: The file does not start with the MCAP magic.
    """
    if stream.read(8) != _MAGIC:
        raise BagReadError(f'{report.path}: not an MCAP file (bad magic)')
    pos = 8
    report.complete = False
    while True:
        head = stream.read(9)
        if len(head) < 9:
            break
        opcode, length = struct.unpack('<BQ', head)
        if pos + 9 + length > size:
            break
        body = stream.read(length)
        record_pos = pos
        pos += 9 + length
        if opcode == _OP_FOOTER:
            report.complete = True
            break
        sub = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == _OP_CHUNK:
                # CRC-checked: a chunk torn by a kill or disk error is skipped and counted.
                yield from breakup_chunk(Chunk.read(sub), validate_crc=True)  # type: ignore[misc]
            elif opcode == _OP_SCHEMA:
                yield Schema.read(sub)
            elif opcode == _OP_CHANNEL:
                yield Channel.read(sub)
            elif opcode == _OP_MESSAGE:
                yield Message.read(sub, length)
            elif opcode == _OP_METADATA:
                yield Metadata.read(sub)
        except _DECODE_ERRORS as err:
            report.bad_chunks += 1
            report.errors.append(f'record at byte {record_pos}: {type(err).__name__}: {err}')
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
    except (TypesysError, UnicodeDecodeError) as err:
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
                info = yaml.safe_load(meta_path.read_text())['rosbag2_bagfile_information']
                self.report.version = int(info['version'])
                files = [self.path / Path(p).name for p in info['relative_file_paths']]
                for entry in info['topics_with_message_count']:
                    meta = entry['topic_metadata']
                    self.report.topics[meta['name']] = meta['type']
                    self.report.expected_counts[meta['name']] = int(entry['message_count'])
                self.report.custom_data = dict(info.get('custom_data') or {})
                self.report.has_metadata = True
            except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
                raise BagReadError(f'Could not read metadata at {meta_path}: {err}') from None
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
            BagReadError: A file cannot be opened, is not MCAP, has a schema that does not
                parse, or has a corrupt chunk although its summary is intact.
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
            raise BagReadError(f'Cannot read {path}: {err}') from None
        with stream:
            try:
                summary = make_reader(stream).get_summary()
            except (McapError, ValueError, struct.error, EOFError):
                summary = None  # no footer or summary: walk the records below
            stream.seek(0)
            if summary is not None and summary.statistics is not None:
                rep.summary_messages = summary.statistics.message_count
                for schema in summary.schemas.values():
                    _register_schema(schema, path)
                for channel in summary.channels.values():
                    self._add_qos(channel)
                yield from self._read_indexed(stream, path, rep, wanted)
            else:
                yield from self._read_walked(stream, size, path, rep, wanted)

    def _read_indexed(self, stream: io.BufferedReader, path: Path, rep: FileReport,
                      wanted: set[str] | None) -> Iterator[BagMessage]:
        """Messages of a closed file through its summary and indexes."""
        try:
            if not self.report.custom_data:
                for meta in make_reader(stream).iter_metadata():
                    if meta.name == DZ_METADATA:
                        self.report.custom_data = dict(meta.metadata)
            stream.seek(0)
            reader = make_reader(stream, validate_crcs=True)
            for schema, channel, msg in reader.iter_messages(
                    topics=list(wanted) if wanted is not None else None):
                assert schema is not None
                self.report.topics.setdefault(channel.topic, schema.name)
                yield self._count(rep, BagMessage(channel.topic, schema.name, msg.log_time,
                                                  msg.publish_time, msg.sequence, msg.data))
        except _DECODE_ERRORS as err:
            raise BagReadError(f'{path}: corrupt although closed, after {rep.messages} '
                               f'messages: {type(err).__name__}: {err}') from None

    def _read_walked(self, stream: io.BufferedReader, size: int, path: Path, rep: FileReport,
                     wanted: set[str] | None) -> Iterator[BagMessage]:
        """Messages of a file without summary, record by record (see :func:`_walk_records`)."""
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for rec in _walk_records(stream, size, rep):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
                _register_schema(rec, path)
            elif isinstance(rec, Channel):
                self._add_qos(rec)
                if rec.schema_id in schemas:  # else its schema was in a corrupt chunk
                    channels[rec.id] = rec
            elif isinstance(rec, Metadata):
                if rec.name == DZ_METADATA and not self.report.custom_data:
                    self.report.custom_data = dict(rec.metadata)
            elif isinstance(rec, Message) and rec.channel_id in channels:
                channel = channels[rec.channel_id]
                if wanted is not None and channel.topic not in wanted:
                    continue
                msgtype = schemas[channel.schema_id].name
                self.report.topics.setdefault(channel.topic, msgtype)
                yield self._count(rep, BagMessage(channel.topic, msgtype, rec.log_time,
                                                  rec.publish_time, rec.sequence, rec.data))

    def _add_qos(self, channel: Channel) -> None:
        self.offered_qos.setdefault(channel.topic,
                                    channel.metadata.get('offered_qos_profiles', ''))

    def _count(self, rep: FileReport, msg: BagMessage) -> BagMessage:
        rep.messages += 1
        rep.last_log_time = max(rep.last_log_time, msg.log_time)
        self.report.counts[msg.topic] = self.report.counts.get(msg.topic, 0) + 1
        return msg
