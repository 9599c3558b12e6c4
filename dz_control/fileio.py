"""Output files: the one atomic writer every tool and node uses.

A reader never sees a partial file, and a failed write leaves any previous file untouched: the
text goes to a temporary file in the destination's directory, is flushed to disk, and is moved
into place atomically (POSIX, within one file system).

No tool overwrites an existing file unless asked: without ``overwrite=True`` (the tools'
``--force``) the temporary file is *linked* to the destination (:func:`os.link` fails when the
name exists, so there is no window between a check and the write) and an existing file is an
:class:`~dz_control.errors.OutputExistsError` (exit code 2). With ``overwrite=True`` it is moved
over the destination with :func:`os.replace` and the file keeps the permission bits it had; a
new file gets ``0666 & ~umask``, as :func:`open` would give it (``mkstemp`` alone leaves 0600).
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from dz_control.errors import OutputExistsError, ParameterError

__all__ = ['check_writable', 'strict_json', 'write_json_atomic', 'write_text_atomic']


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def check_writable(path: str | os.PathLike[str], *, overwrite: bool = False,
                   what: str = 'output') -> Path:
    """Check before a long job that ``path`` can be written: not a directory, and not an
    existing file unless ``overwrite``.

    Raises:
        OutputExistsError: ``path`` exists and ``overwrite`` is False.
        ParameterError: ``path`` is a directory.
    """
    path = Path(path)
    if path.is_dir():
        raise ParameterError(f'{what} {path} is a directory; give a file name')
    if not overwrite and (path.exists() or path.is_symlink()):
        raise OutputExistsError(f'{what} {path} exists; use --force to replace it')
    return path


def write_text_atomic(path: str | os.PathLike[str], text: str, *, overwrite: bool = False,
                      mode: int | None = None, make_parents: bool = True) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Args:
        path: Destination file.
        text: The whole content.
        overwrite: Replace an existing file (keeping its permission bits); else an existing
            ``path`` is an :class:`~dz_control.errors.OutputExistsError`.
        mode: Permission bits of a new file (default ``0666 & ~umask``).
        make_parents: Create missing parent directories; with ``False`` a missing directory is
            a :class:`FileNotFoundError`.

    Returns:
        The path written.

    Raises:
        OutputExistsError: ``path`` exists and ``overwrite`` is False (nothing written).
        ParameterError: ``path`` is a directory.
        OSError: The file could not be written (any previous file is untouched).
    """
    path = check_writable(path, overwrite=overwrite)
    directory = path.parent if str(path.parent) else Path('.')
    if make_parents:
        directory.mkdir(parents=True, exist_ok=True)
    try:
        keep = os.stat(path).st_mode & 0o7777
    except OSError:
        keep = None
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=directory)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, keep if keep is not None else (_umask_mode() if mode is None else mode))
        if overwrite:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)
            except FileExistsError:
                raise OutputExistsError(
                    f'output {path} exists; use --force to replace it') from None
            os.unlink(tmp)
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


def write_json_atomic(path: str | os.PathLike[str], data: Any, *,
                      overwrite: bool = False) -> Path:
    """Write ``data`` as indented, key-sorted, strict JSON to ``path`` atomically (a
    non-finite number becomes ``null``, see :func:`strict_json`; ``overwrite`` as in
    :func:`write_text_atomic`)."""
    return write_text_atomic(path, json.dumps(strict_json(data), indent=2, sort_keys=True,
                                              allow_nan=False) + '\n', overwrite=overwrite)
