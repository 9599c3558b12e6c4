"""Test-session isolation: a unique ROS_DOMAIN_ID and localhost-only discovery.

Set before rclpy is imported anywhere, so every node of the session (and every subprocess
started from it, which inherits the environment) stays on this session's private domain.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

# Domain ids 0..101 and 215..232 are the usable ranges; pick one from the pid so that parallel
# sessions on one host do not meet.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
