"""Fixtures for launch-free integration tests: ``context`` and ``spin_until`` live in
``test/conftest.py`` (shared with the unit tests that start nodes)."""
from __future__ import annotations

from ..conftest import realtime_host_or_skip, spin_until

__all__ = ['realtime_host_or_skip', 'spin_until']
