"""Errors raised by the plant core and node."""
from __future__ import annotations

__all__ = ['DzPlantError', 'ParameterError', 'CommandError']


class DzPlantError(Exception):
    """Base class of all dz_plant errors."""


class ParameterError(DzPlantError, ValueError):
    """A parameter is missing, of the wrong type or out of range; the message names it."""


class CommandError(DzPlantError, ValueError):
    """A drive command is malformed (wrong length, unknown joint, NaN/Inf) and was rejected."""
