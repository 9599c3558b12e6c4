"""What every node executable does around its node: ``--help``, rclpy start-up, a spin loop a
signal can stop, and the exit code.

* ``--help`` / ``-h`` (anywhere on the command line, also after ``--ros-args``) prints usage
  and exits 0 before rclpy starts: no node, no file (``dz-record --help`` used to write an
  empty bag).
* :func:`init_ros` starts rclpy without its signal handlers (SIGINT and SIGTERM are
  exceptions, :mod:`dz_plant.signals`) and turns a malformed ROS argument or an unreadable
  parameter file into a :class:`~dz_plant.errors.ParameterError` (exit 2) instead of an
  ``RCLError`` traceback.
* :func:`spin_until` spins in short turns, so a pending signal is raised within
  ``turn_s`` even when nothing arrives (``executor.spin()`` waits in C, where a Python signal
  handler cannot run).
"""
from __future__ import annotations

import functools
import gc
import sys
import textwrap
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.signals import SignalHandlerOptions

from dz_plant.config import ParamSpec
from dz_plant.errors import ParameterError
from dz_plant.ros.dds_profile import use_profile
from dz_plant.signals import install_stop_handlers, wake_on_signals

__all__ = ['frees_ros', 'handle_help', 'help_text', 'init_ros', 'parameter_lines', 'release_context',
           'spin_until', 'wants_help']

_HELP_FLAGS = ('-h', '--help')


def wants_help(argv: Sequence[str] | None) -> bool:
    """Whether ``argv`` (without the program name) asks for help: ``-h`` or ``--help`` as a
    word of its own, before or after ``--ros-args`` (a ``-p name:=--help`` value is not)."""
    return any(a in _HELP_FLAGS for a in (argv or ()))


def help_text(prog: str, ros_name: str, summary: str,
              specs: Mapping[str, ParamSpec] | None = None, extra: str = '') -> str:
    """Usage of a node executable: what it does, how parameters are given, and (from the
    node's schema, without creating the node) every parameter with its default."""
    lines = [f'usage: {prog} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]',
             f'       ros2 run dz_servo {ros_name} [--ros-args ...]', '',
             textwrap.fill(summary, 92), '']
    if extra:
        lines += [extra.rstrip(), '']
    lines += ['ROS arguments (after --ros-args):',
              '  --params-file FILE    parameters from a ROS 2 parameter file '
              '(e.g. config/pmsm.yaml)',
              '  -p NAME:=VALUE        one parameter',
              '  -r __ns:=/NS          run in a namespace',
              '',
              'Stops on SIGINT (Ctrl-C, exit 130) or SIGTERM (exit 143) with its outputs closed; '
              'exit codes as in the README.']
    if specs:
        lines += ['', 'parameters (default):', *parameter_lines(specs)]
    return '\n'.join(lines)


def parameter_lines(specs: Mapping[str, ParamSpec]) -> list[str]:
    """``name = default`` and the description (with units) of every parameter, indented."""
    lines: list[str] = []
    for name, spec in specs.items():
        lines.append(f'  {name} = {spec.default!r}')
        if spec.description:
            lines += textwrap.wrap(spec.description, 88, initial_indent='      ',
                                   subsequent_indent='      ')
    return lines


def init_ros(args: list[str] | None, context: Context | None = None) -> None:
    """``rclpy.init`` without rclpy's signal handlers, with SIGINT/SIGTERM as exceptions, and
    dz_servo's Fast DDS profile (:mod:`dz_plant.ros.dds_profile`) unless the user names one.

    Raises:
        ParameterError: a malformed or unknown ROS argument, or a parameter file rcl cannot
            read (missing, a directory, malformed YAML); the message is rcl's.
    """
    install_stop_handlers()
    use_profile()  # before the first participant (dz_plant.ros.dds_profile)
    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as err:  # RCLError, UnknownROSArgsError
        text = str(err).split(', at /')[0]
        raise ParameterError(f'ROS arguments: {text}') from None


def spin_until(executor: Executor, done: Callable[[], bool], turn_s: float = 0.1) -> None:
    """Spin ``executor`` until ``done()`` or its context is shut down, in turns of at most
    ``turn_s`` (s): ``done()`` is read after each turn, so a ``done`` set from another thread
    should wake the executor (``executor.wake()``). A signal wakes it at once
    (:func:`~dz_plant.signals.wake_on_signals`)."""
    context = executor.context
    with wake_on_signals(executor.wake):
        while not done() and context.ok():
            executor.spin_once(timeout_sec=turn_s)


def handle_help(args: Sequence[str] | None, prog: str, ros_name: str, doc: str | None,
                specs: Mapping[str, ParamSpec] | None = None, extra: str = '') -> bool:
    """When the command line (``args`` as given to ``main``, with the program name; ``None``
    = ``sys.argv``) asks for help, print :func:`help_text` (summary: the first line of
    ``doc``) and return True: the executable then exits 0 without starting anything."""
    if not wants_help(list(sys.argv if args is None else args)[1:]):
        return False
    print(help_text(prog, ros_name, (doc or prog).strip().split('\n')[0], specs, extra))
    return True


def release_context(context: Context) -> None:
    """Shut ``context`` down (its participant is freed with the objects that hold it, by
    :func:`frees_ros`)."""
    rclpy.try_shutdown(context=context)


_F = TypeVar('_F', bound=Callable[..., Any])


def frees_ros(fn: _F) -> _F:
    """Collect reference cycles once ``fn`` has returned or raised, so that the context, nodes
    and executor it made, and their DDS participant, are freed before the caller goes on.

    The nodes of a finished in-process run sit in reference cycles, so their participant
    (8 threads, with readers on the loop's topics) lived on until the cyclic collector ran,
    and every later run in the process delivered each message to it too. A 30 s realtime run
    after a 30 s lockstep run in one process faulted (on-time 0.911, jitter p99 19 ms, the
    process at 81% CPU), and held after ``gc.collect()`` (0.9998, 543 us, 19%) (2026-12-16;
    dz-bench's realtime section runs exactly that). The collect runs here, after ``fn``'s
    frame is gone: run inside ``fn`` (session 6), its locals still held the context and the
    participant was sometimes left alive (a test found one Context surviving each run). A
    raised exception's frames are cleared first, for the same reason."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except BaseException as err:
            traceback.clear_frames(err.__traceback__)
            raise
        finally:
            gc.collect()
    return wrapper  # type: ignore[return-value]
