"""Output files: the one atomic writer every tool and node uses.

A reader never sees a partial file, and a failed write leaves any previous file untouched: the
text goes to a temporary file in the destination's directory, is flushed to disk, and is moved
over the destination with :func:`os.replace` (atomic on POSIX within one file system).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

__all__ = ['strict_json', 'write_json_atomic', 'write_text_atomic']


def write_text_atomic(path: str | os.PathLike[str], text: str, *, mode: int = 0o644,
                      make_parents: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Args:
        path: Destination file.
        text: The whole content.
        mode: Permission bits of the new file (``mkstemp`` would leave 0600).
        make_parents: Create missing parent directories; with ``False`` a missing directory is
            a :class:`FileNotFoundError`.

    Returns:
        The path written.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path('.')
    if make_parents:
        directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def strict_json(data: Any) -> Any:
    """``data`` with every non-finite float (NaN, +-inf) replaced by ``None``: JSON has no such
    numbers, and a file with ``NaN`` in it does not parse strictly."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: strict_json(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict_json(v) for v in data]
    return data


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented, key-sorted, strict JSON to ``path`` atomically (a
    non-finite number becomes ``null``, see :func:`strict_json`)."""
    return write_text_atomic(path, json.dumps(strict_json(data), indent=2, sort_keys=True,
                                              allow_nan=False) + '\n')
