"""Taking messages straight from a subscription, without an executor: the one drain helper.

rclpy executors rebuild a wait set for every callback they dispatch; on the 2 kHz hot paths
(the plant's command queue, the recorder's topics, the identification node's states, the
direct-take spinner) that costs more than the work itself (profiled: about 60% of a lockstep
run), so those paths take the queued messages themselves with ``take_message`` (the call the
executor makes after its wait). rcl hands each message to exactly one taker, so an executor
spinning the same subscription concurrently never sees a message twice.
"""
from __future__ import annotations

from collections.abc import Iterator
from typing import Any

__all__ = ['take', 'take_all']


def take(sub: Any) -> tuple[Any, dict[str, int]] | None:
    """One queued message of ``sub`` as ``(message or CDR bytes, message info)``, or ``None``
    when the queue is empty or the subscription was destroyed (shutdown)."""
    try:
        with sub.handle:
            return sub.handle.take_message(sub.msg_type, sub.raw)
    except Exception:  # noqa: BLE001 - the handle is destroyed at shutdown: nothing to take
        return None


def take_all(sub: Any, limit: int | None = None) -> Iterator[tuple[Any, dict[str, int]]]:
    """Yield the queued messages of ``sub`` (at most ``limit``) until its queue is empty."""
    n = 0
    while limit is None or n < limit:
        taken = take(sub)
        if taken is None:
            return
        n += 1
        yield taken
