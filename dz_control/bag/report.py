"""Integrity report of reading a bag: what each MCAP file held, and what was lost.

:class:`~dz_control.bag.reader.BagReader` fills it while its messages are read; the analysis
prints its :attr:`BagReport.problems`, and recovery stores them in the recovered bag, so a loss
is never silent.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ['BagReport', 'FileReport']


@dataclass
class FileReport:
    """What was found in one MCAP file.

    Attributes:
        path: The file.
        complete: Footer and summary present (the writer closed the file).
        messages: Messages read.
        summary_messages: Message count in the summary statistics (None when missing).
        truncated_bytes: Bytes after the last complete record (0 when complete).
        bad_chunks: Chunks skipped because of a CRC or decompression error.
        errors: Why each of the ``bad_chunks`` was skipped, one line each (byte offset of the
            record and the decoder's message).
        last_log_time: Log time of the last message read (ns), 0 when none.
        orphans: Messages skipped because their channel or schema record was lost.
    """

    path: Path
    complete: bool = True
    messages: int = 0
    summary_messages: int | None = None
    truncated_bytes: int = 0
    bad_chunks: int = 0
    errors: list[str] = field(default_factory=list)
    last_log_time: int = 0
    orphans: int = 0


@dataclass
class BagReport:
    """Integrity report of a bag, filled while its messages are read.

    Attributes:
        path: Bag directory (or single MCAP file).
        has_metadata: ``metadata.yaml`` present and readable.
        version: ``metadata.yaml`` version (0 when missing).
        custom_data: ``custom_data`` of ``metadata.yaml``, else the MCAP ``dz_servo`` record.
        topics: Topic name -> type.
        expected_counts: Per-topic counts from ``metadata.yaml`` (empty when missing).
        counts: Per-topic messages actually read.
        files: Per-file reports.
        read_topics: The topic filter of the last read (None = all); counts are checked
            against the metadata for these only.
        single_file: The bag was given as one ``.mcap`` file (no ``metadata.yaml`` is
            expected: a closed file is complete on its own).
        decode_problems: What the analysis found in the decoded messages (undecodable
            messages, a topic of an unexpected type, non-finite or absurd values).
    """

    path: Path
    has_metadata: bool = False
    version: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    expected_counts: dict[str, int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    files: list[FileReport] = field(default_factory=list)
    read_topics: set[str] | None = None
    single_file: bool = False
    decode_problems: list[str] = field(default_factory=list)

    def _expected(self) -> dict[str, int]:
        return {k: v for k, v in self.expected_counts.items()
                if self.read_topics is None or k in self.read_topics}

    @property
    def complete(self) -> bool:
        """True when the bag was closed cleanly and every message listed was read."""
        if self.decode_problems:
            return False
        if not (self.has_metadata or self.single_file):
            return False
        if not all(f.complete and not f.bad_chunks and not f.errors and not f.orphans
                   for f in self.files):
            return False
        return all(self.counts.get(k, 0) == v for k, v in self._expected().items())

    @property
    def problems(self) -> list[str]:
        """Human-readable list of what is missing; empty for a complete bag."""
        out: list[str] = []
        if not self.has_metadata and not self.single_file:
            out.append('metadata.yaml missing: the recorder did not close the bag (killed?)')
        for f in self.files:
            if not f.complete:
                out.append(f'{f.path.name}: no summary/footer, recovered {f.messages} messages '
                           f'up to the last complete chunk (log time {f.last_log_time} ns); '
                           f'{f.truncated_bytes} trailing bytes lost')
            elif (self.read_topics is None and f.summary_messages is not None
                  and f.summary_messages != f.messages):
                out.append(f'{f.path.name}: summary lists {f.summary_messages} messages, '
                           f'read {f.messages}')
            if f.bad_chunks or f.errors:
                why = '; '.join(f.errors)
                out.append(f'{f.path}: {f.bad_chunks} corrupt record(s) or chunk(s) skipped'
                           + (f' ({why})' if why else ''))
            if f.orphans:
                out.append(f'{f.path.name}: {f.orphans} messages skipped: their channel or '
                           'schema record was lost')
        for topic, expected in self._expected().items():
            got = self.counts.get(topic, 0)
            if got != expected:
                out.append(f'{topic}: metadata lists {expected} messages, read {got}')
        out.extend(self.decode_problems)
        return out
