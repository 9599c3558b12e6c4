"""Recovery of a bag whose recorder was killed: rewrite what is readable into a closed bag.

The recovered bag carries a loss note, so ``ros2 bag info``, Foxglove and our analysis can open
it and still see what was lost.
"""
from __future__ import annotations

from pathlib import Path

from dz_control.bag.common import parse_qos_yaml
from dz_control.bag.reader import BagReader
from dz_control.bag.report import BagReport
from dz_control.bag.writer import BagWriter

__all__ = ['RECOVERY_KEY', 'recover_bag']

#: ``custom_data`` key of the recovered bag's ``metadata.yaml`` holding the loss note.
RECOVERY_KEY = 'dz_servo.recovery'


def recover_bag(src: str | Path, dst: str | Path) -> BagReport:
    """Rewrite what is readable of ``src`` into a closed bag ``dst``, with a loss note.

    ``dst/metadata.yaml`` gets ``custom_data['dz_servo.recovery']`` listing the problems of
    ``src`` (one a line), or 'source bag was complete'. Topics keep their type, offered QoS
    profiles, and every message its log time, publish time and sequence number.

    Args:
        src: Bag directory (or MCAP file) to recover, e.g. one whose recorder was killed.
        dst: Bag directory to create; must not exist.

    Returns:
        The report of reading ``src``.

    Raises:
        BagReadError: ``src`` cannot be read (see :class:`BagReader`); ``dst`` is not created.
        BagError: ``dst`` cannot be written.
    """
    reader = BagReader(src)
    messages = reader.read_all()
    report = reader.report
    qos = {topic: parse_qos_yaml(text, f'{src}: topic {topic}')
           for topic, text in reader.offered_qos.items()}
    with BagWriter(dst, custom_data=report.custom_data) as out:
        ids = {topic: out.add_topic(topic, msgtype, qos=qos.get(topic, ()))
               for topic, msgtype in report.topics.items()}
        for msg in messages:
            out.write(ids[msg.topic], msg.log_time, msg.data, publish_time=msg.publish_time,
                      sequence=msg.sequence)
        out.set_custom_data(RECOVERY_KEY, '\n'.join(report.problems) or 'source bag was complete')
    return report
