"""The loop link (dz_plant/loop_link.py): messages cross in order, whole, once; writes never
block (a full pipe drops, counted); a closed peer is seen; a bad parameter is a clear error;
across processes as dz-run uses it."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

from dz_plant.errors import ParameterError
from dz_plant.loop_link import MAX_MESSAGE_BYTES, LoopLink, link_pipes


@pytest.fixture
def pair():
    plant_fds, controller_fds = link_pipes()
    plant, controller = LoopLink(*plant_fds), LoopLink(*controller_fds)
    yield plant, controller
    plant.close()
    controller.close()


def test_messages_cross_each_way_in_order_whole_and_once(pair):
    plant, controller = pair
    assert controller.receive() == [] and not controller.wait(1_000_000)
    for i in range(5):
        assert plant.send(bytes([i]) * (i + 1))
    assert controller.wait(0)
    assert controller.receive() == [bytes([i]) * (i + 1) for i in range(5)]
    assert controller.receive() == []
    controller.send(b'answer')
    assert plant.receive() == [b'answer']


def test_a_message_split_across_reads_is_kept_until_whole(pair):
    plant, controller = pair
    os.write(plant._write_fd, b'\x05\x00\x00\x00ab')     # a frame's first part only
    assert controller.receive() == []
    os.write(plant._write_fd, b'cde\x01\x00\x00\x00z')
    assert controller.receive() == [b'abcde', b'z']


def test_a_full_pipe_drops_counted_never_blocks(pair):
    plant, _ = pair
    t0 = time.monotonic()
    sent = sum(plant.send(b'x' * 1000) for _ in range(200))   # a pipe holds 64 KiB
    assert time.monotonic() - t0 < 1.0
    assert 0 < sent < 200 and plant.dropped == 200 - sent
    assert not plant.send(b'y' * (MAX_MESSAGE_BYTES + 1)) and plant.too_big == 1


def test_a_closed_peer_is_seen_not_raised_and_its_wait_sleeps(pair):
    plant, controller = pair
    controller.close()
    assert not plant.send(b'x') and plant.closed_by_peer
    assert plant.receive() == [] and plant.closed_by_peer
    # At end of file the pipe is always readable: a wait that returned at once would spin
    # the realtime loop's CPU away. It sleeps its timeout instead.
    t0 = time.monotonic_ns()
    assert not plant.wait(20_000_000)
    assert time.monotonic_ns() - t0 >= 15_000_000


def test_the_wait_times_out_below_a_millisecond(pair):
    _, controller = pair
    waits = []
    for _ in range(21):
        t0 = time.monotonic_ns()
        assert not controller.wait(200_000)
        waits.append(time.monotonic_ns() - t0)
    # poll() would have waited a whole millisecond each time; the median is robust to the
    # host's stalls (one wait took 1.14 ms in a busy suite).
    assert sorted(waits)[10] < 900_000, waits


def test_the_parameter_names_two_open_descriptors():
    assert LoopLink.from_parameter('') is None
    for bad in ('3', 'a,b', '1,2,3'):
        with pytest.raises(ParameterError, match='READ_FD,WRITE_FD'):
            LoopLink.from_parameter(bad)
    with pytest.raises(ParameterError, match='not open'):
        LoopLink.from_parameter('987,988')


def test_another_process_answers_over_the_link():
    plant_fds, controller_fds = link_pipes()
    code = textwrap.dedent(f'''
        from dz_plant.loop_link import LoopLink
        link = LoopLink.from_parameter('{controller_fds[0]},{controller_fds[1]}')
        answered = 0
        while answered < 100:
            link.wait(1_000_000_000)
            for msg in link.receive():
                link.send(b're:' + msg)
                answered += 1
    ''')
    child = subprocess.Popen([sys.executable, '-c', code], pass_fds=controller_fds)
    for fd in controller_fds:
        os.close(fd)
    plant = LoopLink(*plant_fds)
    try:
        got = []
        for i in range(100):
            plant.send(i.to_bytes(2, 'little'))
            while len(got) <= i:
                assert plant.wait(5_000_000_000), 'no answer within 5 s'
                got.extend(plant.receive())
        assert got == [b're:' + i.to_bytes(2, 'little') for i in range(100)]
        assert child.wait(timeout=10) == 0
    finally:
        plant.close()
        if child.poll() is None:
            child.kill()
