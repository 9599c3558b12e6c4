"""Offline identification of a recorded sweep: ``dz-identify --from-bag BAG`` without ROS.

:func:`identify_from_bag` is the whole offline path: validate the identification parameters
(:func:`~dz_control.identification.config.identify_config`), read the bag, reduce and fit, and
write the parameter file when ``output`` is set, as the live node concludes a sweep. No rclpy
and no node: the executable (:func:`dz_control.ros.identify_node.main`) only turns its command
line into parameter values and prints the result.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dz_control.fileio import check_writable
from dz_control.identification.bagfile import read_sweep_bag
from dz_control.identification.config import IdentifyConfig, identify_config
from dz_control.identification.fit import identify
from dz_control.identification.paramfile import write_parameter_file
from dz_control.identification.record import SweepRecord
from dz_control.identification.result import DeadZoneFit

__all__ = ['BagIdentification', 'identify_from_bag']


@dataclass(frozen=True)
class BagIdentification:
    """Result of :func:`identify_from_bag`.

    Attributes:
        fit: The dead-zone fit.
        record: The samples read from the bag (stamps in s of sim time).
        joint: The actuated joint whose commands and torques were used.
        config: The validated identification parameters.
        header: Lines describing the data source; also the header comments of the file.
        output: The parameter file written, or ``None`` when the ``output`` parameter is ``''``.
    """

    fit: DeadZoneFit
    record: SweepRecord
    joint: str
    config: IdentifyConfig
    header: tuple[str, ...]
    output: Path | None

    @property
    def sweep_sim_s(self) -> float:
        """Sim time spanned by the recorded commands (s)."""
        return float(np.ptp(self.record.command_t))

    @property
    def lines(self) -> list[str]:
        """:attr:`header`, then the estimates with their intervals and the fit quality."""
        return [*self.header, *self.fit.summary_lines()]


def identify_from_bag(bag: str | os.PathLike[str],
                      params: Mapping[str, Any] | IdentifyConfig, *,
                      overwrite: bool = False) -> BagIdentification:
    """Fit a recorded sweep (``joint_states`` + ``drive/command``) and write ``output``.

    Same steps and the same file as the live node after its sweep: the bag's samples of the
    ``joint`` parameter's joint (``''``: the commands' single joint) are reduced with
    ``sweep.settle_s`` and fitted with ``confidence``, ``min_branch_points`` and
    ``outlier_threshold``; the other sweep parameters are validated but unused (the steps are
    found in the recorded commands). Nothing is written when the fit fails.

    Args:
        bag: Bag directory (rosbag2) or file.
        params: Flat identification parameters (names of
            :func:`~dz_control.identification.config.identify_defaults`, missing ones take
            their defaults), or the :class:`~dz_control.identification.config.IdentifyConfig`
            :func:`~dz_control.identification.config.identify_config` made of them.
        overwrite: Replace an existing ``output`` file (``--force``).

    Returns:
        The fit, the samples, the joint, the parameters and the file written.

    Raises:
        ParameterError: an invalid parameter (named), or an ``output`` in a missing directory.
        IdentificationError: the bag cannot be read, lacks the topics or the joint, or its data
            cannot support a fit (the message says what to change).
        OutputExistsError: ``output`` exists and ``overwrite`` is False (checked first).
        OSError: the parameter file could not be written.
    """
    config = params if isinstance(params, IdentifyConfig) else identify_config(params)
    if config.output:
        check_writable(config.output, overwrite=overwrite)
    record, joint = read_sweep_bag(bag, joint=config.joint)
    sweep_sim_s = float(np.ptp(record.command_t))
    header = (f'bag: {bag}, joint {joint!r}, {len(record.command_t)} commands over '
              f'{sweep_sim_s:.4f} s of sim time',)
    fit = identify(record, config.schedule.settle_s, **config.fit_options)
    output = None
    if config.output:
        output = write_parameter_file(config.output, fit, config.controller_node, header=header,
                                      overwrite=overwrite)
    return BagIdentification(fit=fit, record=record, joint=joint, config=config, header=header,
                             output=output)
