"""The recorder node's parameters (:mod:`dz_control.ros.record_node`): what each means, as
``ros2 param describe`` shows it, and their declaration with the checks."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from dz_plant.errors import ParameterError

__all__ = ['declare_recorder_parameters']

#: What ``ros2 param describe`` shows for each recorder parameter (words, then the unit in
#: brackets; ``[unitless]`` for names and flags). The checks are in
#: :func:`declare_recorder_parameters`.
_DESCRIPTIONS: dict[str, str] = {
    'topics': 'topics to record: names, or name:pkg/msg/Type; a name without a type is '
              'recorded once graph discovery finds its type [unitless]',
    'output_dir': 'parent directory of the bag [unitless]',
    'bag_name': "bag directory name inside output_dir; '' = recording-<UTC time> [unitless]",
    'param_files': "parameter files embedded in the bag's custom_data; [''] = none [unitless]",
    'periodic_topics': 'topics whose header stamps are checked for gaps at rate_hz [unitless]',
    'rate_hz': 'expected rate of the periodic topics for the stamp-gap check; 0 = the period '
               'of their first two stamps [Hz]',
    'queue_depth': 'depth of each subscription queue, > 0 [messages]',
    'chunk_interval_s': 'log time after which an MCAP chunk is closed and flushed, > 0 [s]',
    'chunk_size': 'MCAP chunk size at which a chunk is closed, > 0 [bytes]',
    'compression': 'chunk compression: zstd, lz4 or none [unitless]',
    'split_duration_s': 'start a new bag file after this much log time; 0 = no split [s]',
    'split_size_mb': 'start a new bag file at this size; 0 = no split [MB, 1e6 bytes]',
    'duration_s': 'dz-record: stop after this much wall time; 0 = until a signal [s]',
    'drain_max': 'messages taken per callback beyond the first; 0 = one per callback '
                 '[messages]',
    'record_from_reset': "record each periodic topic from its first message after the plant's "
                         "~/reset (dz-run's realtime sample 0) [unitless]",
}


def declare_recorder_parameters(node: Node, topics: Sequence[str],
                                periodic: Sequence[str]) -> dict[str, Any]:
    """Declare the recorder's parameters on ``node`` (read-only: read once, when the bag is
    opened) and return their checked values.

    Args:
        node: The recorder node.
        topics: The default ``topics``.
        periodic: The default ``periodic_topics``.

    Raises:
        ParameterError: a value of the wrong type or out of range; the message names it.
    """
    defaults: dict[str, Any] = {
        'topics': list(topics), 'output_dir': 'bags', 'bag_name': '',
        'param_files': [''], 'periodic_topics': list(periodic), 'rate_hz': 2000.0,
        'queue_depth': 10000, 'chunk_interval_s': 0.5, 'chunk_size': 1024 * 1024,
        'compression': 'zstd', 'split_duration_s': 0.0, 'split_size_mb': 0.0,
        'duration_s': 0.0, 'drain_max': 256, 'record_from_reset': False,
    }
    out: dict[str, Any] = {}
    for name, default in defaults.items():
        # Numbers are dynamically typed so that 'rate_hz:=2000' (an integer) is accepted.
        # Every value is read once, when the bag is opened (read_only).
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        value = node.declare_parameter(name, default, ParameterDescriptor(
            description=_DESCRIPTIONS[name], read_only=True,
            dynamic_typing=numeric)).value
        if numeric:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{name} must be a number, got {value!r}')
            value = type(default)(value)
        elif type(value) is not type(default):
            raise ParameterError(f'{name} must be a {type(default).__name__}, got {value!r}')
        out[name] = value
    # An empty string list cannot be typed by a default; [''] stands for "none".
    out['param_files'] = [f for f in out['param_files'] if f]
    for key in ('rate_hz', 'split_duration_s', 'split_size_mb', 'duration_s'):
        if out[key] < 0:
            raise ParameterError(f'{key} must be >= 0, got {out[key]}')
    if out['drain_max'] < 0:
        raise ParameterError(f"drain_max must be >= 0, got {out['drain_max']}")
    for key in ('queue_depth', 'chunk_size', 'chunk_interval_s'):
        if out[key] <= 0:
            raise ParameterError(f'{key} must be > 0, got {out[key]}')
    if out['compression'] not in ('zstd', 'lz4', 'none'):
        raise ParameterError(f"compression must be zstd, lz4 or none, got "
                             f"{out['compression']!r}")
    if not out['topics']:
        raise ParameterError('topics must name at least one topic')
    return out
