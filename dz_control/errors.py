"""Errors of the control, identification, recording and analysis side.

Each class carries its exit code and label (see :mod:`dz_plant.errors`, the one mapping).
"""
from __future__ import annotations

from dz_plant.errors import (EXIT_FAILED, EXIT_PARAMETER, DzServoError, ParameterError,
                             exit_code, report_error)

__all__ = ['BagError', 'BagReadError', 'DzControlError', 'IdentificationError',
           'OutputExistsError', 'ParameterError', 'RecordingError', 'RunError', 'exit_code',
           'report_error']


class DzControlError(DzServoError):
    """Base class of dz_control errors."""


class IdentificationError(DzControlError):
    """The data cannot support a dead-zone fit; the message says what to change."""

    label = 'identification failed'


class RunError(DzControlError):
    """A closed-loop run failed (a node did not come up, the loop stopped answering...)."""

    label = 'run failed'


class BagError(DzControlError):
    """A bag cannot be written (directory exists, disk full, closed)."""

    exit_code = EXIT_FAILED
    label = 'bag error'


class BagReadError(BagError):
    """A bag given as input cannot be read (missing, not MCAP, no metadata)."""

    exit_code = EXIT_PARAMETER
    label = 'unreadable bag'


class RecordingError(DzControlError):
    """The recorder could not keep what it was asked to record (write failure, lost messages)."""

    label = 'recording failed'


class OutputExistsError(ParameterError):
    """An output file exists and ``--force`` was not given: nothing was written (exit code 2)."""

    label = 'output exists'
