"""Commissioning in one process: the blocked-rotor sweep of a scenario's plant with the
identification node (``dz-run --identify``, ``dz-reproduce``), giving ``m_p, b_p, m_n, b_n``
and the parameter file that compensates them."""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from dz_control.errors import RunError
from dz_control.ros.identify_node import IdentifyNode
from dz_control.ros.spinner import DirectSpinner, hot_subscriptions
from dz_plant.ros.executable import frees_ros, release_context
from dz_plant.ros.plant_node import PlantNode

__all__ = ['identify_deadzone']


@frees_ros
def identify_deadzone(sections: dict[str, dict[str, Any]], output: Path, *,
                      timeout_s: float = 300.0) -> Any:
    """Commissioning: blocked-rotor sweep of the scenario's plant with the identification node.

    Runs the plant (lockstep, so the sweep is exact and fast) and the identification node in
    one process, writes the parameter file ``output`` and returns the
    :class:`~dz_control.identification.DeadZoneFit`.

    Raises:
        RunError: the identification failed or did not finish in ``timeout_s`` (wall).
    """
    # The drive obeys the identification node by name (dz_plant/ros/commander.py).
    plant_params = dict(sections['plant'], clock_mode='lockstep', duration_s=0.0,
                        commander=sections['plant'].get('commander') or 'identify')
    identify_params = dict(sections.get('identify', {}), output=str(output), use_sim_time=True)
    context = Context()
    # No rclpy signal handler: Ctrl-C is a KeyboardInterrupt that unwinds through the finally
    # below (processes stopped, bag closed, temporary folder removed); rclpy's own handler only
    # shut the context down and the run went on to its end.
    rclpy.init(context=context, args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Any] = []
    try:
        nodes.append(IdentifyNode(parameter_overrides=identify_params, context=context))
        nodes.append(PlantNode(parameter_overrides=plant_params, context=context))
        identify, plant = nodes
        executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        spinner = DirectSpinner(executor, hot_subscriptions(nodes, ('joint_states',
                                                                    'drive/command')))
        deadline = time.monotonic() + timeout_s

        def check() -> None:
            if time.monotonic() > deadline:
                raise RunError(f'identification did not finish within {timeout_s} s')
            if plant.error:
                raise RunError(f'plant: {plant.error}')

        spinner.spin_until(identify.finished.done, check)
        if not identify.finished.result() or identify.fit is None:
            raise RunError(f'identification failed: {identify.error}')
        return identify.fit
    finally:
        for node in nodes:
            node.destroy_node()
        release_context(context)


