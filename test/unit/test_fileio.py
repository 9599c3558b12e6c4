"""The one output writer: atomic, and strict JSON."""
from __future__ import annotations

import json
from pathlib import Path

from dz_control.fileio import write_json_atomic


def test_the_one_json_writer_writes_strict_json(tmp_path: Path) -> None:
    """Non-finite numbers become null: every JSON the tools write parses strictly."""
    path = tmp_path / 'x.json'
    write_json_atomic(path, {'rmse': float('nan'), 'rates': [1.0, float('inf'), -float('inf')]})

    def refuse(name: str) -> None:
        raise ValueError(f'non-strict JSON constant {name}')
    assert json.loads(path.read_text(), parse_constant=refuse) == {
        'rmse': None, 'rates': [1.0, None, None]}


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / 'summary.json'
    write_json_atomic(path, {'a': 1})
    before = path.read_text()
    try:
        write_json_atomic(path, {'a': object()})  # not JSON: the write fails
    except TypeError:
        pass
    else:
        raise AssertionError('an unserializable value was written')
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']
    assert path.stat().st_mode & 0o777 == 0o644
