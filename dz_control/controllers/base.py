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

from dz_control.kernels.control import CS_SIZE
from dz_control.packing import params_block
from dz_control.reference import ReferenceSample
from dz_plant.models.base import PlantModel, validate_params

__all__ = ['CompiledController', 'Controller', 'KernelController', 'MeasuredState']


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
    """A controller whose step is a kernel on a gains block :attr:`_g` writing its signals into
    :attr:`_sig`, in the order of :attr:`signal_names`. A subclass gives ``gains_block`` (the
    block of :attr:`params`; :meth:`reset` and :meth:`set_params` repack it) or overrides both."""

    signal_names: ClassVar[tuple[str, ...]] = ()

    def __init__(self, params: Any | None = None, model: PlantModel | None = None) -> None:
        self._sig = np.zeros(len(self.signal_names))
        self._stepped = False
        super().__init__(params, model)

    def reset(self) -> None:
        """A stateless law: the gains packed, the last signals cleared."""
        self._g = self.gains_block
        self._stepped = False

    def set_params(self, params: Any) -> None:
        """Replace the gains (validated) and repack them, keeping any state."""
        super().set_params(params)
        self._g = self.gains_block

    def signals(self) -> dict[str, float]:
        """The signals of the last step (none before the first)."""
        if not self._stepped:
            return {}
        return dict(zip(self.signal_names, self._sig.tolist()))


class CompiledController(KernelController):
    """A plug-in whose law is a numba kernel: compiled into the loop, the sweeps' batch engine
    and the node's sample (:func:`dz_control.kernels.compiled.compile_law`), and called from
    :meth:`step` too, so the law is written once (``docs/PLUGINS.md``).

    A subclass sets :attr:`kernel` and :attr:`signal_names` and gives :attr:`gains_block`
    (and :attr:`state_size`, :attr:`joints_read`, :meth:`reset` when its law needs them).
    """

    #: The law: a numba ``njit`` function ``kernel(g, cs, t, position, velocity, x_d, xd_dot,
    #: xd_ddot, dt, sig) -> u`` (:mod:`dz_control.kernels.compiled`); ``u`` in N m or N.
    kernel: ClassVar[Any]
    #: Entries of the state block the kernel uses (the block is at least ``CS_SIZE`` long).
    state_size: ClassVar[int] = 0
    #: False runs :meth:`step` per sample instead of the compiled loop (the plain-Python
    #: path, for comparing the two with one law).
    in_loop: ClassVar[bool] = True

    def __init__(self, params: Any | None = None, model: PlantModel | None = None) -> None:
        #: The state block (float64, ``(max(CS_SIZE, state_size),)``), shared with the
        #: compiled law (:class:`~dz_control.config.ControlLaw` runs on this array).
        self.state = np.zeros(max(CS_SIZE, self.state_size))
        super().__init__(params, model)

    @property
    def gains_block(self) -> NDArray[np.float64]:
        """The kernel's ``g`` (float64, 1-D) from :attr:`params` and :attr:`model`; default the
        fields of :attr:`params` in their order, tuples flattened
        (:func:`dz_control.packing.params_block`)."""
        return params_block(self.params)

    @property
    def joints_read(self) -> int:
        """How many positions and velocities the kernel reads (checked against the measurement
        once per run); default the nominal model's actuated joint + 1."""
        return (self.model.actuated_joint if self.model is not None else 0) + 1

    def reset(self) -> None:
        """The state block to zeros (override to start elsewhere, in place), the gains
        packed."""
        self.state[:] = 0.0
        super().reset()

    def step(self, state: MeasuredState, ref: ReferenceSample, dt: float) -> float:
        """The kernel called once, from Python (the plug-in's per-sample path)."""
        u = type(self).kernel(self._g, self.state, float(state.t),
                              np.asarray(state.position, dtype=float),
                              np.asarray(state.velocity, dtype=float), float(ref.position),
                              float(ref.velocity), float(ref.acceleration), float(dt), self._sig)
        self._stepped = True
        return float(u)
