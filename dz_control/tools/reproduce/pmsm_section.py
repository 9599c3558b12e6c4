"""The report section of paper 002: C1-C4 and C4 with the identified dead-zone on the PMSM.

:func:`pmsm_section` returns the Markdown lines and the verdicts of the paper's claims, with
the rules stated in the text.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dz_control.metrics import HF_WINDOW_S, JUMP_V
from dz_control.tools.reproduce.cases import ESTIMATES, Case, case_sections
from dz_control.tools.reproduce.markdown import NOTES, gains_text, pct, yaml_notes

__all__ = ['pmsm_section']


def pmsm_section(res: dict[str, Any], extra: dict[str, Any], ident: dict[str, Any],
                 figs: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The paper 002 section: setup, C1-C4 tables, identified dead-zone, k_dz table, verdicts.

    Args:
        res: ``results.json``'s content, with ``robustness`` (for the C4 ``k_dz`` grid).
        extra: Supplementary figures per case name (``pmsm_C1``...).
        ident: The identification: ``fit``, ``ci``, ``truth`` (N m/V, V), ``wall_s`` (s).
        figs: Figure file names to show.

    Returns:
        The Markdown lines and the verdict per claim (``all_track``, ``c4_best``,
        ``c4_vs_c3``, ``c2_chatters``, ``c2_noisy``).
    """
    p = res['pmsm']
    order = ('C1', 'C2', 'C3', 'C4', 'C4_identified')
    law = {'C1': 'AFRC, no compensation', 'C2': 'AFRC + non-smooth inverse',
           'C3': 'ARC + smooth inverse', 'C4': 'AFRC + smooth inverse',
           'C4_identified': 'C4, identified dead-zone'}
    best = min(('C1', 'C2', 'C3', 'C4'), key=lambda c: p[c]['rmse'])
    margin = min(p[c]['rmse'] for c in ('C1', 'C2', 'C3')) / p['C4']['rmse'] - 1.0
    c3_gain = 1.0 - p['C4']['rmse'] / p['C3']['rmse']
    ex2, ex4 = extra['pmsm_C2'], extra['pmsm_C4']
    chat = p['C2']['chattering'] / p['C4']['chattering']
    jump = ex2['jumps_per_s'] / ex4['jumps_per_s']
    hf = ex2['hf_rms_command_mV'] / ex4['hf_rms_command_mV']
    track_all = max(p[c]['max_error'] for c in order) < 1e-3
    noisy = ex2['hf_rms_error_urad'] / ex4['hf_rms_error_urad']
    verdicts = {
        'all_track': 'HOLDS' if track_all else 'DOES NOT HOLD',
        'c4_best': ('HOLDS' if margin >= 0.1 else 'HOLDS PARTLY') if best == 'C4'
        else 'DOES NOT HOLD',
        'c4_vs_c3': 'HOLDS' if c3_gain >= 0.2 else ('HOLDS PARTLY' if c3_gain > 0.0
                                                   else 'DOES NOT HOLD'),
        'c2_chatters': 'HOLDS' if min(chat, jump, hf) >= 1.5 else (
            'HOLDS PARTLY' if max(chat, jump, hf) >= 1.5 else 'DOES NOT HOLD'),
        'c2_noisy': 'HOLDS' if noisy >= 1.5 else ('HOLDS PARTLY' if noisy > 1.1
                                                  else 'DOES NOT HOLD'),
    }
    kdz = res['robustness']['C4']['k_dz']
    cfg = case_sections(Case('pmsm', 'C4', 'pmsm'))['controller']
    k_nom = float(cfg['k_dz'])
    fit = ident['fit']
    lines = [
        '## Paper 002: AFRC of a PMSM with smooth-inverse dead-zone compensation (C1-C4)', '',
        '**Setup.** `config/pmsm.yaml`: the paper\'s plant (J, B, identified dead-zone) with our '
        'friction, cogging and disturbance, the rig\'s sensors (16-bit DAC, 2^23-count encoder, '
        'velocity by differencing), x_d of section 4.3, 10 s at 2 kHz in lockstep through the '
        'nodes, recorded. C1 = AFRC + no compensation, C2 = AFRC + non-smooth inverse, C3 = ARC '
        '+ smooth inverse, C4 = AFRC + smooth inverse, all with the same file\'s gains: '
        f'{gains_text({"controller": cfg})}; k_dz = {k_nom:g}. C4_identified: the '
        'identification node first runs the blocked-rotor staircase on the plant node '
        '(lockstep), fits the dead-zone, and C4 runs with the fitted estimates instead of the '
        'paper\'s values. `rmse` = eq. 27 of '
        'the tracking error (rad), `max_error` (rad), `tv_command` = sum |dV| of the sent '
        'voltage (V), `chattering` = sign changes of dV per second (1/s), as '
        '`dz_control.metrics` defines them.', '',
        '**Choices where the paper is silent** (quoted from `config/pmsm.yaml`):', '',
        *yaml_notes('pmsm', NOTES['pmsm']), '',
        '| case | law | rmse (rad) | max_error (rad) | tv_command (V) | chattering (1/s) |',
        '|---|---|---|---|---|---|',
        *[f'| {c} | {law[c]} | {p[c]["rmse"]:.4e} | {p[c]["max_error"]:.4e} | '
          f'{p[c]["tv_command"]:.2f} | {p[c]["chattering"]:.1f} |' for c in order],
        '| paper 002 | | no number published: "all track well, C4 best, C4 much better than '
        'C3" (Fig. 6) | | "C2 chatters near u = 0, C4 smooth" (Figs. 7-8) | |', '',
        'Supplementary command and error figures (same runs, defined in '
        '`dz_control/metrics.py`): `jumps/s` = samples with |dV| > '
        f'{1e3 * JUMP_V:g} mV per second (a third of the non-smooth inverse\'s jump across the '
        'band, 145 mV); HF RMS = RMS of the signal minus its '
        f'{1e3 * HF_WINDOW_S:g} ms moving average; u sign changes/s = how often the demand '
        'crosses zero (each crossing is a band jump for an inverse).', '',
        '| case | jumps/s | HF RMS of V (mV) | HF RMS of e (urad) | u sign changes/s | '
        'max abs dV (V) |', '|---|---|---|---|---|---|',
        *[f'| {c} | {extra["pmsm_" + c]["jumps_per_s"]:.1f} | '
          f'{extra["pmsm_" + c]["hf_rms_command_mV"]:.2f} | '
          f'{extra["pmsm_" + c]["hf_rms_error_urad"]:.3f} | '
          f'{extra["pmsm_" + c]["u_sign_changes_per_s"]:.1f} | '
          f'{extra["pmsm_" + c]["max_abs_dv"]:.3f} |' for c in order], '',
        'Identified dead-zone (blocked rotor, identification node, '
        f'{ident["wall_s"]:.1f} s wall) against the truth (the paper\'s values):', '',
        '| | m_p (N m/V) | b_p (V) | m_n (N m/V) | b_n (V) |', '|---|---|---|---|---|',
        '| truth | ' + ' | '.join(f'{ident["truth"][k]:.5g}' for k in ESTIMATES) + ' |',
        '| fit | ' + ' | '.join(f'{fit[k]:.5g}' for k in ESTIMATES) + ' |',
        '| 95 % CI | ' + ' | '.join(f'[{ident["ci"][k][0]:.5g}, {ident["ci"][k][1]:.5g}]'
                                     for k in ESTIMATES) + ' |', '',
        'Smooth-inverse shape gain (C4 offline, batch engine, exact estimates):', '',
        '| k_dz (1/(N m)) | ' + ' | '.join(f'{k:g}' for k in kdz['k_dz']) + ' |',
        '|---|' + '---|' * len(kdz['k_dz']),
        '| rmse (rad) | ' + ' | '.join(f'{x:.3e}' for x in kdz['tracking_rmse']) + ' |',
        '| chattering (1/s) | ' + ' | '.join(f'{x:.0f}' for x in kdz['chattering']) + ' |',
        '| jumps/s | ' + ' | '.join(f'{x:.1f}' for x in kdz['jumps_per_s']) + ' |',
        '| HF RMS of V (mV) | ' + ' | '.join(f'{x:.2f}' for x in kdz['hf_rms_command_mV'])
        + ' |', '',
        *[f'![{f}]({f})' for f in figs], '',
        'Verdict rules: "all track well" holds for a max error below 1 mrad; "C4 tracks best" '
        'HOLDS when C4 has the lowest rmse by >= 10 %, HOLDS PARTLY when lowest by less (a '
        'margin the unpublished friction and noise could flip); "much better than C3" HOLDS '
        'for >= 20 % lower rmse, PARTLY for lower; "C2 chatters, C4 smooth" HOLDS when C2/C4 '
        '>= 1.5 on all three of the chattering index, jumps/s and HF RMS of V, PARTLY on some; '
        '"C2\'s tracking error is noisy" HOLDS when C2/C4 >= 1.5 on the HF RMS of e, PARTLY '
        'above 1.1.',
        '',
        '| claim (paper 002) | ours | verdict |', '|---|---|---|',
        f'| all four track well | max error <= {max(p[c]["max_error"] for c in order):.2e} rad '
        f'(x_d spans 0.27 +- 0.27 rad) | {verdicts["all_track"]} |',
        f'| C4 tracks best | lowest rmse: {best}; the best of C1-C3 is {100 * margin:+.1f} % '
        f'above C4 | {verdicts["c4_best"]} |',
        f'| C4 much better than C3 (fuzzy term) | C4 rmse {100 * c3_gain:.1f} % below C3 | '
        f'{verdicts["c4_vs_c3"]} |',
        f'| C2\'s voltage chatters near u = 0, C4\'s is smooth | C2/C4: chattering index '
        f'{chat:.3f}, jumps/s {jump:.3f}, HF RMS {hf:.3f} | {verdicts["c2_chatters"]} |',
        f'| C2\'s tracking error is very noisy (Remark 1) | C2/C4 HF RMS of e {noisy:.3f} | '
        f'{verdicts["c2_noisy"]} |', '',
        f'**Verdict.** All four track well (max error {max(p[c]["max_error"] for c in order):.1e}'
        ' rad). '
        + (f'C4 has the lowest RMSE, but only by {100 * margin:.1f} % over the next best, and '
           f'{100 * c3_gain:.1f} % over C3, not the "much better" of the paper. '
           if best == 'C4' else f'C4 is not the best: {best} is. ')
        + f'The "C2 chatters, C4 is smooth" claim does not separate in our emulation: the '
        f'chattering index as defined is {p["C2"]["chattering"]:.0f}/s for C2 and '
        f'{p["C4"]["chattering"]:.0f}/s for C4 (every case is near '
        f'{min(p[c]["chattering"] for c in order):.0f}-'
        f'{max(p[c]["chattering"] for c in order):.0f}/s: it counts the direction changes '
        'that encoder quantization, differenced into the velocity and amplified by k_z = 1000, '
        'causes on every command). The additional metrics do not separate them either: C2 '
        f'makes {ex2["jumps_per_s"]:.1f} jumps > {1e3 * JUMP_V:g} mV per second and C4 '
        f'{ex4["jumps_per_s"]:.1f}, with HF RMS {ex2["hf_rms_command_mV"]:.1f} vs '
        f'{ex4["hf_rms_command_mV"]:.1f} mV. The reason is measured, not assumed: the demand u '
        f'crosses zero {ex4["u_sign_changes_per_s"]:.0f} times per second in C4 (noise-driven), '
        f'and at k_dz = {k_nom:g} the smooth inverse\'s transition (about 1/k_dz = '
        f'{1.0 / k_nom:.2g} N m wide) is narrower than that noise, so it jumps across the band '
        'like the non-smooth one. The k_dz table shows whether another k_dz would help: '
        + _kdz_sentence(kdz, k_nom, ex2['jumps_per_s'])
        + (' C2\'s tracking error is not noisier than C4\'s either (HF RMS of e '
           f'{ex2["hf_rms_error_urad"]:.2f} vs {ex4["hf_rms_error_urad"]:.2f} urad), against '
           'Remark 1.' if verdicts['c2_noisy'] != 'HOLDS' else '')
        + ' Our C4 with the identified dead-zone tracks within '
        + f'{pct(p["C4_identified"]["rmse"], p["C4"]["rmse"])} of C4 with the paper\'s values '
        '(the fit is within 0.1 % of the truth). Unlike every other figure of this report, '
        'C4_identified is reproducible to about 1e-4 relative, not bit for bit: the '
        'identification node starts its staircase when the plant\'s lock-rotor service answers, '
        'a wall-clock event, so the sweep\'s alignment to the samples, and the fit in its sixth '
        'digit, vary from run to run.',
        '']
    return lines, verdicts


def _kdz_sentence(kdz: Mapping[str, Any], k_nom: float, c2_jumps: float) -> str:
    """What the C4 ``k_dz`` grid says: the fewest jumps (1/s), under-compensation, best RMSE."""
    ks = list(kdz['k_dz'])
    jumps, rm = np.asarray(kdz['jumps_per_s']), np.asarray(kdz['tracking_rmse'])
    i_nom = ks.index(k_nom) if k_nom in ks else int(np.argmin(np.abs(np.asarray(ks) - k_nom)))
    i_min, i_best = int(np.argmin(jumps)), int(np.argmin(rm))
    smoother = jumps[i_min] <= c2_jumps / 1.5
    text = (f'over k_dz = {ks[0]:g}..{ks[-1]:g} the fewest jumps are {jumps[i_min]:.1f}/s (at '
            f'k_dz = {ks[i_min]:g}; C2: {c2_jumps:.1f}/s), so '
            + ('a smaller k_dz does make C4 smoother than C2' if smoother else
               'no k_dz makes C4 1.5x smoother than C2'))
    low = [i for i, k in enumerate(ks) if k < k_nom]
    if low:
        text += (f'; below k_dz = {k_nom:g} the band is under-compensated and the jumps rise '
                 f'(k_dz = {ks[low[0]]:g}: {jumps[low[0]]:.0f}/s, the uncompensated C1 level), '
                 'the loop fighting the band instead')
    return text + (f'. The RMSE is lowest at k_dz = {ks[i_best]:g} '
                   f'({pct(rm[i_best], rm[i_nom])} vs k_dz = {ks[i_nom]:g}).')
