"""Taking messages straight from a subscription, without an executor: the one take helper.

rclpy executors rebuild a wait set for every callback they dispatch; on the 2 kHz hot paths
(the plant's command queue, the recorder's topics, the identification node's states, the
direct-take spinner) that costs more than the work itself (profiled: about 60% of a lockstep
run), so those paths take the queued messages themselves with ``take_message`` (the call the
executor makes after its wait). rcl hands each message to exactly one taker, so an executor
spinning the same subscription concurrently never sees a message twice.

**Publisher GIDs.** rclpy's message info has no publisher GID, which command ownership needs
(docs/RELIABILITY.md, "Command ownership"). :func:`create_gid_subscription` makes a raw
subscription whose messages are taken through rcl itself (``rcl_take_serialized_message`` by
ctypes, the GIL held), so that :func:`take` and every executor hand its callback
``(bytes, info)`` with ``info['publisher_gid']`` (16 bytes, as
``Node.get_publishers_info_by_topic`` reports it). Executors never take it themselves (its
callback group refuses them); a :class:`~rclpy.waitable.Waitable` on the node waits on it and
takes it with the GID instead, so any executor, and the direct-take spinner, serve it.
"""
from __future__ import annotations

import ctypes
import struct
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.executors import await_or_execute
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rclpy.waitable import NumberOfEntities, Waitable

__all__ = ['GID_SIZE', 'create_gid_subscription', 'take', 'take_all', 'wait_for_data']

#: Bytes of a publisher GID (RMW_GID_STORAGE_SIZE).
GID_SIZE = 16

_TAKE_FAILED = 401  # RCL_RET_SUBSCRIPTION_TAKE_FAILED: the queue is empty


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):  # rcutils_uint8_array_t = rcl_serialized_message_t
    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


class _Gid(ctypes.Structure):  # rmw_gid_t
    _fields_ = [('implementation_identifier', ctypes.c_char_p),
                ('data', ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t (rmw/types.h, Jazzy)
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64),
                ('reception_sequence_number', ctypes.c_uint64), ('publisher_gid', _Gid),
                ('from_intra_process', ctypes.c_bool)]


#: source and received timestamps, the two sequence numbers, (the implementation name's
#: pointer skipped) the GID: rmw_message_info_t read in one call.
_INFO = struct.Struct(f'=qqQQ{_MessageInfo.publisher_gid.offset - 32 + _Gid.data.offset}x'
                      f'{GID_SIZE}s')
_libs: tuple[Any, Any] | None = None


def _load() -> tuple[Any, Any]:
    """librcl and librcutils, the copies rclpy loaded (beside its package, or by soname).

    PyDLL: the calls keep the GIL, so two threads taking one subscription (an executor and
    the direct-take spinner) never share its buffer at the same time."""
    global _libs
    if _libs is None:
        here = Path(rclpy.__file__).resolve().parents[3]  # <prefix>/lib/pythonX.Y/site-packages/rclpy
        found = []
        for name in ('librcl.so', 'librcutils.so'):
            path = here / name
            found.append(ctypes.PyDLL(str(path) if path.exists() else name))
        rcl, rcutils = found
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [
            ctypes.POINTER(_Uint8Array), ctypes.c_size_t, ctypes.POINTER(_Allocator)]
        rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
        # Plain addresses: converting byref() arguments cost 0.3 us a call.
        rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p] * 4
        rcl.rcl_take_serialized_message.restype = ctypes.c_int
        _libs = (rcl, rcutils)
    return _libs


class _GidTaker:
    """``rcl_take_serialized_message`` on one subscription, its buffer allocated once.

    Cost per message through :func:`take` (3,000 queued 60-byte commands drained, 7 runs
    alternating with ``take_message`` raw on a twin subscription, 2 runs; 2-core host at load
    2.4): best 3.1 us against 2.5 us for ``take_message`` raw, medians 3.9 / 5.6 us against
    3.8 / 8.0 us (the host's noise is larger than the difference). Before the ctypes
    arguments became plain addresses and the info one ``struct`` read: medians 6.3 against
    4.4 us."""

    def __init__(self) -> None:
        rcl, rcutils = _load()
        self._rcutils = rcutils
        self._take = rcl.rcl_take_serialized_message
        self._array = _Uint8Array()
        allocator = rcutils.rcutils_get_default_allocator()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self._array), 1024,
                                            ctypes.byref(allocator)) != 0:
            raise MemoryError('rcutils_uint8_array_init failed')
        self._info = _MessageInfo()
        self._array_ref = ctypes.byref(self._array)
        self._array_address = ctypes.addressof(self._array)
        self._info_address = ctypes.addressof(self._info)
        self._info_view = memoryview(self._info).cast('B')

    def __call__(self, sub: Any) -> tuple[bytes, dict[str, Any]] | None:
        handle = sub.handle
        with handle:
            rc = self._take(handle.pointer, self._array_address, self._info_address, None)
        if rc != 0:
            if rc == _TAKE_FAILED:
                return None
            raise RuntimeError(f'rcl_take_serialized_message failed ({rc})')
        array = self._array
        source, received, publication, reception, gid = _INFO.unpack_from(self._info_view)
        return (ctypes.string_at(array.buffer, array.buffer_length), {
            'source_timestamp': source, 'received_timestamp': received,
            'publication_sequence_number': publication,
            'reception_sequence_number': reception, 'publisher_gid': gid})

    def __del__(self) -> None:
        try:
            self._rcutils.rcutils_uint8_array_fini(self._array_ref)
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def wait_for_data(context: Any, waitset: Any, subs: Any, timeout_ns: int) -> None:
    """Block until one of ``subs`` has a message or ``timeout_ns`` passes (a bare rcl wait
    set, rebuilt each call; the executors' per-callback rebuild costs more than the loops'
    work). ``waitset`` is an ``_rclpy.WaitSet`` with room for ``len(subs)`` subscriptions.
    The handles are held through the wait, so none is destroyed under it."""
    if len(subs) == 1:
        # The 2 kHz loops wait on one subscription: an ExitStack cost 4 us more a wait (5.1
        # against 0.9 us for the two handles, warm timeit, 2026-12-17).
        (sub,) = subs
        with context.handle, sub.handle:
            _wait(waitset, subs, timeout_ns)
        return
    with ExitStack() as held:
        held.enter_context(context.handle)
        for sub in subs:
            held.enter_context(sub.handle)
        _wait(waitset, subs, timeout_ns)


def _wait(waitset: Any, subs: Any, timeout_ns: int) -> None:
    """Fill ``waitset`` with ``subs`` (their handles held by the caller) and wait."""
    waitset.clear_entities()
    for sub in subs:
        waitset.add_subscription(sub.handle)
    waitset.wait(max(timeout_ns, 0))


def take(sub: Any) -> tuple[Any, dict[str, Any]] | None:
    """One queued message of ``sub`` as ``(message or CDR bytes, message info)``, or ``None``
    when the queue is empty or the subscription was destroyed (shutdown). A subscription made
    by :func:`create_gid_subscription` also gives ``info['publisher_gid']``."""
    try:
        taker = getattr(sub, '_dz_gid_taker', None)
        if taker is None:
            with sub.handle:
                return sub.handle.take_message(sub.msg_type, sub.raw)
        taken = taker(sub)
        if taken is not None and not sub.raw:
            return deserialize_message(taken[0], sub.msg_type), taken[1]
        return taken
    except Exception:  # noqa: BLE001 - the handle is destroyed at shutdown: nothing to take
        return None


def take_all(sub: Any, limit: int | None = None) -> Iterator[tuple[Any, dict[str, Any]]]:
    """Yield the queued messages of ``sub`` (at most ``limit``) until its queue is empty."""
    n = 0
    while limit is None or n < limit:
        taken = take(sub)
        if taken is None:
            return
        n += 1
        yield taken


class _TakenElsewhere(CallbackGroup):
    """The callback group of a GID subscription: no executor ever takes it itself."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class _GidWaitable(Waitable):
    """What executors serve instead: waits on the subscription, takes with the GID, and runs
    its callback with ``(data, info)`` (or ``data`` for a one-argument callback)."""

    def __init__(self, sub: Subscription, callback_group: CallbackGroup) -> None:
        super().__init__(callback_group)
        self.sub = sub
        self._index: int | None = None

    def __enter__(self) -> None:
        self.sub.handle.__enter__()  # InvalidHandle once destroyed: the executor skips us

    def __exit__(self, *exc: object) -> None:
        self.sub.handle.__exit__(*exc)

    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set: Any) -> None:
        try:
            self._index = wait_set.add_subscription(self.sub.handle)
        except Exception:  # noqa: BLE001 - destroyed since the executor entered us
            self._index = None

    def is_ready(self, wait_set: Any) -> bool:
        return self._index is not None and wait_set.is_ready('subscription', self._index)

    def take_data(self) -> tuple[Any, dict[str, Any]] | None:
        return take(self.sub)

    async def execute(self, taken: tuple[Any, dict[str, Any]] | None) -> None:
        if taken is None:
            return
        if self.sub._callback_type is Subscription.CallbackType.MessageOnly:
            await await_or_execute(self.sub.callback, taken[0])
        else:
            await await_or_execute(self.sub.callback, *taken)


def create_gid_subscription(node: Any, msg_type: Any, topic: str, callback: Callable[..., Any],
                            qos: Any, raw: bool = True) -> Subscription:
    """A subscription of ``node`` whose messages come with ``info['publisher_gid']``, from
    :func:`take` and from any executor spinning ``node`` (see the module docstring).

    Args:
        node: The node (an rclpy ``Node``).
        msg_type: The message type.
        topic: Topic name (relative names resolve as usual).
        callback: ``callback(data, info)``, or ``callback(data)``.
        qos: QoS profile or depth.
        raw: Deliver CDR bytes (default) rather than a message object.
    """
    sub = node.create_subscription(msg_type, topic, callback, qos, raw=raw,
                                   callback_group=_TakenElsewhere())
    sub._dz_gid_taker = _GidTaker()
    node.add_waitable(_GidWaitable(sub, node.default_callback_group))
    return sub
