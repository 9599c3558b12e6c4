"""Per-process CPU time and resident memory from Linux ``/proc`` (for benchmarks and soaks)."""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ['cpu_seconds', 'rss_mb']

_CLK_TCK = os.sysconf('SC_CLK_TCK')
_PAGE = os.sysconf('SC_PAGE_SIZE')


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def rss_mb(pid: int) -> float:
    return int(Path(f'/proc/{pid}/statm').read_text().split()[1]) * _PAGE / 1e6


#: ``--set NODE.PARAM=VALUE`` overrides applied to every benchmarked run.
_OVERRIDES: list[str] = []
