"""Figures of recorded runs (matplotlib, Agg backend): no ROS, used by dz-analyze and reproduce."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dz_control.analysis import RunData, aligned_columns

__all__ = ['plot_runs']


def plot_runs(runs: Sequence[RunData], directory: Path) -> list[Path]:
    """PNG figures in the papers' style, one set per run plus an error comparison.

    Per run: positions with reference; tracking error; command before (u, N m) and after
    (V) the inverse; velocity-error norm; adaptive estimates (when the controller has them).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []
    plt.rcParams.update({'font.size': 9, 'axes.grid': True, 'grid.alpha': 0.3})

    def save(fig: object, name: str) -> None:
        path = directory / name
        fig.tight_layout()  # type: ignore[attr-defined]
        fig.savefig(path, dpi=120)  # type: ignore[attr-defined]
        plt.close(fig)  # type: ignore[arg-type]
        out.append(path)

    for run in runs:
        if not run.analysis_stamp.size:
            continue
        t0 = run.state_stamp[0] if run.state_stamp.size else run.analysis_stamp[0]
        ta = (run.analysis_stamp - t0) * 1e-9
        ts = (run.state_stamp - t0) * 1e-9
        joint = run.joint_names[0] if run.joint_names else 'joint'
        fig, axes = plt.subplots(4, 1, figsize=(7.0, 9.0), sharex=True)
        ax = axes[0]
        ax.plot(ta, run.signal('reference'), 'k--', lw=1.2, label=r'reference $x_d$')
        if run.position.size:
            ax.plot(ts, run.position[:, 0], 'C0', lw=1.0, label=f'position {joint}')
        ax.set_ylabel('position (rad)')
        ax.legend(loc='best')
        ax.set_title(run.name)
        axes[1].plot(ta, run.signal('error'), 'C3', lw=1.0, label='tracking error $e$')
        axes[1].set_ylabel('error (rad)')
        axes[1].legend(loc='best')
        ax = axes[2]
        ax.plot(ta, run.signal('effort_desired'), 'C2', lw=1.0, label='u before inverse')
        ax.set_ylabel('u (N m)')
        ax2 = ax.twinx()
        ax2.plot(ta, run.signal('voltage'), 'C1', lw=0.8, alpha=0.8, label='V after inverse')
        ax2.set_ylabel('V (V)')
        lines = ax.get_lines() + ax2.get_lines()
        ax.legend(lines, [ln.get_label() for ln in lines], loc='best')
        ax = axes[3]
        if run.velocity.size and run.signal('reference_velocity').size:
            cols, data = aligned_columns(run)
            if 'reference_velocity' in cols:
                ev = data[:, cols.index(f'velocity_{run.joint_names[0] or 0}')] - \
                    data[:, cols.index('reference_velocity')]
                ax.plot(data[:, 0], np.abs(ev), 'C4', lw=1.0,
                        label=r'$\|\dot{x} - \dot{x}_d\|$')
        ax.set_ylabel('velocity error (rad/s)')
        ax.set_xlabel('time (s)')
        ax.legend(loc='best')
        save(fig, f'{run.name}_tracking.png')

        est = [n for n in run.signal_names if n.startswith(('theta_hat', 'lambda_hat'))]
        if est:
            fig, axes = plt.subplots(len(est), 1, figsize=(7.0, 1.8 * len(est) + 0.6),
                                     sharex=True, squeeze=False)
            for ax, name in zip(axes[:, 0], est):
                ax.plot(ta, run.signal(name), lw=1.0, label=name)
                ax.set_ylabel(name)
                ax.legend(loc='best')
            axes[-1, 0].set_xlabel('time (s)')
            axes[0, 0].set_title(f'{run.name}: adaptive estimates')
            save(fig, f'{run.name}_estimates.png')

    if len(runs) > 1:
        fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.5), sharex=True)
        for run in runs:
            if not run.analysis_stamp.size:
                continue
            ta = (run.analysis_stamp - run.analysis_stamp[0]) * 1e-9
            axes[0].plot(ta, run.signal('error'), lw=1.0, label=run.name)
            axes[1].plot(ta, run.signal('voltage'), lw=0.8, label=run.name)
        axes[0].set_ylabel('tracking error (rad)')
        axes[1].set_ylabel('command V (V)')
        axes[1].set_xlabel('time (s)')
        for ax in axes:
            ax.legend(loc='best')
        save(fig, 'compare.png')
    return out
