"""The ``realtime`` object of a run's summary, and the verdict whether the run held.

Built from the final diagnostics of the plant and of the controller (their key-value strings)
and the CPU time of each process, without ROS, so that it can be tested on its own.

A realtime run **held** when the drive did not fault, torque never went off after the start,
and the on-time ratio (ticks with a fresh answer to the previous state / ticks) is at least
``min_on_time_ratio`` (default 0.95: the level at which diagnostics go to WARN). A run that did
not hold is reported first in the summary and ends with its own exit code
(:data:`dz_plant.errors.EXIT_NOT_HELD`, or :data:`~dz_plant.errors.EXIT_FAULT` on a fault).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ['MIN_ON_TIME_RATIO', 'REALTIME_KEYS', 'SATURATED_CPU_PERCENT', 'format_realtime',
           'loop_cpu_percent', 'realtime_summary']

#: Default ``run.min_on_time_ratio``: the diagnostics' WARN threshold.
MIN_ON_TIME_RATIO = 0.95

#: Plant + controller CPU (% of one CPU) at which their shared CPU counts as saturated. They
#: held at 65-68% together (session 7's host: 0.9996-0.9999 on time); on a host about four
#: times slower (a bare rclpy round trip p50 292 against 77 us) they took 95-98% and held
#: 0.57-0.94 (session 8). Above 90% the kernel's RT throttling (950 ms of FIFO per second)
#: and the DDS threads leave no room: a run that did not hold there says so, as its cause.
SATURATED_CPU_PERCENT = 90.0

#: Keys of the ``realtime`` object, in order (besides ``held``, ``failures``, ``reasons``).
REALTIME_KEYS = ('on_time_ratio', 'latency_p50_us', 'latency_p99_us', 'jitter_p50_us',
                 'jitter_p99_us', 'jitter_max_us',
                 'rate_hz', 'ticks', 'missed', 'stale', 'rejected', 'foreign_commands',
                 'skipped_states', 'foreign_states', 'torque_off_events', 'late_ticks',
                 'overruns', 'cpu_percent', 'cpu_saturated', 'placement', 'transport')

_PLANT_KEYS = {'on_time_ratio': 'on_time_ratio', 'latency_p50_us': 'latency_p50_us',
               'latency_p99_us': 'latency_p99_us', 'jitter_p50_us': 'jitter_p50_us',
               'jitter_p99_us': 'jitter_p99_us', 'jitter_max_us': 'jitter_max_us',
               'rate_hz': 'rate_hz', 'ticks': 'ticks', 'missed': 'missed_commands',
               'stale': 'stale_commands', 'rejected': 'rejected_commands',
               'foreign_commands': 'foreign_commands',
               'torque_off_events': 'torque_off_events', 'late_ticks': 'late_ticks',
               'overruns': 'overruns'}


def _number(text: str | None) -> float | int | None:
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError:
        try:
            value = float(text)
        except ValueError:
            return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def realtime_summary(plant: Mapping[str, str], controller: Mapping[str, str],
                     cpu_percent: Mapping[str, float | None],
                     min_on_time_ratio: float = MIN_ON_TIME_RATIO) -> dict[str, Any]:
    """The summary's ``realtime`` object.

    Args:
        plant: The plant's final diagnostics (key -> value strings); empty when none arrived.
        controller: The controller's final diagnostics (empty when none arrived).
        cpu_percent: CPU time / wall time of each process over the run (%), by name.
        min_on_time_ratio: The on-time ratio a run must reach to hold.

    Returns:
        The :data:`REALTIME_KEYS` (a figure that could not be measured is ``None`` and its
        reason is under ``reasons``), ``held`` (bool) and ``failures`` (sentences, empty when
        the run held). Counters are never negative.
    """
    out: dict[str, Any] = {}
    reasons: dict[str, str] = {}
    for key, diag_key in _PLANT_KEYS.items():
        out[key] = _number(plant.get(diag_key))
        if out[key] is None:
            reasons[key] = ('the plant sent no final diagnostics' if not plant
                            else f'the plant reported no {diag_key}')
    for key in ('skipped_states', 'foreign_states'):
        out[key] = _number(controller.get(key))
        if out[key] is None:
            reasons[key] = ('the controller sent no final diagnostics' if not controller
                            else f'the controller reported no {key}')
    out['cpu_percent'] = {k: (None if v is None else round(float(v), 1))
                          for k, v in cpu_percent.items()}
    out['placement'] = {'plant': plant.get('placement'),
                        'controller': controller.get('placement')}
    # How states and commands went between plant and controller: 'link' (dz-run's pipes,
    # dz_plant/loop_link.py) or 'dds'.
    out['transport'] = plant.get('transport')
    if out['transport'] is None:
        reasons['transport'] = ('the plant sent no final diagnostics' if not plant
                                else 'the plant reported no transport')
    out['cpu_saturated'] = _saturated(out['cpu_percent'], out['placement'])
    if out['cpu_saturated'] is None:
        reasons['cpu_saturated'] = ('plant and controller do not share one CPU (placement '
                                    'refused or cpu = -2), or a CPU time is missing')
    for key in ('missed', 'stale', 'rejected', 'foreign_commands', 'skipped_states',
                'foreign_states', 'torque_off_events', 'late_ticks', 'overruns'):
        if out[key] is not None and out[key] < 0:
            raise ValueError(f'{key} is negative ({out[key]}): a counter bug')
    failures = []
    if plant.get('fault'):
        failures.append(f'drive fault: {plant["fault"]}')
    on_time = out['on_time_ratio']
    if on_time is None:
        failures.append('no on-time ratio: ' + reasons['on_time_ratio'])
    elif on_time < min_on_time_ratio:
        failures.append(f'on-time ratio {on_time:.4f} < {min_on_time_ratio} '
                        f'({out["missed"]} of {out["ticks"]} ticks without a fresh answer)')
    if out['torque_off_events']:
        failures.append(f'torque went off {out["torque_off_events"]} time(s) '
                        '(no fresh command for command_timeout_s)')
    out['held'] = not failures
    out['failures'] = failures
    if reasons:
        out['reasons'] = reasons
    return out


def loop_cpu_percent(cpu: Mapping[str, float | None]) -> float | None:
    """Plant + controller CPU (% of one CPU) from each process's share; ``None`` when either
    is missing."""
    plant, controller = cpu.get('plant'), cpu.get('controller')
    return None if plant is None or controller is None else float(plant) + float(controller)


def _saturated(cpu: Mapping[str, float | None],
               placement: Mapping[str, str | None]) -> bool | None:
    """Whether plant and controller, pinned to one CPU, took :data:`SATURATED_CPU_PERCENT` of
    it or more; ``None`` when they were not placed together or a CPU time is missing."""
    used = loop_cpu_percent(cpu)
    if used is None or placement.get('plant') != 'ok' or placement.get('controller') != 'ok':
        return None
    return used >= SATURATED_CPU_PERCENT


def format_realtime(rt: Mapping[str, Any]) -> list[str]:
    """The first lines of a realtime run's summary: whether it held, and the figures."""
    def f(key: str, fmt: str) -> str:
        value = rt.get(key)
        return 'n/a' if value is None else format(value, fmt)

    head = ('REALTIME HELD' if rt.get('held') else
            'REALTIME NOT HELD: ' + '; '.join(rt.get('failures', [])))
    cpu = ', '.join(f'{k} {"n/a" if v is None else f"{v:.0f}%"}'
                    for k, v in rt.get('cpu_percent', {}).items())
    return [head,
            (f'  on-time {f("on_time_ratio", ".4f")}, latency p50/p99 '
            f'{f("latency_p50_us", ".0f")}/{f("latency_p99_us", ".0f")} us, jitter p99 '
            f'{f("jitter_p99_us", ".0f")} us, rate {f("rate_hz", ".1f")} Hz'),
            (f'  missed {f("missed", "d")}, stale {f("stale", "d")}, skipped states '
            f'{f("skipped_states", "d")}, torque-off events {f("torque_off_events", "d")}; '
            f'CPU {cpu}')] + (
            [f'  FOREIGN: {f("foreign_commands", "d")} command(s) from another commander '
             f'(not applied), {f("foreign_states", "d")} state(s) from another plant (not '
             'answered): another node on this ROS domain']
            if rt.get('foreign_commands') or rt.get('foreign_states') else []) + (
            [f'  CAUSE: plant + controller used {loop_cpu_percent(rt["cpu_percent"]):.0f}% of '
             f'the one CPU they share: this host does not give the loop enough CPU at '
             f'{f("rate_hz", ".0f")} Hz '
             "(dz-bench's platform_baseline_round_trip shows what it gives a bare round trip; "
             'see docs/RELIABILITY.md)']
            if rt.get('cpu_saturated') and not rt.get('held') else [])
