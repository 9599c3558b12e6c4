"""The live view's shared block (dz_control/ros/live/shared.py): what the run's taps mirror is
what the view's process reads, each sample once, the newest at the end, and the run's mode."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from dz_control.ros.live import shared
from dz_control.ros.live.shared import SharedTaps, SharedView
from dz_plant.ros.cdr import JointStateLayout


class _Plant:
    """What the taps use of a lockstep ``PlantNode``: it calls ``state_tap`` as it publishes."""
    joint_names = ['motor']
    state_tap = None
    last = None

    def publish(self, stamp_ns: int, position: float) -> None:
        self.last = (stamp_ns, [position], [0.5], [0.0])
        if self.state_tap is not None:
            self.state_tap(*self.last)

    def published_state(self):
        return self.last


class _Controller:
    """What the taps use of a ``ControllerNode``."""
    command_tap = analysis_tap = None
    last_command = last_analysis = None

    def send(self, command: bytes) -> None:
        self.last_command = command
        if self.command_tap is not None:
            self.command_tap(command)


@pytest.fixture
def block():
    """A run's taps and a view of their shared block, both closed after the test."""
    taps = SharedTaps()
    view = SharedView(taps.name)
    yield taps, view
    view.close()
    taps.close()


def test_taps_are_armed_on_request_copy_one_message_and_flush_the_newest(block):
    """In-process nodes carry no tap until the view asks (its take) and the loop's
    housekeeping re-arms (rearm); the one-shot tap copies the next message into the block and
    takes itself off; the end of the run mirrors the nodes' newest of each stream."""
    taps, view = block
    assert view.mode is None
    plant, controller = _Plant(), _Controller()
    taps.attach(plant, controller)
    assert view.mode == 'tap'
    layout = JointStateLayout(['motor'], 1, 1, 1)
    cmd = JointStateLayout(['motor'], 0, 0, 1)

    def publish(k: int) -> None:
        plant.publish(k * 500_000, 0.001 * k)
        controller.send(cmd.encode(k * 500_000, effort=(0.01 * k,)))

    taps.rearm()   # nobody asked yet: nothing is armed, nothing copied
    assert (plant.state_tap, controller.command_tap, controller.analysis_tap) == (None,) * 3
    for k in range(1000):
        publish(k)
    assert taps._seq == [0, 0, 0]
    assert view.slots['joint_states'].take() is None   # asks for the next one
    assert plant.state_tap is None                      # armed only by the loop's turn
    taps.rearm()
    assert plant.state_tap is not None and controller.command_tap is None
    for k in range(1000, 2000):
        publish(k)
    assert plant.state_tap is None   # one shot
    assert taps._seq[0] == 2         # one copy: the first state after the arming
    assert view.slots['joint_states'].take() == layout.encode(
        1000 * 500_000, [0.001 * 1000], [0.5], [0.0])
    assert view.slots['drive/command'].take() is None   # asks now
    taps.rearm()
    publish(2000)
    assert taps._seq[:2] == [4, 2]
    assert view.slots['joint_states'].take() == layout.encode(
        2000 * 500_000, [0.001 * 2000], [0.5], [0.0])
    publish(2001)
    taps.flush()   # the end of the run: the newest of each stream, asked for or not
    assert view.slots['joint_states'].take() == layout.encode(
        2001 * 500_000, [0.001 * 2001], [0.5], [0.0])
    assert view.slots['drive/command'].take() == cmd.encode(2001 * 500_000,
                                                            effort=(0.01 * 2001,))
    assert view.slots['controller/analysis'].take() is None   # nothing published


def test_paused_taps_are_not_rearmed_and_come_back_as_they_were(block):
    taps, view = block
    plant, controller = _Plant(), _Controller()
    taps.attach(plant, controller)
    assert taps.plant is plant
    for slot in view.slots.values():
        slot.take()   # the view wants every stream
    taps.rearm()
    armed = (plant.state_tap, controller.command_tap, controller.analysis_tap)
    assert None not in armed
    taps.pause(True)
    assert (plant.state_tap, controller.command_tap, controller.analysis_tap) == (None,) * 3
    taps.rearm()       # paused: the loop's turn arms nothing
    taps.pause(True)   # twice: still parked, not lost
    assert plant.state_tap is None
    taps.pause(False)
    assert (plant.state_tap, controller.command_tap, controller.analysis_tap) == armed


def test_a_torn_read_takes_nothing_and_a_dds_run_says_so(block):
    taps, view = block
    taps.attach(None, None)
    assert view.mode == 'dds'
    taps._mirror(2, b'x' * 100)
    slot = view.slots['controller/analysis']
    off = shared._offset(2)
    shared._U64.pack_into(taps._buf, off, taps._seq[2] + 1)   # a write under way
    assert slot.take() is None
    shared._U64.pack_into(taps._buf, off, taps._seq[2])
    assert slot.take() == b'x' * 100
    taps._mirror(2, b'y' * (shared.SLOT_BYTES + 1))   # too big: not mirrored, counted
    assert taps._too_big == 1 and slot.take() is None


def test_the_block_is_read_from_another_process_and_removed_with_the_taps():
    taps = SharedTaps()
    taps.attach(_Plant(), _Controller())
    taps._mirror(1, b'hello')
    code = textwrap.dedent(f'''
        from dz_control.ros.live.shared import SharedView
        v = SharedView({taps.name!r})
        print(v.mode, v.slots['drive/command'].take())
        v.close()
    ''')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ['tap', "b'hello'"], out.stderr
    assert 'leaked' not in out.stderr   # the reader's tracker leaves the run's block alone
    name = taps.name
    taps.close()
    gone = subprocess.run([sys.executable, '-c', f'from multiprocessing import shared_memory\n'
                           f'shared_memory.SharedMemory(name={name!r})'],
                          capture_output=True, text=True, timeout=60)
    assert gone.returncode != 0 and 'FileNotFoundError' in gone.stderr


def test_a_realtime_run_feeds_the_view_from_its_recorder_not_a_reader_of_its_own():
    """Realtime: plant and controller are processes; the view reads what dz-run's recorder
    receives (its taps, called with each message's bytes), mirrored into the block in mode
    'tap', so the view adds no DDS reader to the loop's 2 kHz topics."""
    class _Recorder:
        taps: dict = {}

    recorder = _Recorder()
    recorder.taps = {}
    taps = SharedTaps()
    view = SharedView(taps.name)
    try:
        taps.attach_recorder(recorder)
        assert view.mode == 'tap'
        assert set(recorder.taps) == {'/joint_states', '/drive/command', '/controller/analysis'}
        layout = JointStateLayout(['motor'], 1, 1, 1)
        states = [layout.encode(k * 500_000, [0.001 * k], [0.5], [0.0]) for k in range(500)]
        assert view.slots['joint_states'].take() is None   # the view asks
        for data in states:   # as the recorder's hot path calls them
            recorder.taps['/joint_states'](data)
        assert view.slots['joint_states'].take() == states[0]   # the first after the ask
        assert view.slots['joint_states'].take() is None         # once
        taps.flush()
        assert view.slots['joint_states'].take() == states[-1]   # the newest, as sent
        assert taps.slots['joint_states'].take() == states[-1]   # bytes, not re-encoded
    finally:
        view.close()
        taps.close()
