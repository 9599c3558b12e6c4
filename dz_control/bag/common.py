"""What the bag writer, reader and recovery share: the typestore, QoS records and their YAML form,
header stamps, and the format constants.

No rclpy import: the recorder node hands serialized CDR bytes to the writer and the analysis reads
them back offline, so stamps are read from the CDR bytes and QoS profiles are rosbags records.
"""
from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Sequence

import yaml
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_typestore

from dz_control.errors import BagReadError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['DEFAULT_CHUNK_INTERVAL_S', 'DEFAULT_CHUNK_SIZE', 'DZ_METADATA', 'METADATA_VERSION',
           'default_qos', 'header_stamp_ns', 'parse_qos_yaml', 'qos_yaml', 'typestore']

#: Version of the ``metadata.yaml`` written (the rosbag2 Jazzy layout).
METADATA_VERSION = 9
#: Uncompressed bytes per chunk; at 2 kHz x 3 JointState topics a run produces ~0.7 MB/s.
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: A chunk is also closed when it spans this much log time (s), so a SIGKILL loses at most this
#: much (plus whatever the recorder had not yet taken from DDS).
DEFAULT_CHUNK_INTERVAL_S = 0.5
#: Name of the MCAP metadata record holding the bag's ``custom_data`` (written at open).
DZ_METADATA = 'dz_servo'

_TYPESTORE: Typestore | None = None


def typestore() -> Typestore:
    """The shared rosbags typestore for ROS 2 Jazzy (message definitions, hashes, CDR codec)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def default_qos(*, reliable: bool = True, depth: int = 100,
                transient_local: bool = False) -> Qos:
    """A rosbags QoS record (what ``metadata.yaml`` calls an offered QoS profile).

    Args:
        reliable: RELIABLE, else BEST_EFFORT.
        depth: KEEP_LAST history depth (messages).
        transient_local: TRANSIENT_LOCAL durability, else VOLATILE.

    Returns:
        The profile, with zero (= default) deadline, lifespan and liveliness lease.
    """
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def header_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp (ns) of a CDR message whose first field is a Header or a builtin_interfaces/Time.

    Reads the two 32-bit words after the 4-byte encapsulation header without deserializing, so
    the recorder can check stamps in its hot path. ``data[1]`` is 1 for little-endian CDR.

    Args:
        data: CDR bytes, encapsulation header included (at least 12 bytes).

    Returns:
        ``sec * 1e9 + nanosec`` (ns).
    """
    fmt = '<iI' if data[1] & 1 else '>iI'
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


def qos_yaml(qos: Sequence[Qos]) -> str:
    """Offered QoS profiles as the YAML text of an MCAP channel's ``offered_qos_profiles``.

    rosbag2 Jazzy stores the v9 list form, YAML-serialized, in the channel metadata.

    Args:
        qos: The publishers' profiles.

    Returns:
        The YAML text; '' for no profile.
    """
    return yaml.safe_dump(dump_qos_v9(list(qos)), default_flow_style=False).strip() if qos else ''


def parse_qos_yaml(text: str, where: str) -> list[Qos]:
    """The inverse of :func:`qos_yaml`.

    Args:
        text: ``offered_qos_profiles`` text of a channel ('' for none).
        where: What holds the text (file, topic), for the error message.

    Returns:
        The profiles (empty for '').

    Raises:
        BagReadError: The text is not a list of QoS profiles.
    """
    try:
        return parse_qos(text)
    except (ReaderError, KeyError, TypeError, ValueError, AttributeError) as err:
        raise BagReadError(f'{where}: bad offered_qos_profiles: {err}') from None
