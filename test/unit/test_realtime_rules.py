"""The realtime rules without ROS: fresh commands, the watchdog, the health window, the
summary's ``realtime`` object and its verdict, and the host placement calls."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dz_control.realtime import REALTIME_KEYS, format_realtime, realtime_summary
from dz_plant.drive import CommandGate, Histogram, SendTimes, Watchdog, Window
from dz_plant.errors import EXIT_FAULT, EXIT_NOT_HELD, DriveFault, RealtimeNotHeld, exit_code
from dz_plant.ros.dds_profile import PROFILE_ENV, PROFILE_PATH, use_profile
from dz_plant.rt import (LOOP_SWITCH_INTERVAL_S, KeepAwake, apply_placement, prompt_gil_handoff,
                         release_gil_handoff)


def test_fresh_command_rule_counts_old_answers_stale():
    gate = CommandGate('motor', 500_000)
    # Current step 10, max age 2: answers to states 9 and 10 are fresh, 8 is too old.
    assert not gate.realtime_accepts(8, 10, max_age=2)
    assert gate.stale == 1
    assert gate.realtime_accepts(9, 10, max_age=2)
    assert gate.realtime_accepts(10, 10, max_age=2)
    assert not gate.realtime_accepts(10, 10, max_age=2)   # repeated
    assert not gate.realtime_accepts(11, 10, max_age=2)   # answers a state not published
    assert gate.stale == 3
    assert gate.fresh(10, 2) and gate.fresh(11, 2) and not gate.fresh(12, 2)
    strict = CommandGate('motor', 500_000)
    assert not strict.realtime_accepts(9, 10, max_age=1)  # only the answer to the previous state
    assert not strict.fresh(10, 1)


def test_watchdog_starts_off_and_counts_only_real_torque_off_events():
    dog = Watchdog(0.05)
    assert dog.torque_off and dog.events == 0
    dog.check(0)
    assert dog.torque_off and dog.events == 0  # never on yet: not an event
    dog.feed(1_000_000)
    assert dog.check(2_000_000) and not dog.torque_off
    assert dog.check(60_000_000) and dog.torque_off and dog.events == 1
    dog.feed(61_000_000)
    assert dog.check(61_500_000) and not dog.torque_off
    dog.reset()
    assert dog.torque_off and dog.events == 0


def test_window_reports_on_time_and_latency_p99_then_clears():
    w = Window()
    assert w.roll() == (None, None)
    for k in range(100):
        w.tick(missed=k < 10)
        w.latency.add(100_000 if k < 98 else 900_000)
    on_time, p99 = w.roll()
    assert on_time == pytest.approx(0.90)
    # The 99th of 100 latencies is one of the two at 900 us (bin centre, 1 us bins).
    assert p99 == pytest.approx(900.5)
    assert w.roll() == (None, None)
    for k in range(100):   # the p99 over 1% in the tail: 99 at 100 us
        w.tick(missed=False)
        w.latency.add(100_000 if k < 99 else 900_000)
    assert w.roll() == (1.0, pytest.approx(100.5))


def _plant(**over: str) -> dict[str, str]:
    d = {'on_time_ratio': '0.9991', 'latency_p50_us': '60.5', 'latency_p99_us': '180.5',
         'jitter_p99_us': '40.5', 'rate_hz': '2000.01', 'ticks': '20000',
         'missed_commands': '18', 'stale_commands': '2', 'rejected_commands': '0',
         'torque_off_events': '0', 'late_ticks': '0', 'overruns': '0', 'placement': 'ok'}
    d.update(over)
    return d


def test_histogram_percentiles_agree_with_numpy_to_their_bin_width():
    rng = np.random.default_rng(3)
    # Exponential tick lateness, mean 30 us, with a tail past the fine bins and the cap.
    ns = np.concatenate([rng.exponential(30_000, 20_000), [2.5e6, 7.3e6, 4e8]]).astype(int)
    h = Histogram()
    for v in ns:
        h.add(int(v))
    p50, p99, peak = h.summary_us()
    want50, want99 = np.percentile(ns, [50, 99]) / 1e3
    assert abs(p50 - want50) <= 1.0 and abs(p99 - want99) <= 1.0   # 1 us bins below 2 ms
    assert peak == 4e5 and h.n == len(ns)
    assert not h.capped(p99)
    # Above 2 ms the bins are 50 us wide; beyond the cap a duration lands in the last bin.
    assert Histogram.bin_of(2_049_999) == Histogram.bin_of(2_000_000) == Histogram.FINE_US
    assert Histogram.centre_us(Histogram.bin_of(7_300_000)) == pytest.approx(7_325.0)
    assert Histogram.bin_of(10**12) == Histogram.BINS - 1 and Histogram.bin_of(-5) == 0
    slow = Histogram()
    for _ in range(10):
        slow.add(10**9)
    assert slow.capped(slow.summary_us()[1])


def test_send_times_keep_the_last_ring_of_states_and_forget_overwritten_ones():
    times = SendTimes()
    for step in range(10_000):
        times.put(step, 1_000 * step)
    assert times.get(9_999) == 9_999_000 and times.get(10_000 - SendTimes.SIZE) == (
        (10_000 - SendTimes.SIZE) * 1_000)
    assert times.get(10_000 - SendTimes.SIZE - 1) is None   # overwritten by a newer state
    assert times.get(10_000) is None                          # never sent
    times.clear()
    assert times.get(9_999) is None


def test_realtime_summary_held_with_every_key_and_strict_json():
    rt = realtime_summary(_plant(), {'skipped_states': '3', 'placement': 'ok'},
                          {'plant': 31.2, 'controller': 24.9, 'run': None})
    assert rt['held'] and rt['failures'] == []
    assert set(REALTIME_KEYS) <= set(rt)
    assert rt['missed'] == 18 and rt['skipped_states'] == 3 and rt['cpu_percent']['run'] is None
    json.dumps(rt, allow_nan=False)
    assert format_realtime(rt)[0] == 'REALTIME HELD'


def test_realtime_summary_not_held_is_said_first_with_the_reason():
    rt = realtime_summary(_plant(on_time_ratio='0.8', missed_commands='4000',
                                 torque_off_events='2'), {'skipped_states': '0'}, {})
    assert not rt['held']
    assert any('on-time ratio 0.8000' in f for f in rt['failures'])
    assert any('torque went off 2' in f for f in rt['failures'])
    assert format_realtime(rt)[0].startswith('REALTIME NOT HELD: on-time ratio')
    faulted = realtime_summary(_plant(fault='following error |e| = 1 > 0.05'), {}, {})
    assert not faulted['held'] and faulted['failures'][0].startswith('drive fault')


def test_a_saturated_shared_cpu_is_named_as_the_cause_only_when_it_was_shared_and_failed():
    placed = {'placement': 'ok'}
    slow = realtime_summary(_plant(on_time_ratio='0.93', missed_commands='1400'),
                            dict(placed, skipped_states='0'),
                            {'plant': 48.2, 'controller': 50.4, 'run': 48.5})
    assert slow['cpu_saturated'] is True and not slow['held']
    lines = format_realtime(slow)
    assert lines[0].startswith('REALTIME NOT HELD') and any(
        line.startswith('  CAUSE: plant + controller used 99% of the one CPU') for line in lines)
    # 65% together held on a faster host: not saturated, no cause line.
    fine = realtime_summary(_plant(on_time_ratio='0.93'), dict(placed, skipped_states='0'),
                            {'plant': 33.0, 'controller': 32.0})
    assert fine['cpu_saturated'] is False and not any('CAUSE' in x for x in format_realtime(fine))
    # Held at 95%: the figures speak, no cause is invented.
    held = realtime_summary(_plant(), dict(placed, skipped_states='0'),
                            {'plant': 50.0, 'controller': 45.0})
    assert held['held'] and held['cpu_saturated'] and not any(
        'CAUSE' in x for x in format_realtime(held))
    # Not on one CPU (placement refused): unknown, with the reason; strict JSON throughout.
    apart = realtime_summary(_plant(placement='SCHED_FIFO not permitted'),
                             dict(placed, skipped_states='0'), {'plant': 60.0, 'controller': 60.0})
    assert apart['cpu_saturated'] is None and 'cpu_saturated' in apart['reasons']
    json.dumps([slow, fine, held, apart], allow_nan=False)


def test_missing_diagnostics_give_null_with_a_reason_never_nan_or_negative():
    rt = realtime_summary({}, {}, {'plant': None})
    assert rt['on_time_ratio'] is None and rt['skipped_states'] is None
    assert 'no final diagnostics' in rt['reasons']['on_time_ratio']
    assert not rt['held']
    json.dumps(rt, allow_nan=False)
    nan = realtime_summary(_plant(latency_p99_us='nan'), {'skipped_states': '0'}, {})
    assert nan['latency_p99_us'] is None and 'latency_p99_us' in nan['reasons']
    with pytest.raises(ValueError, match='negative'):
        realtime_summary(_plant(missed_commands='-2'), {'skipped_states': '0'}, {})


def test_fault_and_not_held_have_their_own_documented_exit_codes():
    assert exit_code(DriveFault('x')) == EXIT_FAULT == 4
    assert exit_code(RealtimeNotHeld('x')) == EXIT_NOT_HELD == 5


def test_gil_handoff_nests_and_the_last_release_restores_the_interval():
    before = sys.getswitchinterval()
    assert before != LOOP_SWITCH_INTERVAL_S   # the interpreter's default, 5 ms
    try:
        prompt_gil_handoff()
        prompt_gil_handoff()                  # a second loop thread in the same process
        assert sys.getswitchinterval() == pytest.approx(LOOP_SWITCH_INTERVAL_S)
        release_gil_handoff()                 # the first to stop must not undo the other's
        assert sys.getswitchinterval() == pytest.approx(LOOP_SWITCH_INTERVAL_S)
        release_gil_handoff()
        assert sys.getswitchinterval() == pytest.approx(before)
        release_gil_handoff()                 # unmatched: nothing to undo
        assert sys.getswitchinterval() == pytest.approx(before)
    finally:
        sys.setswitchinterval(before)


def test_placement_off_is_a_no_op():
    assert apply_placement([0], 0, 0, -2) == []


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='Linux scheduling')
def test_placement_pins_every_thread_and_orders_priorities_or_says_why_not():
    """In a child process: the loop thread gets its priority, the other threads the DDS
    priority, except the background class (the named executor thread and a thread called like
    Fast DDS's event thread), which keeps normal scheduling; all on one CPU. Or, where the host
    refuses, a sentence saying so."""
    code = textwrap.dedent('''
        import ctypes, json, os, threading
        from dz_plant.rt import apply_placement, last_cpu
        ids = {}
        def named(key, comm):
            ids[key] = threading.get_native_id()
            if comm:  # prctl(PR_SET_NAME): the kernel name the placement reads
                ctypes.CDLL(None).prctl(15, comm.encode(), 0, 0, 0)
            threading.Event().wait(5)
        for key, comm in (('dds', ''), ('executor', ''), ('event', 'dds.ev.0')):
            threading.Thread(target=named, args=(key, comm), daemon=True).start()
        while len(ids) < 3:
            pass
        loop = threading.get_native_id()
        notes = apply_placement([loop], 80, 84, -1, background_tids=[ids['executor']])
        out = {'notes': notes, 'cpu': last_cpu(), 'threads': {}, 'ids': ids, 'loop': loop}
        for tid in os.listdir('/proc/self/task'):
            tid = int(tid)
            out['threads'][tid] = [os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority,
                                   sorted(os.sched_getaffinity(tid))]
        print(json.dumps(out))
    ''')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env=dict(os.environ))
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    if out['notes']:
        assert all(isinstance(n, str) and n for n in out['notes'])
        return
    threads = {int(k): v for k, v in out['threads'].items()}
    background = {out['ids']['executor'], out['ids']['event']}
    for tid, (policy, prio, cpus) in threads.items():
        assert cpus == [out['cpu']]
        if tid in background:
            assert (policy, prio) == (os.SCHED_OTHER, 0)
        else:
            assert policy == os.SCHED_FIFO
            assert prio == (80 if tid == out['loop'] else 84)
    assert threads[out['ids']['dds']][:2] == [os.SCHED_FIFO, 84]


def test_keep_awake_holds_or_says_why():
    k = KeepAwake()
    try:
        assert k.held != bool(k.refused)
        if k.refused:
            assert '/dev/cpu_dma_latency' in k.refused
    finally:
        k.close()
    assert not k.held


def test_keep_awake_says_when_the_host_has_no_cpuidle_driver_to_obey_it(tmp_path, monkeypatch):
    for driver, expected in (('none\n', True), ('haltpoll\n', False)):
        path = tmp_path / f'driver-{expected}'
        path.write_text(driver)
        monkeypatch.setattr(KeepAwake, 'DRIVER', str(path))
        k = KeepAwake()
        k.close()
        assert bool(k.ineffective) is expected, driver
        if expected:
            assert 'HLT' in k.ineffective


def test_foreign_traffic_is_said_in_the_first_lines_only_when_there_is_some():
    from dz_control.realtime import format_realtime
    quiet = {'held': True, 'foreign_commands': 0, 'foreign_states': 0}
    assert not any('FOREIGN' in line for line in format_realtime(quiet))
    busy = {'held': True, 'foreign_commands': 12, 'foreign_states': 0}
    line = next(line for line in format_realtime(busy) if 'FOREIGN' in line)
    assert '12 command(s)' in line and 'ROS domain' in line


def test_fast_dds_profile_is_named_unless_the_user_named_one_and_fast_dds_reads_it(tmp_path):
    import xml.etree.ElementTree as ET
    env: dict[str, str] = {}
    assert use_profile(env) == str(PROFILE_PATH) == env[PROFILE_ENV]
    theirs = {PROFILE_ENV: '/their/profile.xml'}
    assert use_profile(theirs) == '/their/profile.xml'
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    hb = ET.parse(PROFILE_PATH).getroot().find('.//f:data_writer/f:times/f:heartbeatPeriod', ns)
    assert int(hb.find('f:sec', ns).text) == 0 and int(hb.find('f:nanosec', ns).text) == 10_000_000
    # Fast DDS itself parses it: a profile it cannot read is an XMLPARSER error in its log.
    code = ('import rclpy; from rclpy.node import Node; from std_msgs.msg import String\n'
            'rclpy.init(); n = Node("profile_probe"); n.create_publisher(String, "t", 10)\n'
            'n.destroy_node(); rclpy.shutdown()')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, PROFILE_ENV: str(PROFILE_PATH)})
    assert out.returncode == 0, out.stderr
    assert 'XMLPARSER' not in out.stdout + out.stderr
    broken = tmp_path / 'broken.xml'
    broken.write_text('<dds><profiles><data_writer')
    bad = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, PROFILE_ENV: str(broken)})
    assert 'XMLPARSER' in bad.stdout + bad.stderr  # the check above can fail


def test_an_unanswered_reset_names_a_saturated_cpu_only_when_it_was():
    from dz_control.ros.processes import _saturation_note
    before = {'plant': 10.0, 'controller': 20.0, 'run': 1.0}
    full = _saturation_note(before, {'plant': 10.47, 'controller': 20.5, 'run': 1.2}, 1.0)
    assert 'plant + controller used 97% of a CPU' in full and 'RELIABILITY' in full
    assert _saturation_note(before, {'plant': 10.3, 'controller': 20.3}, 1.0) == ''
    # A process that ended meanwhile (None) or no time passed: nothing is claimed.
    assert _saturation_note(before, {'plant': None, 'controller': 21.0}, 1.0) == ''
    assert _saturation_note(before, {'plant': 11.0, 'controller': 21.0}, 0.0) == ''
