"""``dz-bench``: speed figures of the loop, the recorder and the offline core.

:mod:`~dz_control.tools.bench.cli` runs the ROS figures (realtime, lockstep, recording) and
prints the table; :mod:`~dz_control.tools.bench.offline` times the pure core without ROS.
"""
from __future__ import annotations

from dz_control.tools.bench.cli import main

__all__ = ['main']
