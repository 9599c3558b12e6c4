"""Dead-zone identification core (dz_control.identification): sweep design, reduction, fit.

Issue 4 acceptance: exact recovery on noise-free data; with the paper 002 values and torque noise
0.02 N m, slopes within 1 %, breakpoints within 3 mV and the true values inside the 95 % intervals
in at least 90 of 100 seeded trials; every error case raises IdentificationError.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from dz_control.config import build_control_law
from dz_control.errors import BagReadError, IdentificationError
from dz_control.identification import (PARAMETER_NAMES, SweepRecord, design_sweep, fit_deadzone,
                                       identify, identify_config, identify_from_bag,
                                       read_sweep_bag, reduce_sweep, run_sweep_offline,
                                       write_parameter_file)
from dz_control.scenario import load_scenario
from dz_plant.config import build_plant
from dz_plant.deadzone import deadzone_output
from dz_plant.errors import ParameterError

PAPER = (36.65, 0.082, 38.54, -0.063)          # paper 002 section 4.2: m_p, b_p, m_n, b_n
OTHER = (12.0, 0.35, 20.0, -0.5)               # a clearly different band, for generality
DT = 5e-4                                      # 2 kHz, the rig's sample period (s)
# 32 LSB of the +-10 V 16-bit DAC: every level k*STEP is an exact DAC code (see config/pmsm.yaml).
STEP = 10.0 / 1024.0
NOISE = 0.02                                   # torque sensor noise std (N m), SPEC 2


def synthetic_record(dz: tuple[float, float, float, float], schedule, noise: float,
                     rng: np.random.Generator | None, dt: float = DT) -> SweepRecord:
    """A sampled sweep with the simulator's timing: state k reports DZ of command k-1."""
    n = int(math.ceil(schedule.duration_s / dt)) + 1
    t = np.arange(n) * dt
    v = schedule.voltage_at(t)
    torque = np.concatenate(([0.0], deadzone_output(v[:-1], *dz)))
    if noise > 0.0:
        torque = torque + rng.normal(0.0, noise, n)
    return SweepRecord(command_t=t, command_v=v, state_t=t.copy(), torque=torque)


def paper_schedule(**overrides):
    kw = dict(v_min=-0.3, v_max=0.3, step_v=STEP, settle_s=0.02, hold_s=0.05, repeats=2,
              zero_s=0.05)
    kw.update(overrides)
    return design_sweep(**kw)


# --------------------------------------------------------------------------------------------
# Sweep design
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize('v_min, v_max, step, repeats, n_levels', [
    (-0.3, 0.3, 0.1, 1, 7),
    (-0.25, 0.3, 0.1, 1, 6),      # -0.25 is not a multiple: levels start at -0.2
    (-1.0, 0.5, 0.25, 2, 7),
    (-0.3, 0.3, STEP, 2, 61),
])
def test_design_sweep_levels_table(v_min, v_max, step, repeats, n_levels):
    s = design_sweep(v_min, v_max, step, settle_s=0.01, hold_s=0.02, repeats=repeats)
    distinct = np.unique(s.levels)
    assert len(distinct) == n_levels
    np.testing.assert_allclose(distinct / step, np.round(distinct / step), atol=1e-9)
    assert 0.0 in distinct                         # the band always has a level
    assert np.all(np.diff(s.levels) != 0.0)        # turning points merged
    # Up then down, `repeats` times: the sequence changes direction 2*repeats - 1 times.
    turns = np.sum(np.diff(np.sign(np.diff(s.levels))) != 0)
    assert turns == 2 * repeats - 1
    # Every level visited twice per repeat (the extremes once, held twice as long).
    np.testing.assert_allclose(s.duration_s, 2 * repeats * n_levels * 0.03, atol=1e-9)
    for level in distinct:
        np.testing.assert_allclose(s.durations[s.levels == level].sum(), 2 * repeats * 0.03,
                                   atol=1e-12)


def test_design_sweep_zero_lead_and_voltage_at():
    s = design_sweep(-0.2, 0.2, 0.1, settle_s=0.01, hold_s=0.04, repeats=1, zero_s=0.1)
    assert s.levels[0] == 0.0 and s.levels[-1] == 0.0
    assert s.durations[0] == pytest.approx(0.1) and s.durations[-1] == pytest.approx(0.1)
    np.testing.assert_allclose(s.duration_s, 0.2 + 10 * 0.05, atol=1e-12)
    # Boundaries fall on samples k*dt; the new level applies from the boundary sample on.
    t = np.arange(int(round(s.duration_s / DT)) + 10) * DT
    v = s.voltage_at(t)
    for start, level in zip(s.starts, s.levels):
        k = int(round(start / DT))
        assert v[k] == level
    assert v[0] == 0.0 and v[-1] == 0.0 and s.voltage_at(-1.0) == 0.0
    assert s.voltage_at(0.1) == -0.2 and s.voltage_at(0.1 - DT) == 0.0


@pytest.mark.parametrize('kwargs, name', [
    (dict(v_min=0.1), 'sweep.v_min'),
    (dict(v_max=-0.1), 'sweep.v_max'),
    (dict(step_v=0.0), 'sweep.step_v'),
    (dict(step_v=1e-7), 'sweep.step_v'),
    (dict(step_v=0.5), 'sweep.step_v'),
    (dict(settle_s=-1.0), 'sweep.settle_s'),
    (dict(hold_s=0.0), 'sweep.hold_s'),
    (dict(repeats=0), 'sweep.repeats'),
    (dict(repeats=1.5), 'sweep.repeats'),
    (dict(zero_s=-0.1), 'sweep.zero_s'),
    (dict(v_min=float('nan')), 'sweep.v_min'),
])
def test_design_sweep_rejects_bad_parameters(kwargs, name):
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        paper_schedule(**kwargs)


# --------------------------------------------------------------------------------------------
# Reduction
# --------------------------------------------------------------------------------------------
def test_reduce_sweep_drops_settle_and_averages():
    s = design_sweep(-0.3, 0.3, 0.1, settle_s=0.01, hold_s=0.02, repeats=1)
    rec = synthetic_record(PAPER, s, 0.0, None)
    torque = rec.torque.copy()
    # A transient of 100 N m inside every settle window must not reach the averages.
    for start in s.starts:
        k = int(round(start / DT))
        torque[k + 1:k + 1 + int(round(0.01 / DT))] += 100.0
    red = reduce_sweep(SweepRecord(rec.command_t, rec.command_v, rec.state_t, torque), s.settle_s)
    np.testing.assert_array_equal(red.voltage, s.levels)
    np.testing.assert_allclose(red.torque, deadzone_output(s.levels, *PAPER), atol=1e-12)
    np.testing.assert_allclose(red.std, 0.0, atol=1e-12)
    np.testing.assert_array_equal(red.count[:-1], np.round((s.durations[:-1] - 0.01) / DT))


def test_reduce_sweep_noise_average_and_order_independent():
    s = design_sweep(-0.3, 0.3, 0.1, settle_s=0.0, hold_s=0.5, repeats=1)
    rec = synthetic_record(PAPER, s, NOISE, np.random.default_rng(1))
    perm = np.random.default_rng(2).permutation(len(rec.state_t))
    shuffled = SweepRecord(rec.command_t[::-1], rec.command_v[::-1], rec.state_t[perm],
                           rec.torque[perm])
    a, b = reduce_sweep(rec, 0.0), reduce_sweep(shuffled, 0.0)
    np.testing.assert_allclose(a.torque, b.torque, atol=1e-12)
    # Standard error of a 1000-sample mean is 0.02/sqrt(1000) = 6e-4 N m; 5 sigma.
    np.testing.assert_allclose(a.torque[:-1], deadzone_output(a.voltage[:-1], *PAPER), atol=3e-3)
    np.testing.assert_allclose(a.std[:-1], NOISE, rtol=0.15)


def test_reduce_sweep_errors():
    s = design_sweep(-0.3, 0.3, 0.1, settle_s=0.01, hold_s=0.02, repeats=1)
    rec = synthetic_record(PAPER, s, 0.0, None)
    with pytest.raises(IdentificationError, match='settle_s'):
        reduce_sweep(SweepRecord(rec.command_t[:-1], rec.command_v[:-1], rec.state_t[:-1],
                                 rec.torque[:-1]), settle_s=10.0)
    bad = rec.torque.copy()
    bad[123] = np.nan
    with pytest.raises(IdentificationError, match='non-finite torque.*index 123'):
        reduce_sweep(SweepRecord(rec.command_t, rec.command_v, rec.state_t, bad), 0.01)
    badv = rec.command_v.copy()
    badv[7] = np.inf
    with pytest.raises(IdentificationError, match='non-finite command voltage'):
        reduce_sweep(SweepRecord(rec.command_t, badv, rec.state_t, rec.torque), 0.01)
    with pytest.raises(IdentificationError, match='no sweep data'):
        reduce_sweep(SweepRecord(np.array([]), np.array([]), rec.state_t, rec.torque), 0.01)


# --------------------------------------------------------------------------------------------
# Fit: exact recovery, accuracy, coverage, robustness
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize('dz, v_range, step', [
    (PAPER, 0.3, STEP),
    (OTHER, 1.0, 0.05),
    ((1.0, 0.4, 1.0, -0.4), 1.0, 0.03),          # paper 001 example 1, nominal band
    ((5.0, 0.001, 80.0, -0.9), 1.5, 0.07),       # very asymmetric
])
def test_exact_recovery_noise_free(dz, v_range, step):
    s = design_sweep(-v_range, v_range, step, settle_s=0.005, hold_s=0.01, repeats=1)
    fit = identify(synthetic_record(dz, s, 0.0, None), s.settle_s)
    np.testing.assert_allclose(fit.values, dz, rtol=0, atol=1e-9)
    assert fit.residual_rms < 1e-10 and fit.r_squared == pytest.approx(1.0, abs=1e-12)
    assert fit.n_outliers == 0


@settings(max_examples=40, deadline=None)
@given(m_p=st.floats(0.5, 100.0), m_n=st.floats(0.5, 100.0), b_p=st.floats(0.01, 0.8),
       b_n=st.floats(-0.8, -0.01), offset=st.floats(0.0, 1.0))
def test_exact_recovery_property(m_p, m_n, b_p, b_n, offset):
    # Levels are not aligned with the breakpoints (offset shifts them): the fit must still
    # place the breakpoints between levels exactly.
    v = np.concatenate((np.linspace(-1.0, -0.005, 37) - 0.01 * offset, [0.0],
                        np.linspace(0.004, 1.0, 41) + 0.01 * offset))
    fit = fit_deadzone(v, deadzone_output(v, m_p, b_p, m_n, b_n))
    np.testing.assert_allclose(fit.values, (m_p, b_p, m_n, b_n), rtol=1e-9, atol=1e-9)


def _trial_fits(n_trials: int, dz, **schedule):
    s = paper_schedule(**schedule)
    return [identify(synthetic_record(dz, s, NOISE, np.random.default_rng(seed)), s.settle_s)
            for seed in range(n_trials)]


def test_paper_values_accuracy_and_coverage_100_trials():
    truth = PAPER
    fits = _trial_fits(100, truth)
    est = np.array([f.values for f in fits])
    # Slopes within 1 %, breakpoints within 3 mV, in every trial.
    assert np.all(np.abs(est[:, 0] - truth[0]) <= 0.01 * truth[0])
    assert np.all(np.abs(est[:, 2] - truth[2]) <= 0.01 * truth[2])
    assert np.all(np.abs(est[:, 1] - truth[1]) <= 3e-3)
    assert np.all(np.abs(est[:, 3] - truth[3]) <= 3e-3)
    inside = np.array([f.contains(*truth) for f in fits])
    # Marginal 95 % intervals: each parameter covered in >= 90 of 100 trials (a binomial
    # (100, 0.95) falls below 90 with probability 0.03; the seeds are fixed).
    assert np.all(inside.sum(axis=0) >= 90), inside.sum(axis=0)
    # Simultaneous (Bonferroni) intervals: all four covered together in >= 90 trials.
    joint = np.array([all(f.contains(*truth, simultaneous=True)) for f in fits])
    assert joint.sum() >= 90, joint.sum()
    # The intervals are not vacuous: the estimator's scatter matches the reported stderr.
    se = np.array([f.stderr for f in fits]).mean(axis=0)
    np.testing.assert_allclose(est.std(axis=0, ddof=1), se, rtol=0.3)
    # The noise estimate recovers the sensor's 0.02 N m.
    np.testing.assert_allclose(np.mean([f.noise_std for f in fits]), NOISE, rtol=0.05)


def test_other_values_accuracy():
    s = design_sweep(-1.0, 1.0, 0.0390625, settle_s=0.02, hold_s=0.05, repeats=2)
    for seed in range(10):
        fit = identify(synthetic_record(OTHER, s, NOISE, np.random.default_rng(seed)), s.settle_s)
        est = np.array(fit.values)
        np.testing.assert_allclose(est[[0, 2]], np.array(OTHER)[[0, 2]], rtol=0.01)
        np.testing.assert_allclose(est[[1, 3]], np.array(OTHER)[[1, 3]], atol=3e-3)


@pytest.mark.parametrize('fraction, size', [(0.03, 2.0), (0.08, -1.5), (0.05, 50.0)])
def test_outliers_are_trimmed(fraction, size):
    s = paper_schedule()
    red = reduce_sweep(synthetic_record(PAPER, s, NOISE, np.random.default_rng(3)), s.settle_s)
    rng = np.random.default_rng(4)
    bad = rng.choice(len(red.torque), int(fraction * len(red.torque)), replace=False)
    torque = red.torque.copy()
    torque[bad] += size
    fit = fit_deadzone(red.voltage, torque, weights=red.count)
    assert fit.n_outliers >= len(bad)
    assert not np.any(fit.inliers[bad])
    np.testing.assert_allclose(fit.values[0], PAPER[0], rtol=0.01)
    np.testing.assert_allclose(fit.values[2], PAPER[2], rtol=0.01)
    np.testing.assert_allclose(fit.values[1], PAPER[1], atol=3e-3)
    np.testing.assert_allclose(fit.values[3], PAPER[3], atol=3e-3)
    # Without trimming the same data is visibly worse, so the test can fail.
    plain = fit_deadzone(red.voltage, torque, weights=red.count, outlier_threshold=np.inf)
    assert plain.residual_rms > 5 * fit.residual_rms


def test_plant_simulator_locked_sweep():
    """The real plant core: PMSM, locked rotor, DAC, 0.02 N m sensor noise, all friction on."""
    _, sim = build_plant({'model': 'pmsm', 'sensors.torque_noise_std': NOISE, 'sensors.seed': 7})
    x0 = sim.state
    s = paper_schedule(repeats=1, hold_s=0.03)
    rec = run_sweep_offline(sim, s)
    np.testing.assert_array_equal(sim.state, x0)        # the rotor did not move
    assert sim.locked is False                          # lock state restored
    fit = identify(rec, s.settle_s)
    np.testing.assert_allclose(fit.values[0], PAPER[0], rtol=0.01)
    np.testing.assert_allclose(fit.values[2], PAPER[2], rtol=0.01)
    np.testing.assert_allclose(fit.values[1], PAPER[1], atol=3e-3)
    np.testing.assert_allclose(fit.values[3], PAPER[3], atol=3e-3)
    assert all(fit.contains(*PAPER, simultaneous=True))
    assert fit.noise_std == pytest.approx(NOISE, rel=0.1)


# --------------------------------------------------------------------------------------------
# Error cases: nothing fitted, a message saying what to change
# --------------------------------------------------------------------------------------------
def _points(dz=PAPER, v=None, noise=0.0, seed=0):
    v = np.arange(-30, 31) * 0.01 if v is None else np.asarray(v, dtype=float)
    y = deadzone_output(v, *dz) + np.random.default_rng(seed).normal(0.0, noise, v.size)
    return v, y


@pytest.mark.parametrize('v, match', [
    (np.arange(-30, 8) * 0.01, 'does not cross the positive breakpoint b_p.*sweep.v_max'),
    (np.arange(-6, 31) * 0.01, 'does not cross the negative breakpoint b_n.*sweep.v_min'),
    (np.arange(-30, 10) * 0.01, 'too few points on the positive branch: 1'),
    (np.arange(-8, 31) * 0.01, 'too few points on the negative branch: 2'),
    (np.arange(0, 31) * 0.01, 'negative and positive voltages'),
    (np.concatenate((np.arange(-30, -10), np.arange(11, 31))) * 0.01, 'inside the dead band'),
])
@pytest.mark.parametrize('noise', [0.0, 0.003])
def test_fit_rejects_insufficient_sweeps(v, match, noise):
    with pytest.raises(IdentificationError, match=match):
        fit_deadzone(*_points(v=v, noise=noise))


def test_fit_rejects_non_monotonic_torque():
    v, y = _points(noise=0.003)
    with pytest.raises(IdentificationError, match='not monotonic.*sign'):
        fit_deadzone(v, -y)                       # sensor sign reversed
    hump = np.where(v > 0.2, deadzone_output(0.2, *PAPER) - 30 * (v - 0.2), y)
    with pytest.raises(IdentificationError, match='not monotonic.*0.2'):
        fit_deadzone(v, hump)                     # fold-back above 0.2 V
    # A single wild point is an outlier, not non-monotonic: it is trimmed instead.
    y1 = y.copy()
    y1[45] -= 3.0
    assert fit_deadzone(v, y1).n_outliers >= 1


@pytest.mark.parametrize('which, index, value', [
    ('torque', 10, np.nan), ('torque', 0, np.inf), ('voltage', 3, -np.inf),
    ('weights', 5, np.nan)])
def test_fit_rejects_non_finite(which, index, value):
    v, y = _points()
    w = np.ones_like(v)
    {'torque': y, 'voltage': v, 'weights': w}[which][index] = value
    match = f'non-finite {which.rstrip("s")}.*index {index}'
    with pytest.raises(IdentificationError, match=match):
        fit_deadzone(v, y, weights=w)


def test_fit_rejects_bad_options():
    v, y = _points()
    with pytest.raises(ParameterError, match='confidence'):
        fit_deadzone(v, y, confidence=1.0)
    with pytest.raises(ParameterError, match='min_branch_points'):
        fit_deadzone(v, y, min_branch_points=1)
    with pytest.raises(ParameterError, match='outlier_threshold'):
        fit_deadzone(v, y, outlier_threshold=0.0)
    with pytest.raises(IdentificationError, match='weights must be > 0'):
        fit_deadzone(v, y, weights=np.zeros_like(v))


def test_intervals_levels_and_bonferroni():
    v, y = _points(noise=0.01, seed=5)
    fit = fit_deadzone(v, y)
    for i, name in enumerate(PARAMETER_NAMES):
        lo, hi = fit.interval(name)
        assert (lo, hi) == pytest.approx(fit.ci[name])
        assert lo < fit.values[i] < hi
        w95 = hi - lo
        lo99, hi99 = fit.interval(name, 0.99)
        slo, shi = fit.interval(name, simultaneous=True)
        assert hi99 - lo99 > w95 and shi - slo > w95
    with pytest.raises(ValueError):
        fit.interval('k_dz')


# --------------------------------------------------------------------------------------------
# Parameter file
# --------------------------------------------------------------------------------------------
def _paper_fit():
    s = paper_schedule(repeats=1)
    return identify(synthetic_record(PAPER, s, NOISE, np.random.default_rng(0)), s.settle_s)


def test_parameter_file_round_trip(tmp_path: Path):
    fit = _paper_fit()
    path = write_parameter_file(tmp_path / 'dz.yaml', fit, header=['source: unit test'])
    data = yaml.safe_load(path.read_text())
    params = data['controller']['ros__parameters']
    assert set(params) == {f'deadzone.{n}' for n in PARAMETER_NAMES}
    for name, value in zip(PARAMETER_NAMES, fit.values):
        assert params[f'deadzone.{name}'] == value           # full precision, float type
    flat = load_scenario(path)['controller']
    law, resolved = build_control_law(flat)                   # the controller accepts it
    assert law.estimate == fit.estimate()
    assert '95% CI' in path.read_text() and 'source: unit test' in path.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ['dz.yaml']  # no temporary left behind


def test_parameter_file_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    target = tmp_path / 'dz.yaml'
    target.write_text('previous: content\n')

    def failing_replace(src, dst):
        raise OSError('disk full')

    monkeypatch.setattr(os, 'replace', failing_replace)
    with pytest.raises(OSError, match='disk full'):
        write_parameter_file(target, _paper_fit(), overwrite=True)
    assert target.read_text() == 'previous: content\n'
    assert [p.name for p in tmp_path.iterdir()] == ['dz.yaml']


def test_parameter_file_small_floats_stay_floats(tmp_path: Path):
    fit = _paper_fit()
    path = write_parameter_file(tmp_path / 'x.yaml', fit, extra={'k_dz': 1e-05})
    assert yaml.safe_load(path.read_text())['controller']['ros__parameters']['k_dz'] == 1e-05
    with pytest.raises(ParameterError, match='does not exist'):
        write_parameter_file(tmp_path / 'missing' / 'x.yaml', fit)


# --------------------------------------------------------------------------------------------
# Bags: written with the project's writer, read back by read_sweep_bag (the one reader)
# --------------------------------------------------------------------------------------------
def _write_bag(path: Path, rec: SweepRecord, joint: str = 'motor', ns: str = '') -> None:
    """A sweep bag written with the project's own writer (read back by the one reader)."""
    from dz_control.bag import BagWriter, typestore

    ts = typestore()
    JointState = ts.types['sensor_msgs/msg/JointState']
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']

    def msg(t, effort):
        ns_ = int(round(t * 1e9))
        return JointState(header=Header(stamp=Time(sec=ns_ // 10**9, nanosec=ns_ % 10**9),
                                        frame_id=''),
                          name=[joint], position=np.zeros(1), velocity=np.zeros(1),
                          effort=np.array([effort]))

    with BagWriter(path) as writer:
        cs = writer.add_topic(f'{ns}/joint_states', JointState.__msgtype__)
        cc = writer.add_topic(f'{ns}/drive/command', JointState.__msgtype__)
        for t, v, tq in zip(rec.command_t, rec.command_v, rec.torque):
            stamp = int(round(t * 1e9)) + 1000   # recording time differs from the header stamp
            writer.write(cs, stamp, ts.serialize_cdr(msg(t, tq), JointState.__msgtype__))
            writer.write(cc, stamp + 500, ts.serialize_cdr(msg(t, v), JointState.__msgtype__))


def test_bag_round_trip(tmp_path: Path):
    s = paper_schedule(repeats=1, hold_s=0.01, settle_s=0.005)
    rec = synthetic_record(PAPER, s, NOISE, np.random.default_rng(11))
    _write_bag(tmp_path / 'sweep', rec, ns='/rig')
    back, joint = read_sweep_bag(tmp_path / 'sweep')
    assert joint == 'motor'
    np.testing.assert_allclose(back.command_t, rec.command_t, atol=1e-9)
    np.testing.assert_array_equal(back.command_v, rec.command_v)
    np.testing.assert_array_equal(back.torque, rec.torque)
    a, b = identify(rec, s.settle_s), identify(back, s.settle_s)
    np.testing.assert_allclose(a.values, b.values, rtol=1e-12)


def test_bag_errors(tmp_path: Path):
    with pytest.raises(BagReadError, match='could not open bag'):
        read_sweep_bag(tmp_path / 'nope')
    s = design_sweep(-0.3, 0.3, 0.1, settle_s=0.0, hold_s=0.001, repeats=1)
    _write_bag(tmp_path / 'b', synthetic_record(PAPER, s, 0.0, None))
    with pytest.raises(IdentificationError, match="no 'effort_topic' topic"):
        read_sweep_bag(tmp_path / 'b', state_topic='effort_topic')
    with pytest.raises(IdentificationError, match="joint 'wrist'"):
        read_sweep_bag(tmp_path / 'b', joint='wrist')


def test_identify_from_bag(tmp_path: Path):
    """The offline dz-identify --from-bag path: parameters, bag, fit, file; no node."""
    s = paper_schedule(repeats=1, hold_s=0.01, settle_s=0.005)
    rec = synthetic_record(PAPER, s, NOISE, np.random.default_rng(11))
    bag = tmp_path / 'sweep'
    _write_bag(bag, rec)
    out = tmp_path / 'dz.yaml'
    result = identify_from_bag(bag, {'sweep.settle_s': 0.005, 'output': str(out)})
    assert result.output == out and result.joint == 'motor'
    np.testing.assert_allclose(result.fit.values, identify(rec, 0.005).values, rtol=1e-12)
    assert load_scenario(out)['controller'] == {
        f'deadzone.{n}': v for n, v in zip(PARAMETER_NAMES, result.fit.values)}
    assert result.lines[0] == (f'bag: {bag}, joint \'motor\', {len(rec.command_t)} commands over '
                               f'{result.sweep_sim_s:.4f} s of sim time')
    assert result.lines[1:] == result.fit.summary_lines()
    assert f'# {result.lines[0]}' in out.read_text()
    # A validated IdentifyConfig works as well as the values; output '' writes nothing.
    again = identify_from_bag(bag, identify_config({'sweep.settle_s': 0.005}))
    assert again.output is None and again.fit.values == result.fit.values
    # Parameters are checked before the bag is read, the bag before the fit; a failed fit
    # writes nothing.
    with pytest.raises(ParameterError, match=r'sweep\.repeats'):
        identify_from_bag(tmp_path / 'none', {'sweep.repeats': 0})
    with pytest.raises(BagReadError, match='could not open bag'):
        identify_from_bag(tmp_path / 'none', {})
    failed = tmp_path / 'failed.yaml'
    with pytest.raises(IdentificationError, match='too few points'):
        identify_from_bag(bag, {'sweep.settle_s': 0.005, 'min_branch_points': 100,
                                'output': str(failed)})
    assert not failed.exists()
    with pytest.raises(ParameterError, match='does not exist'):
        identify_from_bag(bag, {'sweep.settle_s': 0.005,
                                'output': str(tmp_path / 'missing' / 'x.yaml')})


def test_identify_from_bag_with_rclpy_blocked(tmp_path: Path):
    """--from-bag's core imports and runs in a process where rclpy cannot be imported."""
    s = paper_schedule(repeats=1, hold_s=0.01, settle_s=0.005)
    rec = synthetic_record(PAPER, s, NOISE, np.random.default_rng(12))
    _write_bag(tmp_path / 'sweep', rec)
    out = tmp_path / 'dz.yaml'
    code = '\n'.join([
        'import json, sys',
        'class Block:',
        '    def find_spec(self, name, path=None, target=None):',
        "        if name == 'rclpy' or name.startswith('rclpy.'):",
        "            raise ImportError('rclpy blocked')",
        'sys.meta_path.insert(0, Block())',
        'from dz_control.identification import identify_from_bag',
        "r = identify_from_bag(sys.argv[1], {'sweep.settle_s': 0.005, 'output': sys.argv[2]})",
        "assert not any(m == 'rclpy' or m.startswith('rclpy.') for m in sys.modules)",
        'print(json.dumps(r.fit.values))'])
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'sweep'), str(out)],
                          cwd=root, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    values = json.loads(done.stdout)
    np.testing.assert_allclose(values, identify(rec, 0.005).values, rtol=1e-12)
    assert load_scenario(out)['controller']['deadzone.b_p'] == values[1]


# --------------------------------------------------------------------------------------------
# Node parameters (identify: section of the scenario files)
# --------------------------------------------------------------------------------------------
def test_pmsm_identify_section_mirrors_the_schema():
    from dz_control.identification import identify_config, identify_defaults
    section = load_scenario('pmsm')['identify']
    specs = identify_defaults()
    assert set(section) == set(specs)
    assert {k: v for k, v in section.items() if v != specs[k].default} == {}
    cfg = identify_config(section)
    # The documented figures of the default sweep (config/pmsm.yaml comments).
    assert len(np.unique(cfg.schedule.levels)) == 61 and len(cfg.schedule.levels) == 243
    np.testing.assert_allclose(cfg.schedule.duration_s, 17.18, atol=1e-9)


@pytest.mark.parametrize('values, name', [
    ({'sweep.v_min': 0.2}, 'sweep.v_min'), ({'sweep.hold_s': 0.0}, 'sweep.hold_s'),
    ({'sweep.repeats': 'two'}, 'sweep.repeats'), ({'confidence': 1.5}, 'confidence'),
    ({'controller_node': ''}, 'controller_node'), ({'sweep.vmax': 1.0}, 'sweep.vmax'),
])
def test_identify_config_rejects(values, name):
    from dz_control.identification import identify_config
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        identify_config(values)
