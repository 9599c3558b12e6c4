"""The interface of every controller.

A controller maps the measured state and the reference sample to the desired actuator effort
``u`` (N m or N) *before* the inverse dead-zone. It may keep internal state (adaptive estimates);
``reset()`` returns it to the initial values. Gains live in a frozen dataclass (``params_type``)
whose fields are the ``gains.<field>`` parameters of the controller node.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from dz_control.reference import ReferenceSample
from dz_plant.models.base import PlantModel, validate_params

__all__ = ['Controller', 'KernelController', 'MeasuredState']


@dataclass(frozen=True)
class MeasuredState:
    """What the controller sees of the plant at one sample.

    Attributes:
        t: Sample time (s).
        position: Measured joint positions (rad, m or state units), shape ``(n_joints,)``.
        velocity: Measured (differenced) joint velocities, shape ``(n_joints,)``.
    """

    t: float
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]


class Controller(ABC):
    """Base class of the controllers.

    Args:
        params: Gains, an instance of ``params_type`` (defaults if ``None``).
        model: The controller's nominal plant model (for model-based terms such as gravity
            compensation); it is the controller's own copy, not the plant's truth.
    """

    name: ClassVar[str]
    params_type: ClassVar[type]

    def __init__(self, params: Any | None = None, model: PlantModel | None = None) -> None:
        self.params = params if params is not None else self.params_type()
        validate_params(self.params, prefix='gains')
        self.model = model
        self.reset()

    @abstractmethod
    def reset(self) -> None:
        """Return internal state (adaptive estimates, filters) to its initial values."""

    @abstractmethod
    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> float:
        """Compute the desired effort ``u`` for one sample of period ``dt`` (s)."""

    def signals(self) -> dict[str, float]:
        """Internal signals of the last step for analysis (estimates, sliding variable...)."""
        return {}

    def set_params(self, params: Any) -> None:
        """Replace the gains at run time (validated), keeping the adaptive state."""
        validate_params(params, prefix='gains')
        self.params = params


class KernelController(Controller):
    """A controller whose step is a kernel writing its signals into :attr:`_sig`, in the order
    of :attr:`signal_names`."""

    signal_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: Any | None = None, model: PlantModel | None = None) -> None:
        self._sig = np.zeros(len(self.signal_names))
        self._stepped = False
        super().__init__(params, model)

    def signals(self) -> dict[str, float]:
        """The signals of the last step (none before the first)."""
        if not self._stepped:
            return {}
        return dict(zip(self.signal_names, self._sig.tolist()))
