"""Rosbag2 bags with MCAP storage: writing, reading, and recovery of truncated files.

No rclpy import: the recorder node hands serialized CDR bytes to :class:`BagWriter`, the analysis
reads them back with :class:`BagReader`, and both run offline.

Layout of a bag directory ``<bag>/``: ``metadata.yaml`` and ``<bag>_0.mcap`` (``_1``, ``_2``...
when split by duration or size).

Modules, one concern each:

* :mod:`~dz_control.bag.common`: typestore, QoS records and their YAML form, header stamps,
  constants;
* :mod:`~dz_control.bag.writer`: :class:`BagWriter` (and why the ``mcap`` library);
* :mod:`~dz_control.bag.report`: :class:`BagReport`, :class:`FileReport`, what was lost;
* :mod:`~dz_control.bag.reader`: :class:`BagReader`, :class:`BagMessage`, intact or truncated;
* :mod:`~dz_control.bag.recover`: :func:`recover_bag`.

Errors (:mod:`dz_control.errors`): :class:`BagError` when a bag cannot be written (exit code 1),
:class:`BagReadError`, a subclass, when a bag given as input cannot be read (exit code 2).
"""
from __future__ import annotations

from dz_control.bag.common import (DEFAULT_CHUNK_INTERVAL_S, DEFAULT_CHUNK_SIZE, METADATA_VERSION,
                                   default_qos, header_stamp_ns, typestore)
from dz_control.bag.reader import BagMessage, BagReader
from dz_control.bag.recover import RECOVERY_KEY, recover_bag
from dz_control.bag.report import BagReport, FileReport
from dz_control.bag.writer import BagWriter
from dz_control.errors import BagError, BagReadError

__all__ = [
    'BagError', 'BagMessage', 'BagReadError', 'BagReader', 'BagReport', 'BagWriter',
    'DEFAULT_CHUNK_INTERVAL_S', 'DEFAULT_CHUNK_SIZE', 'FileReport', 'METADATA_VERSION',
    'RECOVERY_KEY', 'default_qos', 'header_stamp_ns', 'recover_bag', 'typestore',
]
