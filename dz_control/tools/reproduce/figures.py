"""The PNG figures of the reproduction report (matplotlib, imported only when plotting).

:func:`run_figures` moves dz-analyze's figures of recorded runs
(:func:`dz_control.plots.plot_runs`) into the report directory; :func:`plot_curves` draws the
two it has no function for (RMSE against the estimate error, the paper 001 norms).
"""
from __future__ import annotations

import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.plots import plot_runs
from dz_control.tools.reproduce.robustness import DELTAS, GRIDS, ROBUST_CASES

__all__ = ['plot_curves', 'run_figures']


def plot_curves(rob: Mapping[str, Any], delay: Mapping[str, Any], out: Path) -> list[str]:
    """Two figures dz-analyze has no function for: RMSE vs estimate error, delay norms.

    Args:
        rob: ``results.json``'s ``robustness``.
        delay: :func:`~dz_control.tools.reproduce.robustness.delay_offline` per example.
        out: Report directory.

    Returns:
        The file names written into ``out``: ``robustness.png``, ``delay_norms.png``.
    """
    # Optional and heavy: imported only when plotting.
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    keys = [key for key, _ in ROBUST_CASES]
    fig, axes = plt.subplots(1, len(keys), figsize=(12.0, 3.4))
    d = 100.0 * np.asarray(DELTAS)
    for ax, key in zip(axes, keys):
        figure = 'rmse_x_last_1s' if key.startswith('table') else 'tracking_rmse'
        for grid, style in zip(GRIDS, ('o-', 's--')):
            ax.plot(d, rob[key][grid][figure], style, ms=3, lw=1.0, label=grid)
        ax.set_title(key + (' (e12, last 1 s)' if key.startswith('table') else ''), fontsize=9)
        ax.set_xlabel('estimate error (%)')
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('RMSE (rad)')
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'robustness.png', dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(delay), figsize=(10.0, 3.4))
    for ax, (key, off) in zip(np.atleast_1d(axes), delay.items()):
        ax.semilogy(off['t'], off['x_norm'], lw=1.0, label='||(x1..xn)||')
        ax.semilogy(off['t'], np.abs(off['eta']), lw=1.0, label='|eta|')
        ax.set_title(f'{key} (offline loop, same core)', fontsize=9)
        ax.set_xlabel('time (s)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / 'delay_norms.png', dpi=100)
    plt.close(fig)
    return ['robustness.png', 'delay_norms.png']


def run_figures(runs: Sequence[Any], group: str, out: Path,
                drop: Sequence[str] = ()) -> list[str]:
    """dz-analyze's figures (:func:`~dz_control.plots.plot_runs`) of ``runs`` into ``out``.

    Args:
        runs: :class:`~dz_control.analysis.RunData` of the bags.
        group: Prefix of the comparison figure.
        out: Report directory.
        drop: Names not to keep.

    Returns:
        The file names moved into ``out``: ``<bag>_tracking.png``, ``<bag>_estimates.png`` and
        ``<group>_compare.png``, except the names in ``drop``.
    """
    tmp = Path(tempfile.mkdtemp(prefix='dz-figs-'))
    try:
        names = []
        for path in plot_runs(runs, tmp):
            name = f'{group}_compare.png' if path.name == 'compare.png' else path.name
            if name not in drop:
                shutil.move(str(path), out / name)
                names.append(name)
        return names
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
