"""Bag writer/reader: round trip through independent readers, truncation recovery, split."""
from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import MessageIndex
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos

from dz_control.bag import (BagError, BagReader, BagReadError, BagWriter, default_qos,
                            header_stamp_ns, recover_bag, typestore)

from .synthetic_run import PERIOD_NS, write_run

ROOT = Path(__file__).resolve().parents[2]
PERIODIC = ('/joint_states', '/drive/command', '/controller/analysis')


@pytest.fixture(scope='module')
def run2s(tmp_path_factory):
    return write_run(tmp_path_factory.mktemp('bags') / 'run2s', duration_s=2.0)


def test_metadata_yaml_is_version_9(run2s):
    info = yaml.safe_load((run2s.path / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run2s_0.mcap']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts == {'/joint_states': 4000, '/drive/command': 4000,
                      '/controller/analysis': 4000, '/diagnostics': 2}
    assert info['message_count'] == sum(counts.values())
    for topic in info['topics_with_message_count']:
        meta = topic['topic_metadata']
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert parse_qos(meta['offered_qos_profiles'])[0].depth in (10, 100)


def test_anyreader_reads_exact_counts_monotonic_stamps(run2s):
    with AnyReader([run2s.path]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            '/joint_states': 4000, '/drive/command': 4000, '/controller/analysis': 4000,
            '/diagnostics': 2}
        stamps: dict[str, list[int]] = {t: [] for t in PERIODIC}
        positions = []
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic in stamps:
                stamps[conn.topic].append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            if conn.topic == '/joint_states':
                positions.append(msg.position[0])
    for topic, values in stamps.items():
        diffs = np.diff(values)
        assert np.all(diffs == PERIOD_NS), topic
    np.testing.assert_allclose(positions, run2s.position, atol=0)


def test_mcap_library_reads_schema_qos_indexes_and_compression(run2s):
    path = run2s.path / 'run2s_0.mcap'
    with path.open('rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        by_topic = {summary.channels[cid].topic: n
                    for cid, n in stats.channel_message_counts.items()}
        assert by_topic['/joint_states'] == 4000 and by_topic['/diagnostics'] == 2
        # One schema per type, full ros2msg text with its dependencies.
        names = sorted(s.name for s in summary.schemas.values())
        assert names == ['diagnostic_msgs/msg/DiagnosticArray', 'sensor_msgs/msg/JointState']
        js = next(s for s in summary.schemas.values() if s.name.endswith('JointState'))
        assert js.encoding == 'ros2msg'
        assert b'MSG: std_msgs/Header' in js.data and b'MSG: builtin_interfaces/Time' in js.data
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert parse_qos(channel.metadata['offered_qos_profiles'])
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        assert summary.chunk_indexes
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        assert all(c.message_index_offsets for c in summary.chunk_indexes)
        # Chunks close on the 0.5 s log-time interval: 2 s of data -> at least 4 chunks.
        assert len(summary.chunk_indexes) >= 4
        store = typestore()
        count = 0
        last: dict[str, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            msg = store.deserialize_cdr(message.data, schema.name)
            count += 1
            if channel.topic in PERIODIC:
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                assert stamp > last.get(channel.topic, -1)
                last[channel.topic] = stamp
                assert header_stamp_ns(message.data) == stamp
        assert count == stats.message_count


def test_own_reader_matches_and_is_complete(run2s):
    reader = BagReader(run2s.path)
    messages = reader.read_all()
    assert reader.report.complete and reader.report.problems == []
    assert reader.report.counts['/joint_states'] == 4000
    seqs = [m.sequence for m in messages if m.topic == '/joint_states']
    assert seqs == list(range(1, 4001))


def _complete_chunk_counts(path: Path, cut: int) -> int:
    """Messages in chunks that end before byte ``cut``, from the intact file's indexes."""
    data = path.read_bytes()
    with path.open('rb') as f:
        summary = make_reader(f).get_summary()
    total = 0
    for ci in summary.chunk_indexes:
        if ci.chunk_start_offset + ci.chunk_length > cut:
            continue
        for offset in ci.message_index_offsets.values():
            stream = ReadDataStream(io.BytesIO(data[offset + 9:]))
            total += len(MessageIndex.read(stream).records)
    return total


@pytest.mark.parametrize('fraction', [0.02, 0.35, 0.5, 0.8, 0.97])
def test_truncated_file_recovers_complete_chunks_and_reports_loss(run2s, tmp_path, fraction):
    src = run2s.path / 'run2s_0.mcap'
    cut = int(src.stat().st_size * fraction)
    bag = tmp_path / 'killed'
    bag.mkdir()
    (bag / 'killed_0.mcap').write_bytes(src.read_bytes()[:cut])
    reader = BagReader(bag)
    messages = reader.read_all()
    assert len(messages) == _complete_chunk_counts(src, cut)
    assert not reader.report.complete
    problems = reader.report.problems
    assert any('metadata.yaml missing' in p for p in problems)
    assert any('trailing bytes lost' in p for p in problems)
    # What survives is a prefix: per topic, sequence numbers 1..n without holes.
    for topic in PERIODIC:
        seqs = [m.sequence for m in messages if m.topic == topic]
        assert seqs == list(range(1, len(seqs) + 1))
    # The embedded custom data survive (the metadata record written at open).
    assert isinstance(reader.report.custom_data, dict)


def test_recover_bag_writes_a_closed_bag_with_a_loss_note(run2s, tmp_path):
    src = run2s.path / 'run2s_0.mcap'
    bag = tmp_path / 'killed'
    bag.mkdir()
    (bag / 'killed_0.mcap').write_bytes(src.read_bytes()[:src.stat().st_size // 2])
    report = recover_bag(bag, tmp_path / 'fixed')
    with AnyReader([tmp_path / 'fixed']) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/joint_states'] == report.counts['/joint_states'] > 0
    info = yaml.safe_load((tmp_path / 'fixed' / 'metadata.yaml').read_text())
    note = info['rosbag2_bagfile_information']['custom_data']['dz_servo.recovery']
    assert 'trailing bytes lost' in note
    assert BagReader(tmp_path / 'fixed').report.has_metadata



def test_recover_bag_keeps_offered_qos(run2s, tmp_path):
    src = run2s.path / 'run2s_0.mcap'
    bag = tmp_path / 'killed'
    bag.mkdir()
    (bag / 'killed_0.mcap').write_bytes(src.read_bytes()[:src.stat().st_size // 2])
    recover_bag(bag, tmp_path / 'fixed')
    info = yaml.safe_load((tmp_path / 'fixed' / 'metadata.yaml').read_text())
    depths = {t['topic_metadata']['name']: parse_qos(t['topic_metadata']['offered_qos_profiles'])
              for t in info['rosbag2_bagfile_information']['topics_with_message_count']}
    original = yaml.safe_load((run2s.path / 'metadata.yaml').read_text())
    for t in original['rosbag2_bagfile_information']['topics_with_message_count']:
        meta = t['topic_metadata']
        if meta['name'] in depths:
            assert depths[meta['name']] == parse_qos(meta['offered_qos_profiles']), meta['name']


def _second_chunk(path: Path) -> tuple[int, int]:
    with path.open('rb') as f:
        ci = make_reader(f).get_summary().chunk_indexes[1]  # the first holds the channels
    return ci.chunk_start_offset, ci.chunk_length


def test_corrupt_chunk_of_truncated_file_is_skipped_and_reported(run2s, tmp_path):
    src = run2s.path / 'run2s_0.mcap'
    data = bytearray(src.read_bytes()[:int(src.stat().st_size * 0.8)])
    start, length = _second_chunk(src)
    middle = start + length // 2
    data[middle:middle + 64] = bytes(64)
    bag = tmp_path / 'corrupt'
    bag.mkdir()
    (bag / 'corrupt_0.mcap').write_bytes(bytes(data))
    reader = BagReader(bag)
    messages = reader.read_all()
    rep = reader.report.files[0]
    assert rep.bad_chunks == 1 and len(rep.errors) == 1
    assert rep.errors[0].startswith(f'chunk at byte {start}: ')
    assert messages and not reader.report.complete
    assert any(f'1 corrupt record(s) or chunk(s) skipped (chunk at byte {start}' in p
               for p in reader.report.problems)


def test_corrupt_chunk_of_closed_file_is_skipped_and_the_rest_read(run2s, tmp_path):
    """A closed file: the corrupt chunk is reported by file and offset, the others are read."""
    src = run2s.path / 'run2s_0.mcap'
    data = bytearray(src.read_bytes())
    start, length = _second_chunk(src)
    middle = start + length // 2
    data[middle:middle + 64] = bytes(64)
    path = tmp_path / 'corrupt.mcap'
    path.write_bytes(bytes(data))
    reader = BagReader(path)
    messages = reader.read_all()
    whole = BagReader(src).read_all()
    assert 0 < len(messages) < len(whole)
    assert not reader.report.complete
    assert any(str(path) in p and f'chunk at byte {start}' in p for p in reader.report.problems)
    assert any(f'summary lists {len(whole)} messages, read {len(messages)}' in p
               for p in reader.report.problems)


def test_unreadable_input_raises_bag_read_error(tmp_path):
    with pytest.raises(BagReadError, match='does not exist') as info:
        BagReader(tmp_path / 'nope')
    assert isinstance(info.value, BagError) and info.value.exit_code == 2
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagReadError, match='No MCAP file'):
        BagReader(tmp_path / 'empty')
    (tmp_path / 'badmeta').mkdir()
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    with pytest.raises(BagReadError, match='Could not read metadata'):
        BagReader(tmp_path / 'badmeta')
    (tmp_path / 'text.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagReadError, match='bad magic'):
        BagReader(tmp_path / 'text.mcap').read_all()
    with pytest.raises(BagReadError, match='does not exist'):
        recover_bag(tmp_path / 'nope', tmp_path / 'out')
    assert not (tmp_path / 'out').exists()


_KILLED_WRITER = textwrap.dedent('''
    import sys, time
    sys.path.insert(0, {root!r})
    import numpy as np
    from dz_control.bag import BagWriter, typestore
    store = typestore()
    JS = store.types['sensor_msgs/msg/JointState']
    H = store.types['std_msgs/msg/Header']; T = store.types['builtin_interfaces/msg/Time']
    bag = BagWriter({path!r}, chunk_interval_s=0.2,
                    custom_data={{'dz_servo.params.x.yaml': 'a: 1'}})
    ids = [bag.add_topic(t, 'sensor_msgs/msg/JointState')
           for t in ('/joint_states', '/drive/command', '/controller/analysis')]
    start = time.monotonic(); k = 0
    print('started', flush=True)
    while True:
        while time.monotonic() < start + k * 5e-4:
            pass
        msg = JS(header=H(stamp=T(sec=k // 2000, nanosec=(k % 2000) * 500000), frame_id=''),
                 name=['motor'], position=np.array([k * 1e-3]), velocity=np.zeros(1),
                 effort=np.zeros(1))
        data = store.serialize_cdr(msg, JS.__msgtype__)
        for i in ids:
            bag.write(i, time.time_ns(), data, sequence=k + 1)
        bag.flush_if_stale(time.time_ns())
        k += 1
''')


def test_sigkilled_writer_leaves_a_recoverable_bag(tmp_path):
    path = tmp_path / 'sigkill'
    proc = subprocess.Popen([sys.executable, '-c', _KILLED_WRITER.format(root=str(ROOT),
                                                                         path=str(path))],
                            stdout=subprocess.PIPE, cwd=ROOT)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b'started'
    time.sleep(1.5)
    kill_ns = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    reader = BagReader(path)
    messages = reader.read_all()
    assert not reader.report.complete and reader.report.problems
    assert reader.report.custom_data.get('dz_servo.params.x.yaml') == 'a: 1'
    assert messages, reader.report.problems
    for topic in PERIODIC:
        seqs = [m.sequence for m in messages if m.topic == topic]
        assert seqs == list(range(1, len(seqs) + 1))
    # Chunks close every 0.2 s of log time: little more than that is lost (loose on a busy host).
    lost_s = (kill_ns - max(m.log_time for m in messages)) * 1e-9
    assert lost_s < 1.0, lost_s


def test_split_by_duration_writes_several_files_read_as_one(tmp_path):
    store = typestore()
    JS = store.types['sensor_msgs/msg/JointState']
    msg = JS(header=store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        name=['motor'], position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(1))
    data = store.serialize_cdr(msg, JS.__msgtype__)
    with BagWriter(tmp_path / 'split', split_duration_s=0.4) as bag:
        tid = bag.add_topic('/joint_states', JS.__msgtype__, qos=[default_qos()])
        for k in range(2000):
            bag.write(tid, k * PERIOD_NS, data, sequence=k + 1)
    files = sorted(p.name for p in (tmp_path / 'split').glob('*.mcap'))
    assert files == ['split_0.mcap', 'split_1.mcap', 'split_2.mcap']
    with AnyReader([tmp_path / 'split']) as reader:
        assert sum(1 for _ in reader.messages()) == 2000
    reader2 = BagReader(tmp_path / 'split')
    assert [m.sequence for m in reader2.messages()] == list(range(1, 2001))
    assert reader2.report.complete


@pytest.mark.parametrize('kwargs, match', [
    ({'compression': 'gzip'}, 'compression'),
    ({'chunk_size': 0}, 'chunk_size'),
    ({'split_duration_s': -1.0}, 'split_duration_s'),
])
def test_writer_rejects_bad_options(tmp_path, kwargs, match):
    with pytest.raises(BagError, match=match) as info:
        BagWriter(tmp_path / 'bad', **kwargs)
    assert not isinstance(info.value, BagReadError) and info.value.exit_code == 1


def test_writer_refuses_existing_dir_and_unknown_type(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists'):
        BagWriter(tmp_path / 'exists')
    with BagWriter(tmp_path / 'ok') as bag:
        with pytest.raises(BagError, match='not in the Jazzy typestore'):
            bag.add_topic('/x', 'nope_msgs/msg/Nothing')


def test_offline_write_throughput_is_printed(tmp_path, capsys):
    """Benchmark figure (not asserted): messages/s of BagWriter on 2 kHz JointState bytes."""
    store = typestore()
    JS = store.types['sensor_msgs/msg/JointState']
    msg = JS(header=store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        name=['motor'], position=np.zeros(1), velocity=np.zeros(1), effort=np.zeros(1))
    data = store.serialize_cdr(msg, JS.__msgtype__)
    n = 30000
    with BagWriter(tmp_path / 'speed') as bag:
        ids = [bag.add_topic(t, JS.__msgtype__) for t in PERIODIC]
        t0 = time.perf_counter()
        for k in range(n // 3):
            for i in ids:
                bag.write(i, k * PERIOD_NS, data)
        elapsed = time.perf_counter() - t0
    with capsys.disabled():
        print(f'\nBagWriter offline throughput: {n / elapsed:,.0f} msg/s')
    assert os.path.getsize(tmp_path / 'speed' / 'speed_0.mcap') > 0
