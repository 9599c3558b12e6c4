"""A realtime run's hot topics reach dz-run's recorder and summary through shared-memory rings
(dz_plant/record_ring.py, dz_control/ros/ring_feed.py), not through DDS: the bag holds what
the plant and the controller published, every message once, with gapless sequences; dz-run
subscribes none of the three topics; ``run.record_rings: false`` records through DDS as
before, into a bag of the same shape. None of this needs the loop to hold, so the test runs on
any host (an unplaced loop: no realtime placement, which a test host may refuse)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from dz_control.bag import BagReader, header_stamp_ns
from dz_control.ros.compose import run_scenario
from dz_control.ros.ring_feed import RING_TOPICS, RingFeed
from dz_plant.errors import ParameterError
from dz_plant.record_ring import RecordRing, rings_supported

from .conftest import unplaced_realtime


def _sections(rings: bool, duration_s: float = 2.0) -> dict:
    return unplaced_realtime(duration_s, record_rings=rings)


def _recorded(bag) -> dict[str, list]:
    reader = BagReader(bag)
    return {t: list(reader.messages([t])) for t in
            ('/joint_states', '/drive/command', '/controller/analysis')}


@pytest.mark.realtime
@pytest.mark.parametrize('rings', [True, False], ids=['rings', 'dds'])
def test_realtime_bag_holds_every_published_message_once(tmp_path, rings):
    if rings and not rings_supported():
        pytest.skip('record rings need a CPU that keeps stores in order (x86-64)')
    out = tmp_path / 'run'
    result = run_scenario('pmsm', _sections(rings), out_dir=out, record=True)
    s, rt = result.summary, result.summary['realtime']
    got = _recorded(out)
    states = [header_stamp_ns(m.data) for m in got['/joint_states']]
    commands = [header_stamp_ns(m.data) for m in got['/drive/command']]
    analysis = [header_stamp_ns(m.data) for m in got['/controller/analysis']]
    # From sample 0 (the reset) on, each state once, on the 2 kHz grid (the periods a stall
    # stepped over are not published, so a gap is a whole number of periods).
    assert states[0] == 0 and np.all(np.diff(states) > 0)
    assert np.all(np.diff(states) % 500_000 == 0)
    assert len(states) <= s['steps'] + 1
    # Every command answers a recorded state, once; each has its analysis message, and the
    # summary's metrics came from that same stream. (That commands and skipped states add up
    # to the steps is the loop's health, judged where the host can run it:
    # test_realtime_loop.py; this run is unplaced and may hardly hold.)
    assert set(commands) <= set(states) and np.all(np.diff(commands) > 0)
    assert len(analysis) == len(commands) and rt['ticks'] == s['steps']
    assert s['samples'] <= len(analysis) <= s['samples'] + 1
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    # Nothing lost between the publishers and the bag (the stamp gaps of the commands are the
    # states the newest-only controller skipped, counted in the summary).
    assert yaml.safe_load(custom['dz_servo.recorder'])['sequence_gaps'] == 0
    if rings:
        # Sequence numbers are the rings': consecutive from the reset on, no gap.
        for topic in ('/joint_states', '/drive/command', '/controller/analysis'):
            seqs = np.array([m.sequence for m in got[topic]])
            assert np.all(np.diff(seqs) == 1), topic
    # The log time is when the message was published (rings) or received (DDS): a command's
    # comes after the state it answers, by less than a second here.
    first_cmd = got['/drive/command'][0]
    state_time = {header_stamp_ns(m.data): m.log_time for m in got['/joint_states']}
    answered = header_stamp_ns(first_cmd.data)
    assert 0 < first_cmd.log_time - state_time[answered] < 1e9
    # dz-run subscribed the hot topics only without rings.
    subscribed = yaml.safe_load(custom['dz_servo.recorder_parameters'])['topics']
    assert (set(RING_TOPICS) & set(subscribed)) == (set() if rings else set(RING_TOPICS))


def test_feed_hands_each_ring_to_its_consumers_in_order_and_removes_the_rings():
    feed = RingFeed()
    names = feed.parameters()
    assert set(names['plant']) == {'record_ring'}
    assert set(names['controller']) == {'record_ring_command', 'record_ring_analysis'}
    got: list = []
    feed.feed('drive/command', lambda seq, t, data: got.append((seq, t, data)))
    writer = RecordRing.attach(names['controller']['record_ring_command'])
    for i in range(3):
        writer.write(bytes([i]), 10 + i)
    writer.close()
    assert feed.poll() == 3 and got == [(1, 10, b'\x00'), (2, 11, b'\x01'), (3, 12, b'\x02')]
    assert feed.poll() == 0 and feed.lost() == dict.fromkeys(RING_TOPICS, 0)
    feed.close()
    with pytest.raises(Exception):
        RecordRing.attach(names['controller']['record_ring_command'])


def test_a_node_given_a_ring_that_does_not_exist_names_the_parameter(context):
    from dz_plant.ros.plant_node import PlantNode
    with pytest.raises(ParameterError, match='record_ring: no record ring'):
        PlantNode(parameter_overrides={'model': 'pmsm', 'clock_mode': 'realtime',
                                       'record_ring': 'dz-no-such-ring'}, context=context)


def test_record_rings_must_be_a_boolean(tmp_path):
    sections = _sections(True)
    sections['run']['record_rings'] = 'yes'
    with pytest.raises(ParameterError, match='run.record_rings must be true or false'):
        run_scenario('pmsm', sections, out_dir=tmp_path / 'run', record=True)
