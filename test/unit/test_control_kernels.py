"""The control kernels (dz_control/kernels) reproduce the NumPy implementation they replace.

Each kernel is compared with today's Python code on seeded random inputs and on closed-loop
trajectories of every scenario (the measured states of ``simulate`` fed to both). Every test
prints the fraction of bitwise-equal values and the largest relative difference
(``pytest -s`` shows them).

Where the results are not bitwise equal, the cause is NumPy's own SIMD routines on this
AVX-512 build, which differ from glibc's by 1 ulp for some arguments (measured: ``np.exp``
for ~5 % of arguments, ``np.arctan`` for ~0.15 %); the kernels call glibc's ``exp``/``atan``:

* ``np.exp`` in ``fuzzy_basis`` (ARC/AFRC): ``xi``, hence ``psi_f``, ``m_d``, ``u_f``, ``u_r``,
  ``u``, the voltage and the adapted ``lambda_hat``;
* ``np.arctan`` in ``smooth_inverse``: the voltage of the smooth inverse.

There the bound is :data:`ULP_REL` (1e-15) relative to the magnitude of the terms summed.
Everything else (reference, non-smooth inverse, PD, backstepping, ``z``, ``u_a``,
``theta_hat``) is asserted bitwise, and with NumPy's ``exp``/``arctan`` replaced by glibc's in
the NumPy code (:func:`glibc_numpy`) the adaptive law and the smooth inverse are bitwise too.
"""
from __future__ import annotations

import math
import timeit
from typing import Any

import numpy as np
import pytest

from dz_control import inverse as inverse_module
from dz_control.config import build_control_law
from dz_control.controllers import adaptive as adaptive_module
from dz_control.controllers.adaptive import AFRC, ARC, AdaptiveRobustGains, fuzzy_basis, project
from dz_control.controllers.backstepping import BacksteppingGains, backstepping_law
from dz_control.controllers.base import MeasuredState
from dz_control.controllers.pd import PDDZ, PDDZGains, PDGravity, PDGravityGains, pd_law
from dz_control.inverse import DeadZoneEstimate, apply_inverse, nonsmooth_inverse, smooth_inverse
from dz_control.kernels import adaptive as ka
from dz_control.kernels import backstepping as kb
from dz_control.kernels import control as kc
from dz_control.kernels import inverse as ki
from dz_control.kernels import pd as kp
from dz_control.kernels.pack import (adaptive_block, backstepping_block, inverse_block,
                                     new_output, output_names, pack_control, pack_state,
                                     pd_block, reference_block, reset_state)
from dz_control.kernels.reference import reference_sample
from dz_control.reference import MultiSine, ReferenceSample, SetPoint
from dz_control.scenario import load_scenario, select_controller
from dz_plant.config import build_plant
from dz_plant.models import make_model
from dz_plant.models.pendulum import CartPendulumParams, FurutaParams

try:
    from dz_control.simulate import simulate
except ImportError:     # the offline closed loop before it left dz_control.scenario
    from dz_control.scenario import simulate  # type: ignore[attr-defined, no-redef]

#: Bound where NumPy's SIMD exp/arctan differ from glibc by an ulp (relative to the terms).
ULP_REL = 1e-15
N_RANDOM = 2000


# -- comparison helpers -----------------------------------------------------------------------
def _same(a: Any, b: Any) -> np.ndarray:
    """Bitwise equal (NaN equals NaN whatever its payload)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return (a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))


def _rel(a: Any, b: Any, scale: Any = None) -> np.ndarray:
    """``|a - b| / max(|a|, |b|)`` (or ``/ scale``), 0 where bitwise equal."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    s = np.maximum(np.abs(a), np.abs(b)) if scale is None else np.asarray(scale, dtype=float)
    with np.errstate(invalid='ignore', divide='ignore'):
        r = np.abs(a - b) / s
    return np.where(_same(a, b), 0.0, np.where(np.isnan(r), np.inf, r))


def _report(name: str, a: Any, b: Any, scale: Any = None) -> tuple[float, float]:
    frac = float(np.mean(_same(a, b)))
    worst = float(np.max(_rel(a, b, scale), initial=0.0))
    print(f'\n  {name:<40s} bitwise {frac:8.4%}   max rel diff {worst:.3g}', end='')
    return frac, worst


def _assert_bitwise(name: str, a: Any, b: Any) -> None:
    frac, worst = _report(name, a, b)
    assert frac == 1.0, f'{name}: {frac:.4%} bitwise equal, max rel diff {worst:.3g}'


def _assert_ulp(name: str, a: Any, b: Any, scale: Any = None) -> None:
    frac, worst = _report(name, a, b, scale)
    assert worst <= ULP_REL, f'{name}: max rel diff {worst:.3g} > {ULP_REL}'


def _values(rng: np.random.Generator, n: int) -> np.ndarray:
    """Signed values over many decades, with zeros of both signs."""
    v = rng.normal(size=n) * 10.0 ** rng.uniform(-6.0, 3.0, size=n)
    v[:4] = (0.0, -0.0, 1e-300, -1e-300)
    return v


# -- reference ----------------------------------------------------------------------------------
def test_reference_matches_multisine_and_setpoint() -> None:
    rng = np.random.default_rng(1)
    got, want = [], []
    for _ in range(N_RANDOM):
        n = int(rng.integers(0, 6))
        ref = MultiSine(float(rng.normal()), tuple(rng.normal(size=n) * 0.3),
                        tuple(rng.uniform(0.0, 20.0, size=n)), tuple(rng.uniform(-4, 4, size=n)))
        t = float(rng.uniform(0.0, 100.0))
        s = ref.sample(t)
        want.append((s.position, s.velocity, s.acceleration))
        got.append(reference_sample(reference_block(ref), t))
    for t in (0.0, 0.25, 7.5):
        ref = SetPoint(float(rng.normal()))
        s = ref.sample(t)
        want.append((s.position, s.velocity, s.acceleration))
        got.append(reference_sample(reference_block(ref), t))
    _assert_bitwise('reference (x_d, x_d\', x_d\'\')', got, want)


# -- inverses -----------------------------------------------------------------------------------
def _estimates(rng: np.random.Generator) -> tuple[float, float, float, float]:
    return (float(rng.uniform(0.5, 50.0)), float(rng.uniform(0.0, 0.3)),
            float(rng.uniform(0.5, 50.0)), float(-rng.uniform(0.0, 0.3)))


def test_nonsmooth_inverse_and_none_are_bitwise() -> None:
    rng = np.random.default_rng(2)
    u = np.concatenate([_values(rng, N_RANDOM), [np.nan, np.inf, -np.inf]])
    got, want = [], []
    for x in u:
        m_p, b_p, m_n, b_n = _estimates(rng)
        est = DeadZoneEstimate(m_p, b_p, m_n, b_n)
        got += [ki.nonsmooth_inverse(x, m_p, b_p, m_n, b_n),
                ki.apply_inverse(ki.NONE, x, m_p, b_p, m_n, b_n, 1.0),
                ki.apply_inverse(ki.NONSMOOTH, x, m_p, b_p, m_n, b_n, 1.0)]
        want += [float(nonsmooth_inverse(x, m_p, b_p, m_n, b_n)),
                 float(apply_inverse('none', x, est)), float(apply_inverse('nonsmooth', x, est))]
    _assert_bitwise('nonsmooth_inverse / none', got, want)


def test_smooth_inverse_within_an_ulp() -> None:
    # np.arctan (SIMD) vs glibc atan: 1 ulp apart for some arguments.
    rng = np.random.default_rng(3)
    u = np.concatenate([_values(rng, N_RANDOM), [np.nan, np.inf, -np.inf]])
    got, want = [], []
    for x in u:
        m_p, b_p, m_n, b_n = _estimates(rng)
        k_dz = float(10.0 ** rng.uniform(-2.0, 4.0))
        got += [ki.smooth_inverse(x, m_p, b_p, m_n, b_n, k_dz),
                ki.apply_inverse_block(ki.SMOOTH, x, inverse_block(
                    DeadZoneEstimate(m_p, b_p, m_n, b_n), k_dz))]
        want += [float(smooth_inverse(x, m_p, b_p, m_n, b_n, k_dz))] * 2
    _assert_ulp('smooth_inverse', got, want)
    assert np.isnan(ki.apply_inverse(7, 1.0, 1.0, 0.1, 1.0, -0.1, 1.0))


# -- ARC / AFRC ---------------------------------------------------------------------------------
def test_fuzzy_basis_within_an_ulp_and_project_bitwise() -> None:
    # np.exp (SIMD) vs glibc exp: 1 ulp apart for ~5 % of arguments.
    rng = np.random.default_rng(4)
    z = np.concatenate([_values(rng, N_RANDOM), rng.uniform(-40, 40, size=N_RANDOM),
                        [1e200, -1e200, np.inf, -np.inf, np.nan]])
    xi = np.empty((z.size, 7))
    for i, x in enumerate(z):
        ka.fuzzy_basis(x, xi[i])
    with np.errstate(over='ignore', invalid='ignore'):     # the infinite z
        want = fuzzy_basis(z)
    _assert_ulp('fuzzy_basis', xi, want)
    theta, update = rng.normal(size=N_RANDOM), rng.normal(size=N_RANDOM)
    lo, hi = -0.5, 0.5
    theta[:8] = (lo, hi, lo, hi, lo - 1, hi + 1, lo - 1, hi + 1)
    update[:8] = (1, 1, -1, -1, 1, 1, -1, -1)
    _assert_bitwise('project', [ka.project(a, b, lo, hi) for a, b in zip(theta, update)],
                    project(theta, update, lo, hi))


def _random_gains(rng: np.random.Generator) -> AdaptiveRobustGains:
    lo = rng.normal(size=3)
    hi = lo + 10.0 ** rng.uniform(-2.0, 1.0, size=3)
    return AdaptiveRobustGains(
        k_z=float(10.0 ** rng.uniform(0.0, 3.5)), k_a=float(10.0 ** rng.uniform(-2.0, 1.0)),
        gamma=tuple(10.0 ** rng.uniform(-2.0, 1.0, size=3)), theta_min=tuple(lo),
        theta_max=tuple(hi), theta_0=tuple(rng.uniform(lo, hi)),
        beta_f=float(10.0 ** rng.uniform(-1.0, 0.5)), k_f=float(10.0 ** rng.uniform(-1.0, 1.0)),
        gamma_f=float(10.0 ** rng.uniform(-1.0, 1.0)), lambda_0=float(rng.uniform(0.0, 3.0)),
        eps=float(10.0 ** rng.uniform(-1.0, 1.0)), b_d=float(rng.uniform(0.0, 1.0)),
        effort_limit=float(10.0 ** rng.uniform(-1.0, 2.0)) if rng.random() < 0.5 else 0.0,
        robust_gain_limit=float(10.0 ** rng.uniform(0.0, 2.0)) if rng.random() < 0.5 else 0.0)


def _adaptive_terms(sig: Any) -> np.ndarray:
    """|u_a| + |u_f| + |u_r|: the scale of u = u_a + u_f + u_r (it may cancel)."""
    sig = np.asarray(sig, dtype=float)
    return np.abs(sig[..., 5]) + np.abs(sig[..., 6]) + np.abs(sig[..., 7])


class _GlibcNumPy:
    """NumPy with ``exp`` and ``arctan`` from glibc (``math``), elementwise: put in place of
    a module's ``np`` to show that NumPy's SIMD exp/arctan are the only differences."""

    def __getattr__(self, name: str) -> Any:
        return getattr(np, name)

    @staticmethod
    def exp(x: Any) -> Any:
        return np.vectorize(math.exp, otypes=[float])(x)

    @staticmethod
    def arctan(x: Any) -> Any:
        return np.vectorize(math.atan, otypes=[float])(x)


@pytest.fixture
def glibc_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    """The NumPy implementation of fuzzy_basis and smooth_inverse on glibc's exp/arctan."""
    monkeypatch.setattr(adaptive_module, 'np', _GlibcNumPy())
    monkeypatch.setattr(inverse_module, 'np', _GlibcNumPy())


def test_with_glibc_exp_and_atan_the_adaptive_law_is_bitwise(glibc_numpy: None) -> None:
    rng = np.random.default_rng(10)
    z = np.concatenate([_values(rng, N_RANDOM), rng.uniform(-40, 40, size=N_RANDOM)])
    xi = np.empty((z.size, 7))
    for i, x in enumerate(z):
        ka.fuzzy_basis(x, xi[i])
    _assert_bitwise('fuzzy_basis (NumPy on glibc exp)', xi, fuzzy_basis(z))
    u = _values(rng, N_RANDOM)
    _assert_bitwise('smooth_inverse (NumPy on glibc atan)',
                    [ki.smooth_inverse(x, 36.65, 0.082, 38.54, -0.063, 100.0) for x in u],
                    smooth_inverse(u, 36.65, 0.082, 38.54, -0.063, 100.0))
    _adaptive_random(rng, 'adaptive_step (random, NumPy on glibc exp)', exact=True)
    plant, ctrl = _sections('pmsm', None, None, {})
    trace = simulate(plant, ctrl, 0.5)
    law, _ = build_control_law(ctrl)
    _compare_law('closed loop pmsm afrc+smooth (NumPy on glibc exp, atan)', law,
                 list(zip(trace.t.tolist(), trace.position, trace.velocity)),
                 build_plant(plant)[1].dt, exact=True)


def test_adaptive_step_random() -> None:
    _adaptive_random(np.random.default_rng(5), 'adaptive_step (random)')


def _adaptive_random(rng: np.random.Generator, name: str, exact: bool = False) -> None:
    pmsm = make_model('pmsm')
    got: dict[str, list[Any]] = {'u': [], 'sig': [], 'state': []}
    want: dict[str, list[Any]] = {'u': [], 'sig': [], 'state': []}
    for k in range(N_RANDOM):
        gains = _random_gains(rng)
        ctrl = (AFRC if k % 2 else ARC)(gains, pmsm)
        lo, hi = np.array(gains.theta_min), np.array(gains.theta_max)
        ctrl.theta_hat = np.where(rng.random(3) < 0.2, np.where(rng.random(3) < 0.5, lo, hi),
                                  rng.uniform(lo, hi))
        ctrl.lambda_hat = float(rng.uniform(0.0, 3.0))
        g = adaptive_block(gains, 0, ctrl.fuzzy)
        s = np.zeros(ka.AS_SIZE)
        pack_state(ctrl, s)
        x = rng.normal(size=2) * 10.0 ** rng.uniform(-3.0, 1.0, size=2)
        ref = ReferenceSample(*(rng.normal(size=3) * 10.0 ** rng.uniform(-3.0, 1.0, size=3)))
        dt = float(10.0 ** rng.uniform(-5.0, -2.0))
        sig = np.empty(ka.N_SIGNALS)
        got['u'].append(ka.adaptive_step(g, s, x[0], x[1], ref.position, ref.velocity,
                                         ref.acceleration, dt, sig))
        got['sig'].append(sig)
        got['state'].append(s[:4].copy())
        want['u'].append(ctrl.step(MeasuredState(0.0, x[:1], x[1:]), ref, dt))
        want['sig'].append([ctrl.signals()[n] for n in ka.SIGNALS])
        want['state'].append([*ctrl.theta_hat, ctrl.lambda_hat])
    _check_adaptive(name, np.asarray(got['u']), np.asarray(got['sig']),
                    np.asarray(got['state']), np.asarray(want['u']), np.asarray(want['sig']),
                    np.asarray(want['state']), exact)


def _check_adaptive(name: str, u: np.ndarray, sig: np.ndarray, state: np.ndarray,
                    u_ref: np.ndarray, sig_ref: np.ndarray, state_ref: np.ndarray,
                    exact: bool = False) -> None:
    ulp = _assert_bitwise if exact else _assert_ulp
    for i, n in enumerate(ka.SIGNALS):
        if n in ('lambda_hat', 'u_f', 'u_r'):      # through xi: np.exp
            ulp(f'{name} {n}', sig[:, i], sig_ref[:, i])
        else:
            _assert_bitwise(f'{name} {n}', sig[:, i], sig_ref[:, i])
    if exact:
        _assert_bitwise(f'{name} u', u, u_ref)
    else:       # u = u_a + u_f + u_r can cancel: relative to the terms' magnitude
        _assert_ulp(f'{name} u', u, u_ref, np.maximum(_adaptive_terms(sig_ref), np.abs(u_ref)))
    _assert_bitwise(f'{name} theta_hat (adapted)', state[:, :3], state_ref[:, :3])
    ulp(f'{name} lambda_hat (adapted)', state[:, 3], state_ref[:, 3])


def test_adaptive_reset() -> None:
    gains = AdaptiveRobustGains()
    g = adaptive_block(gains, 0, True)
    s = np.full(ka.AS_SIZE, np.nan)
    ka.adaptive_reset(g, s)
    assert list(s[:4]) == [*gains.theta_0, gains.lambda_0]
    assert not s[4:].any()


# -- PD regulators ------------------------------------------------------------------------------
def _pendulum(rng: np.random.Generator, name: str) -> Any:
    if name == 'cart_pendulum':
        return make_model(name, CartPendulumParams(*rng.uniform(0.01, 2.0, size=7)))
    return make_model(name, FurutaParams(*rng.uniform(0.01, 2.0, size=9)))


def test_pd_law_bitwise() -> None:
    rng = np.random.default_rng(6)
    got, want = [], []
    for e, de in zip(_values(rng, N_RANDOM), np.concatenate([[0.0, -0.0, np.nan],
                                                             _values(rng, N_RANDOM - 3)])):
        k_p, k_d, m, k = rng.uniform(0, 500), rng.uniform(0, 50), rng.normal(), rng.uniform(0, 1)
        out = pd_law(float(e), float(de), k_p, k_d, m, k)
        want.append([out[n] for n in ('u', 'p_term', 'd_term', 'sign_term')])
        got.append(kp.pd_law(e, de, k_p, k_d, m, k))
    _assert_bitwise('pd_law', got, want)


@pytest.mark.parametrize('model_name', ['cart_pendulum', 'furuta'])
def test_pd_step_random(model_name: str) -> None:
    rng = np.random.default_rng(7)
    got, want = [], []
    for k in range(N_RANDOM):
        model = _pendulum(rng, model_name)
        if k % 2:
            ctrl: Any = PDDZ(PDDZGains(*rng.uniform(0.01, 500.0, size=3)), model)
        else:
            ctrl = PDGravity(PDGravityGains(*rng.uniform(0.01, 500.0, size=2)), model)
        g = pd_block(ctrl.name, ctrl.params, model)
        q, qd = rng.normal(size=2) * 3.0, rng.normal(size=2) * 10.0 ** rng.uniform(-3, 1, 2)
        ref = ReferenceSample(float(rng.normal() * 0.1), float(rng.normal() * 0.1), 0.0)
        sig = np.empty(kp.N_SIGNALS)
        u = kp.pd_step(g, q, qd, ref.position, ref.velocity, sig)
        u_ref = ctrl.step(MeasuredState(0.0, q, qd), ref, 5e-4)
        got.append([u, *sig])
        want.append([u_ref, *(ctrl.signals()[n] for n in kp.SIGNALS)])
    _assert_bitwise(f'pd_step {model_name} (u, signals)', got, want)


# -- backstepping -------------------------------------------------------------------------------
def test_backstepping_bitwise() -> None:
    rng = np.random.default_rng(8)
    got, want = [], []
    for k in range(N_RANDOM):
        n = int(rng.integers(1, 5))
        theta = (0.0, 2.0 / 3.0, float(rng.uniform(0.0, 3.0)))[k % 3]
        g = tuple(10.0 ** rng.uniform(-1.0, 1.5, size=n))
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-3.0, 0.0, size=n)
        x_d = float(rng.normal() * 0.01)
        alpha, zeta = backstepping_law(x, x_d, g, theta)
        z = np.empty(n)
        a = kb.backstepping_law(x, x_d, np.array(g), theta, z)
        got.append([a, *z])
        want.append([alpha, *zeta])
        sig = np.empty(n + 1)
        b = backstepping_block(BacksteppingGains(g=g, theta=theta))
        assert kb.backstepping_step(b, x, x_d, sig) == a and list(sig) == [*z, a]
    _assert_bitwise('backstepping_law (alpha, zeta)',
                    [v for row in got for v in row], [v for row in want for v in row])


# -- the whole law: control_step vs ControlLaw.compute -----------------------------------------
#: (scenario, controller or None for the file's, inverse or None, extra controller values)
CASES = [
    ('pmsm', None, None, {}),                                   # AFRC + smooth (C4)
    ('pmsm', None, 'none', {}),                                 # C1
    ('pmsm', None, 'nonsmooth', {}),                            # C2
    ('pmsm', 'arc', None, {}),                                  # C3
    ('pmsm', None, None, {'gains.robust_gain_limit': 0.0}),     # printed law: projection
    ('pmsm', None, 'nonsmooth', {'gains.effort_limit': 2.0}),   # |u| clipped at times
    ('cart_pendulum', None, None, {}),                          # PDDZ + nonsmooth
    ('cart_pendulum', 'pd_gravity', 'none', {}),
    ('furuta', None, None, {}),
    ('furuta', 'pd_gravity', 'smooth', {}),
    ('delay_example_1', None, None, {}),                        # backstepping
    ('delay_example_2', None, None, {}),
]


def _sections(scenario: str, controller: str | None, inverse: str | None,
              extra: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    sec = load_scenario(scenario)
    ctrl = sec['controller']
    if controller is not None:
        select_controller(ctrl, controller)
    if inverse is not None:
        ctrl['inverse'] = inverse
    ctrl.update(extra)
    return sec['plant'], ctrl


def _compare_law(name: str, law: Any, rows: list[tuple[float, np.ndarray, np.ndarray]],
                 dt: float, exact: bool = False) -> np.ndarray:
    """Feed the same measured states to ``law`` and to ``control_step``; returns the Python
    outputs (rows of ``output_names(law)``)."""
    cc, cs = pack_control(law)
    out = new_output(cc)
    names = output_names(law)
    got, want = [], []
    for t, pos, vel in rows:
        o = law.compute(t, pos, vel, dt)
        status = kc.control_step(cc, cs, t, pos, vel, dt, out)
        finite = math.isfinite(o.effort) and math.isfinite(o.voltage)
        assert (status == kc.STATUS_OK) == finite, (name, t, status)
        want.append([o.voltage, o.effort, o.reference.position, o.reference.velocity, o.error,
                     *(o.signals[n] for n in names[kc.OUT_HEADER:])])
        got.append(out.copy())
    got_a, want_a = np.asarray(got), np.asarray(want)
    adaptive = law.controller.name in ('arc', 'afrc') and not exact
    smooth = law.inverse == 'smooth' and not exact
    for i, n in enumerate(names):
        if adaptive and n in ('voltage', 'effort', 'lambda_hat', 'u_f', 'u_r'):
            # np.exp in fuzzy_basis (and np.arctan for a smooth voltage); u sums terms that
            # may cancel, so u and the voltage are relative to the terms' magnitude.
            scale = None
            if n in ('voltage', 'effort'):
                terms = np.maximum(_adaptive_terms(want_a[:, kc.OUT_HEADER:]),
                                   np.abs(want_a[:, 1]))
                est = law.estimate
                scale = (terms / min(est.m_p, est.m_n) + abs(est.b_p) + abs(est.b_n)
                         if n == 'voltage' else terms)
            _assert_ulp(f'{name} {n}', got_a[:, i], want_a[:, i], scale)
        elif smooth and n == 'voltage':
            _assert_ulp(f'{name} {n}', got_a[:, i], want_a[:, i])     # np.arctan
        else:
            _assert_bitwise(f'{name} {n}', got_a[:, i], want_a[:, i])
    return want_a


def _case_id(case: tuple[str, str | None, str | None, dict[str, Any]]) -> str:
    extra = ','.join(f'{k.removeprefix("gains.")}={v}' for k, v in case[3].items())
    return '-'.join(str(v) for v in case[:3] if v is not None) + (f'-{extra}' if extra else '')


@pytest.mark.parametrize('case', CASES, ids=_case_id)
def test_control_step_closed_loop(case: tuple[str, str | None, str | None, dict[str, Any]],
                                  ) -> None:
    plant, ctrl = _sections(*case)
    trace = simulate(plant, ctrl, 0.5)
    dt = build_plant(plant)[1].dt
    law, _ = build_control_law(ctrl)
    rows = list(zip(trace.t.tolist(), trace.position, trace.velocity))
    name = f'{case[0]} {law.controller.name}+{law.inverse}'
    if case[3]:
        name += f' ({_case_id(case).split("-")[-1]})'
    want = _compare_law(f'closed loop {name}', law, rows, dt)
    # The replay is the run itself: the fresh Python law gives the trace's efforts again.
    assert _same(want[:, 1], trace.effort).all()
    if 'gains.effort_limit' in case[3]:
        assert np.any(np.abs(want[:, 1]) == case[3]['gains.effort_limit'])


@pytest.mark.parametrize('scenario', ['pmsm', 'cart_pendulum', 'delay_example_2'])
def test_control_step_random_states(scenario: str) -> None:
    rng = np.random.default_rng(9)
    _, ctrl = _sections(scenario, None, None, {})
    law, _ = build_control_law(ctrl)
    nj = len(law.controller.model.joint_names)
    rows = [(float(rng.uniform(0.0, 10.0)), rng.normal(size=nj) * 10.0 ** rng.uniform(-3, 0),
             rng.normal(size=nj) * 10.0 ** rng.uniform(-3, 1)) for _ in range(N_RANDOM)]
    _compare_law(f'control_step {scenario} (random states)', law, rows, 5e-4)


def test_status_codes_never_raise() -> None:
    law, _ = build_control_law(load_scenario('pmsm')['controller'])
    cc, cs = pack_control(law)
    out = new_output(cc)
    pos, vel = np.zeros(1), np.zeros(1)
    assert kc.control_step(cc, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_OK
    status = kc.control_step(cc, cs, 0.0, np.array([np.nan]), vel, 5e-4, out)
    assert status == kc.STATUS_EFFORT | kc.STATUS_STATE
    reset_state(cc, cs)
    assert list(cs[:4]) == [*law.controller.params.theta_0, law.controller.params.lambda_0]
    assert kc.control_step(cc, cs, 0.0, np.zeros(0), vel, 5e-4, out) == kc.STATUS_LAYOUT
    assert kc.control_step(cc, cs, 0.0, pos, vel, 5e-4, out[:3]) == kc.STATUS_LAYOUT
    bad = cc.copy()
    bad[kc.CC_CONTROLLER] = 99
    assert kc.control_step(bad, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_LAYOUT
    bad = cc.copy()
    bad[kc.CC_INVERSE] = 3
    assert kc.control_step(bad, cs, 0.0, pos, vel, 5e-4, out) == kc.STATUS_LAYOUT
    # A non-finite effort of a stateless law: nonsmooth maps NaN to 0 V, the status says so.
    law, _ = build_control_law(load_scenario('delay_example_1')['controller'])
    cc, cs = pack_control(law)
    out = new_output(cc)
    status = kc.control_step(cc, cs, 0.0, np.array([np.nan, 0.0]), np.zeros(2), 5e-4, out)
    assert status == kc.STATUS_EFFORT and out[kc.O_VOLTAGE] == 0.0


@pytest.mark.perf
def test_control_step_per_call_cost() -> None:
    law, _ = build_control_law(load_scenario('pmsm')['controller'])
    cc, cs = pack_control(law)
    out = new_output(cc)
    pos, vel = np.array([0.1]), np.array([0.2])
    kc.control_step(cc, cs, 0.3, pos, vel, 5e-4, out)
    n = 20000
    best = min(timeit.repeat(lambda: kc.control_step(cc, cs, 0.3, pos, vel, 5e-4, out),
                             number=n, repeat=7)) / n
    print(f'\n  control_step (afrc + smooth) from Python: {best * 1e6:.2f} us per call', end='')
    assert best < 1.5e-6
