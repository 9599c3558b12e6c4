"""The report sections of paper 000 (Tables 1 and 2, the pendulums) and paper 001 (examples 1, 2).

Each section function returns its Markdown lines and its verdicts (HOLDS, HOLDS PARTLY, DOES
NOT HOLD, with the rule stated in the text).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from dz_control.tools.reproduce.cases import PUBLISHED, Case, case_sections
from dz_control.tools.reproduce.markdown import NOTES, gains_text, yaml_header, yaml_notes

__all__ = ['claim_ratio', 'delay_section', 'pendulum_section']


def claim_ratio(ratio: float) -> str:
    """Verdict on "PDDZ beats PD by about 2x" from the ratio PDDZ/PD of one RMSE.

    HOLDS for a ratio in [0.4, 0.6] (2x within 20 %), HOLDS PARTLY for another ratio below 1
    (better, not by 2x), DOES NOT HOLD for a ratio >= 0.95 (within 5 % or worse).
    """
    if 0.4 <= ratio <= 0.6:
        return 'HOLDS'
    if ratio < 0.95:
        return 'HOLDS PARTLY'
    return 'DOES NOT HOLD'


def pendulum_section(key: str, title: str, scenario: str, res: dict[str, Any],
                     extra: dict[str, Any], figs: Sequence[str]) -> tuple[list[str], dict]:
    """The section of one paper 000 table: setup, our RMSE next to the published, verdicts.

    Args:
        key: ``table1`` or ``table2``.
        title: Section heading.
        scenario: Its scenario name in ``config/``.
        res: ``results.json``'s content so far.
        extra: Supplementary figures per case name (``table1_PD``...).
        figs: Figure file names to show.

    Returns:
        The Markdown lines and the verdicts on ``rmse_x`` and ``rmse_u`` (:func:`claim_ratio`).
    """
    pub = PUBLISHED[key]
    ours = res[key]
    pd_sec = case_sections(Case(key, 'PD', scenario, 'pd_gravity', 'none'))
    dz_sec = case_sections(Case(key, 'PDDZ', scenario))
    r_x = ours['PDDZ']['rmse_x'] / ours['PD']['rmse_x']
    r_u = ours['PDDZ']['rmse_u'] / ours['PD']['rmse_u']
    p_x = pub['PDDZ']['rmse_x'] / pub['PD']['rmse_x']
    p_u = pub['PDDZ']['rmse_u'] / pub['PD']['rmse_u']
    ex_pd, ex_dz = extra[f'{key}_PD'], extra[f'{key}_PDDZ']
    verdict = {'rmse_x': claim_ratio(r_x), 'rmse_u': claim_ratio(r_u)}
    lines = [
        f'## {title}', '',
        f'**Setup.** `config/{scenario}.yaml`, 10 s in lockstep through the plant and controller '
        'nodes, recorded to a bag. PD with gravity compensation (`pd_gravity`, no inverse): '
        f'{gains_text(pd_sec)}. PDDZ (`pddz` + non-smooth inverse, eqs. 17-18): '
        f'{gains_text(dz_sec)}. RMSE (eq. 27) on the 2 kHz sample grid of `e12` (rad, '
        '`error` of `controller/analysis`) and of `u` (the law\'s output before the inverse, '
        '`effort_desired`, N or N m).', '',
        f'**Choices where the paper is silent** (quoted from `config/{scenario}.yaml`): '
        f'{yaml_header(scenario)}', '',
        *yaml_notes(scenario, NOTES[scenario]), '',
        '| | RMSE x, PD | RMSE u, PD | RMSE x, PDDZ | RMSE u, PDDZ | PDDZ/PD x | PDDZ/PD u |',
        '|---|---|---|---|---|---|---|',
        f'| paper 000 | {pub["PD"]["rmse_x"]:.4e} | {pub["PD"]["rmse_u"]:.4f} | '
        f'{pub["PDDZ"]["rmse_x"]:.4e} | {pub["PDDZ"]["rmse_u"]:.4f} | {p_x:.3f} | {p_u:.3f} |',
        f'| ours | {ours["PD"]["rmse_x"]:.4e} | {ours["PD"]["rmse_u"]:.4f} | '
        f'{ours["PDDZ"]["rmse_x"]:.4e} | {ours["PDDZ"]["rmse_u"]:.4f} | {r_x:.3f} | {r_u:.3f} |',
        '',
        'Supplementary (same runs): RMSE of the effort the actuator delivered, `DZ(v)` with the '
        'true dead-zone; RMSE of `e12` over the last second (the regime near the upright '
        'equilibrium where the dead-zone matters); `|e12|` at 10 s; `x11(10 s)` (not fed back).',
        '',
        '| | RMSE DZ(v) | RMSE e12, last 1 s | final abs e12 | max abs e12 | x11(10 s) |',
        '|---|---|---|---|---|---|',
        *[f'| {lab} | {ex["rmse_u_delivered"]:.4f} | {ex["rmse_x_last_1s"]:.3e} | '
          f'{ex["final_abs_x"]:.3e} | {ex["max_abs_x"]:.4f} | {ex["x11_final"]:.2f} |'
          for lab, ex in (('PD', ex_pd), ('PDDZ', ex_dz))], '',
        *[f'![{f}]({f})' for f in figs], '',
        '| claim (paper 000) | paper | ours | verdict |', '|---|---|---|---|',
        f'| PDDZ beats PD on RMSE x by about 2x | {p_x:.3f} | {r_x:.3f} | '
        f'{verdict["rmse_x"]} |',
        f'| PDDZ beats PD on RMSE u by about 2x | {p_u:.3f} | {r_u:.3f} | '
        f'{verdict["rmse_u"]} |', '']
    last = ex_dz['rmse_x_last_1s'] / ex_pd['rmse_x_last_1s']
    # The decay time constant an exponential e0 exp(-t/tau) needs for the published RMSE.
    tau_pub = 2.0 * 10.0 * pub['PD']['rmse_x'] ** 2 / ex_pd['max_abs_x'] ** 2
    lines += [
        f'**Verdict.** On the control effort the claim {verdict["rmse_u"].lower()}: PDDZ\'s RMSE '
        f'u is {r_u:.2f} of PD\'s (paper: {p_u:.2f}), consistent with the halved K_p acting on '
        f'the same transient. On the angle it {verdict["rmse_x"].lower()}: RMSE e12 is '
        f'{r_x:.2f} of PD\'s (paper: {p_x:.2f}). Our RMSE x is '
        f'{ours["PD"]["rmse_x"] / pub["PD"]["rmse_x"]:.0f}x the published value for both laws: '
        'eq. 27 over 10 s is dominated by the initial 0.1 rad tilt, which both laws remove at a '
        'similar rate (same K_d). The paper\'s figures start near 0.1 rad too, but a published '
        f'RMSE of {pub["PD"]["rmse_x"]:.1e} rad over 10 s would need that error to decay with a '
        f'time constant of {1e3 * tau_pub:.2g} ms (2 T RMSE^2 / e0^2), which no PD with these '
        'gains does; we could not find the initial state, horizon or normalization that gives '
        'the published values, so we report ours as computed. Where the dead-zone acts, near '
        f'the equilibrium, PDDZ is far better: over the last second its RMSE e12 is {last:.3f} '
        f'of PD\'s ({ex_dz["rmse_x_last_1s"]:.1e} vs {ex_pd["rmse_x_last_1s"]:.1e} rad), PD, '
        f'without an inverse, still oscillating by up to {1e3 * ex_pd["max_abs_x_last_1s"]:.2g} '
        f'mrad there (PDDZ {1e3 * ex_dz["max_abs_x_last_1s"]:.2g} mrad). So the compensation '
        'works as the paper says, but its 2x on the RMSE of eq. 27 over 10 s is not reproduced.',
        '']
    return lines, verdict


def delay_section(key: str, title: str, res: dict[str, Any], extra: dict[str, Any],
                  figs: Sequence[str]) -> tuple[list[str], str]:
    """The section of one paper 001 example: setup, norms, verdict on boundedness.

    Args:
        key: ``delay_example_1`` or ``delay_example_2`` (also the scenario name).
        title: Section heading.
        res: ``results.json``'s content so far.
        extra: Supplementary figures per case name, with ``<key>_offline`` (the offline loop).
        figs: Figure file names to show.

    Returns:
        The Markdown lines and the verdict.
    """
    ours = res[key]
    ex = extra[key]
    off = extra[f'{key}_offline']
    bounded = math.isfinite(ours['max_norm']) and ex['max_abs_v'] < ex['dac_limit_v']
    converges = ex['max_norm_last_1s'] < 0.05 * ex['initial_norm']
    verdict = 'HOLDS' if bounded and converges else (
        'HOLDS PARTLY' if bounded else 'DOES NOT HOLD')
    n = len(ex['final_state'])
    lines = [
        f'## {title}', '',
        f'**Setup.** `config/{key}.yaml`: the backstepping stabilizer with bound-based '
        'overcompensation (the non-smooth inverse with the Assumption 2 bounds), gains '
        f'{gains_text(case_sections(Case(key, "", key)))}, 10 s in lockstep through the nodes, '
        'recorded. The plant publishes x1..x' f'{n} as joint states; eta is unmeasured and '
        'internal to the plant, so **the norm reported is ||(x1..x' f'{n})||_2 of the recorded '
        'joint states** (`max_norm` over [0, 10] s, `final_norm` at t = 10 s). Eta and the '
        'full-state norm come from the offline loop of the same scenario (same core), whose x '
        f'matches the bag to {off["offline_vs_bag_max_abs_diff"]:.1e}.', '',
        f'**Choices where the paper is silent** (quoted from `config/{key}.yaml`): '
        f'{yaml_header(key)}', '',
        *yaml_notes(key, NOTES[key]), '',
        '| | max norm | final norm | initial norm | max norm, last 1 s | max abs v | '
        'max abs eta | eta(10 s) | full-state final norm |',
        '|---|---|---|---|---|---|---|---|---|',
        '| paper 001 | bounded (figures only) | "neighbourhood of zero" | | | | bounded | | |',
        f'| ours | {ours["max_norm"]:.4f} | {ours["final_norm"]:.3e} | {ex["initial_norm"]:.4f} '
        f'| {ex["max_norm_last_1s"]:.3e} | {ex["max_abs_v"]:.2f} | {off["eta_max_abs"]:.4f} | '
        f'{off["eta_final"]:.3e} | {off["full_state_final_norm"]:.3e} |', '',
        *[f'![{f}]({f})' for f in figs], '',
        '| claim (paper 001) | ours | verdict |', '|---|---|---|',
        f'| all signals bounded, states to a neighbourhood of zero | max norm '
        f'{ours["max_norm"]:.3g}, final norm {ours["final_norm"]:.2e} '
        f'({100 * ours["final_norm"] / ex["initial_norm"]:.2f} % of the initial) | {verdict} |',
        '',
        f'**Verdict.** The claim {verdict.lower()} in our emulation. Rule: bounded = every '
        'recorded state finite and the command inside the DAC range (never saturated); '
        'converging = the norm stays below 5 % of the initial norm over the whole last second. '
        'The paper publishes trajectories only, so there is no number to compare. The norm '
        f'peaks at {ours["max_norm"]:.3g} (initial {ex["initial_norm"]:.3g}; the largest '
        f'command is |v| = {ex["max_abs_v"]:.1f} of the +-{ex["dac_limit_v"]:g} range) and '
        f'ends at {ours["final_norm"]:.1e}, {100 * ours["final_norm"] / ex["initial_norm"]:.2g} '
        '% of the initial norm: a neighbourhood of zero, not zero. The overcompensation keeps '
        f'switching there (chattering index of v {ex["chattering"]:.0f}/s, command total '
        f'variation {ex["tv_command"]:.0f}), the price of compensating by the bounds.',
        '']
    return lines, verdict
