"""The realtime controller's housekeeping (dz_control/ros/spinner.py, ``only_when_ready``):
each turn calls the due timers' callbacks itself and gives the executor a turn only when a
service has a request, so that an idle turn costs a readiness check instead of an executor
spin on the loop's shared CPU. Timers still fire at their period, and parameter services are
still answered."""
from __future__ import annotations

import threading
import time

import pytest


@pytest.fixture
def node(context):
    from rclpy.node import Node
    node = Node('housekept', context=context)
    node.declare_parameter('gain', 1.0)
    yield node
    node.destroy_node()


def _nap(timeout_ns: int) -> None:
    """The spinner's block with no hot subscription (as the link's wait when nothing comes)."""
    time.sleep(timeout_ns / 1e9)


def _spin_for(spinner, seconds: float) -> None:
    end = time.monotonic() + seconds
    spinner.spin_until(lambda: time.monotonic() > end)


def test_due_timers_and_services_ready_see_what_is_pending(node):
    from dz_control.ros.spinner import due_timers, services_ready
    fired: list[float] = []
    timer = node.create_timer(0.05, lambda: fired.append(time.monotonic()))
    assert due_timers([node]) == [] and not services_ready([node], {})
    time.sleep(0.08)
    assert due_timers([node]) == [timer]
    timer.cancel()
    assert due_timers([node]) == []
    assert not fired   # looking does not run anything


def test_only_when_ready_fires_timers_without_executor_turns(context, node):
    from rclpy.executors import SingleThreadedExecutor

    from dz_control.ros.spinner import DirectSpinner
    fired: list[float] = []
    node.create_timer(0.1, lambda: fired.append(time.monotonic()))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = DirectSpinner(executor, [], housekeeping_s=0.01, only_when_ready=True,
                            wait=_nap)
    _spin_for(spinner, 1.05)
    # Called at its period (within one housekeeping turn), by the spinner itself: no executor
    # turn, nothing being asked of a service.
    assert 9 <= len(fired) <= 11
    gaps = [b - a for a, b in zip(fired, fired[1:])]
    assert all(0.08 < g < 0.13 for g in gaps), gaps
    assert spinner.turns == 0
    # Without it, every housekeeping turn is an executor spin.
    plain = DirectSpinner(executor, [], housekeeping_s=0.01, wait=_nap)
    _spin_for(plain, 0.2)
    assert plain.turns >= 10


def test_only_when_ready_still_answers_parameter_services(context, node):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rcl_interfaces.srv import SetParameters

    from dz_control.ros.spinner import DirectSpinner
    client_node = Node('asker', context=context)
    try:
        client = client_node.create_client(SetParameters, '/housekept/set_parameters')
        assert client.wait_for_service(timeout_sec=10.0)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = DirectSpinner(executor, [], housekeeping_s=0.01, only_when_ready=True,
                            wait=_nap)
        stop = threading.Event()
        served = threading.Thread(target=spinner.spin_until, args=(stop.is_set,), daemon=True)
        served.start()
        request = SetParameters.Request(
            parameters=[Parameter('gain', value=2.5).to_parameter_msg()])
        future = client.call_async(request)
        asking = SingleThreadedExecutor(context=context)
        asking.add_node(client_node)
        asking.spin_until_future_complete(future, timeout_sec=10.0)
        stop.set()
        served.join(timeout=5.0)
        assert future.done() and future.result().results[0].successful
        assert node.get_parameter('gain').value == 2.5
        assert spinner.turns >= 1
    finally:
        client_node.destroy_node()
