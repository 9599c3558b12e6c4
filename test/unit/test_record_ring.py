"""The record ring (dz_plant/record_ring.py): what goes in comes out once, in order, with its
time; a reader lapped by the writer loses the oldest, counted, and never gets a torn message;
across processes as the realtime loop uses it."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from dz_plant.record_ring import RecordRing, RingError


@pytest.fixture
def ring():
    made = RecordRing.create(capacity=8, slot_bytes=32)
    yield made
    made.close()


def test_messages_come_out_once_in_order_with_their_times(ring):
    writer = RecordRing.attach(ring.name)
    try:
        for i in range(5):
            writer.write(bytes([i]) * (i + 1), 1000 + i)
        got = ring.read()
        assert got == [(i + 1, 1000 + i, bytes([i]) * (i + 1)) for i in range(5)]
        assert ring.read() == []                      # each message once
        writer.write(b'x', 7)
        assert ring.read() == [(6, 7, b'x')]
        assert ring.lost == 0 and ring.written == 6
    finally:
        writer.close()


def test_a_reader_lapped_by_the_writer_loses_the_oldest_counted(ring):
    for i in range(20):                               # capacity 8: 12 overwritten unread
        ring.write(i.to_bytes(4, 'little'), i)
    got = ring.read()
    assert [int.from_bytes(d, 'little') for _, _, d in got] == list(range(12, 20))
    assert [s for s, _, _ in got] == list(range(13, 21))  # the gap is in the sequence too
    assert ring.lost == 12


def test_read_at_most_and_too_big_messages(ring):
    for i in range(6):
        ring.write(b'a', i)
    assert [s for s, _, _ in ring.read(most=4)] == [1, 2, 3, 4]
    assert [s for s, _, _ in ring.read()] == [5, 6]
    ring.write(b'z' * 33, 0)                          # over slot_bytes: dropped, counted
    assert ring.too_big == 1 and ring.read() == []


def test_a_slot_being_rewritten_is_lost_not_torn(ring):
    for i in range(8):
        ring.write(b'old', i)
    # The writer is lapping slot 0 (message 8) and has not counted it yet: the slot's sequence
    # is no longer message 0's, so the reader skips it, counted, and returns the others whole.
    from dz_plant import record_ring
    ring._words[record_ring._HEADER // 8] = 0                        # mid-write: no sequence
    got = ring.read()
    assert [s for s, _, _ in got] == list(range(2, 9))
    assert all(d == b'old' for _, _, d in got)
    assert ring.lost == 1


def test_attach_refuses_what_is_not_a_ring():
    with pytest.raises(RingError, match='no record ring'):
        RecordRing.attach('dz-no-such-ring-here')
    from multiprocessing import shared_memory
    other = shared_memory.SharedMemory(create=True, size=128)
    try:
        with pytest.raises(RingError, match='not a record ring'):
            RecordRing.attach(other.name)
    finally:
        other.close()
        other.unlink()
    with pytest.raises(RingError, match='capacity'):
        RecordRing.create(capacity=0)


def test_another_process_writes_and_this_one_reads_every_message(ring):
    big = RecordRing.create(capacity=4096, slot_bytes=64)
    try:
        code = textwrap.dedent(f'''
            from dz_plant.record_ring import RecordRing
            w = RecordRing.attach({big.name!r})
            for i in range(3000):
                w.write(i.to_bytes(8, 'little') * 4, i * 500_000)
            w.close()
        ''')
        subprocess.run([sys.executable, '-c', code], check=True, timeout=60)
        got = big.read()
        assert len(got) == 3000 and big.lost == 0
        assert all(int.from_bytes(d[:8], 'little') == i and t == i * 500_000
                   for i, (_, t, d) in enumerate(got))
    finally:
        big.close()
    # The owner removed the block: nobody can attach it any more.
    with pytest.raises(RingError):
        RecordRing.attach(big.name)


def test_a_count_read_smaller_never_moves_the_reader_back(ring):
    # A count can only grow; a smaller one read (a torn word, as struct's byte-wise '<Q' gave
    # ring version 1) must not send the reader back over what it already handed over.
    from dz_plant import record_ring
    for i in range(5):
        ring.write(b'm', i)
    assert len(ring.read()) == 5
    ring._words[record_ring._COUNT_WORD] = 1
    assert ring.read() == []
    ring._words[record_ring._COUNT_WORD] = 5
    assert ring.read() == []                          # nothing again
    ring.write(b'n', 5)
    assert ring.read() == [(6, 5, b'n')]


def test_a_reader_beside_a_writer_at_full_speed_gets_each_message_at_most_once(ring):
    # Both at once, on two CPUs: every message read is whole and in order, none twice, and
    # read + lost = written. Ring version 1 (struct's byte-wise count) handed ~8,000 messages
    # over twice in 2 of 3 such runs.
    total = 300_000
    big = RecordRing.create(capacity=8192, slot_bytes=16)
    try:
        code = textwrap.dedent(f'''
            from dz_plant.record_ring import RecordRing
            w = RecordRing.attach({big.name!r})
            for i in range({total}):
                w.write(i.to_bytes(8, 'little'), i)
            w.close()
        ''')
        writer = subprocess.Popen([sys.executable, '-c', code])
        seqs: list[int] = []
        whole = True
        while True:
            finished = writer.poll() is not None
            for seq, t, data in big.read():
                seqs.append(seq)
                whole = whole and int.from_bytes(data, 'little') == seq - 1 == t
            if finished:
                break
        assert writer.returncode == 0 and big.written == total
        assert whole and all(b > a for a, b in zip(seqs, seqs[1:]))
        assert len(seqs) + big.lost == total
    finally:
        big.close()
