"""Errors raised by the control, identification and analysis core."""
from __future__ import annotations

from dz_plant.errors import ParameterError

__all__ = ['DzControlError', 'IdentificationError', 'ParameterError', 'RunError']


class DzControlError(Exception):
    """Base class of dz_control errors."""


class IdentificationError(DzControlError):
    """The data cannot support a dead-zone fit; the message says what to change."""


class RunError(DzControlError):
    """A closed-loop run failed (a node did not come up, the loop stopped answering...)."""
