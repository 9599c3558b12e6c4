"""The loop link (dz_plant/loop_link.py): a realtime plant given dz-run's pipes streams its
states over them, applies the fresh commands that come back over them, and reads no DDS
command at all (a rogue on the domain is not even delivered); dz-run's realtime composition
uses the link by default, records the same bag, and says which transport ran.

None of this needs the loop to hold: the plant runs unplaced (no realtime placement, which a
test host may refuse), and the bounds are loose."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dz_control.bag import BagReader, header_stamp_ns
from dz_control.ros.compose import run_scenario
from dz_plant.errors import ParameterError
from dz_plant.loop_link import link_pipes
from dz_plant.ros.qos import REALTIME_QOS, STATE_QOS

from .conftest import spin_until, stop_with_sigint, unplaced_realtime

ROOT = Path(__file__).resolve().parents[2]
ANSWERER = Path(__file__).with_name('link_answerer.py')
UNPLACED = ('realtime_priority:=0', 'cpu:=-2', 'keep_awake:=false')


def test_a_linked_plant_obeys_the_link_and_hears_no_dds_command(context):
    plant_fds, controller_fds = link_pipes()
    args = [sys.executable, '-m', 'dz_plant.ros.plant_node', '--ros-args']
    for p in ('clock_mode:=realtime', *UNPLACED, 'loop_link:=%d,%d' % plant_fds):
        args += ['-p', p]
    proc = subprocess.Popen(args, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            pass_fds=plant_fds)
    for fd in plant_fds:
        os.close(fd)
    # The link answers 0 V (inside the dead-zone: no torque), from a process of its own
    # (link_answerer.py says why); a rogue on DDS answers every state it sees with 3 V (about
    # 60 N m if it were applied).
    controller = subprocess.Popen(
        [sys.executable, str(ANSWERER), *map(str, controller_fds), '0.0'],
        env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, pass_fds=controller_fds)
    for fd in controller_fds:
        os.close(fd)
    rogue = Node('rogue', context=context)
    pub = rogue.create_publisher(JointState, 'drive/command', STATE_QOS)
    seen: list[JointState] = []
    diag: list[dict[str, str]] = []

    def on_state(msg: JointState) -> None:
        seen.append(msg)
        cmd = JointState(name=['motor'], effort=[3.0])
        cmd.header.stamp = msg.header.stamp
        pub.publish(cmd)

    def on_diag(msg: DiagnosticArray) -> None:
        diag.extend({kv.key: kv.value for kv in st.values} for st in msg.status
                    if st.name.endswith('servo drive'))

    rogue.create_subscription(JointState, 'joint_states', on_state, REALTIME_QOS)
    rogue.create_subscription(DiagnosticArray, 'diagnostics', on_diag, 50)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(rogue)
    try:
        assert spin_until(ex, lambda: len(seen) > 2000 and len(diag) >= 2, 40.0), (
            len(seen), diag[-1:], proc.poll())
        # The plant has no drive/command subscription: the rogue's commands are not delivered.
        assert rogue.count_subscribers('/drive/command') == 0
    finally:
        code, err = stop_with_sigint(proc)
        answered, answerer_err = controller.communicate(timeout=15)
        rogue.destroy_node()
    values = diag[-1]
    assert values['transport'] == 'link'
    assert values['foreign_commands'] == '0', values
    # Stale ones are the link's own late answers, not the rogue's 2,000 and more.
    assert int(values['stale_commands']) < 0.05 * int(values['ticks']), values
    # Fresh link commands fed the watchdog (torque on) and answered ticks on time. How many of
    # the ticks is the loop's health, judged where the host can hold it (test_realtime_loop.py,
    # dz-bench); here, unplaced beside this test's executor, that some hundreds were taken.
    assert values['watchdog'] == 'ok', values
    ticks, missed = int(values['ticks']), int(values['missed_commands'])
    assert ticks - missed > 100 and float(values['latency_p50_us']) > 0, values
    assert controller.returncode == 0, answerer_err
    assert int(answered) > 100   # it took the newest state each time it ran
    # The link's 0 V, not the rogue's 3 V: the torque sensor reads its noise only.
    assert abs(np.mean([s.effort[0] for s in seen[-500:]])) < 0.1
    assert code == 130 and 'Traceback' not in err, err


def test_a_bad_link_parameter_is_a_clear_error():
    done = subprocess.run(
        [sys.executable, '-m', 'dz_plant.ros.plant_node', '--ros-args', '-p',
         'clock_mode:=realtime', '-p', 'loop_link:=901,902'],
        env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
        timeout=60)
    assert done.returncode == 2, done.stderr
    assert 'loop_link' in done.stderr and 'not open' in done.stderr
    assert 'Traceback' not in done.stderr


def _sections(link: bool, duration_s: float = 2.0) -> dict:
    return unplaced_realtime(duration_s, loop_link=link)


@pytest.mark.realtime
@pytest.mark.parametrize('link', [True, False], ids=['link', 'dds'])
def test_dz_run_realtime_over_the_link_or_dds_records_the_same_bag(tmp_path, link):
    out = tmp_path / 'run'
    result = run_scenario('pmsm', _sections(link), out_dir=out, record=True)
    s, rt = result.summary, result.summary['realtime']
    assert rt['transport'] == ('link' if link else 'dds')
    assert rt['ticks'] == s['steps'] and rt['foreign_commands'] == 0
    reader = BagReader(out)
    states = [header_stamp_ns(m.data) for m in reader.messages(['/joint_states'])]
    commands = [header_stamp_ns(m.data) for m in reader.messages(['/drive/command'])]
    assert states[0] == 0 and np.all(np.diff(states) > 0)
    # Every command answers a recorded state, once. How many it answered is the loop's health
    # (an unplaced loop in a busy suite answered 1,186 of 3,659 here, over the link and DDS
    # alike), judged where the host can run it: test_realtime_loop.py and dz-bench.
    assert commands and set(commands) <= set(states) and np.all(np.diff(commands) > 0)


def test_run_loop_link_must_be_a_boolean():
    sections = _sections(True)
    sections['run']['loop_link'] = 'yes'
    with pytest.raises(ParameterError, match='run.loop_link must be true or false'):
        run_scenario('pmsm', sections)


def test_the_parent_keeps_no_pipe_end_after_a_run(tmp_path):
    # dz-run closes its copies of the four ends once each process started: a leak would keep
    # a pipe open (no end of file for a side whose peer died) and grow with every run.
    before = set(os.listdir('/proc/self/fd'))
    run_scenario('pmsm', _sections(True, 0.5), out_dir=tmp_path / 'run', record=False)
    time.sleep(0.2)
    after = set(os.listdir('/proc/self/fd'))
    leaked = [fd for fd in after - before
              if os.readlink(f'/proc/self/fd/{fd}').startswith('pipe:')]
    assert not leaked, leaked
