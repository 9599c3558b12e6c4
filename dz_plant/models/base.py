"""The interface every plant model implements.

A model is a set of ODEs ``x' = model.dynamics(t, x, u, x_delayed)``, its physical parameters
held by the model object (``model.params``, a dataclass) and ``x_delayed`` the state at
``t - delay_s`` for the delay models (``None`` otherwise), plus the layout of its state: which entries are published as joint positions and velocities, and which
joint carries the actuator. ``u`` is the actuator effort *after* the dead-zone (N m or N, or the
dimensionless ``u(v)`` of paper 001).

Arrays may carry leading batch axes: ``x`` has shape ``(..., n_states)`` and ``u`` shape ``(...)``,
so one model integrates one run or a batch of runs (issue 7) with the same code.
"""
from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from dz_plant.errors import ParameterError

__all__ = ['PlantModel', 'JointKind', 'stack_last', 'validate_params']

#: Joint kinds decide the default encoder quantum: 'revolute' (rad), 'prismatic' (m) or
#: 'state' (an abstract state of paper 001, not quantized).
JointKind = str


def validate_params(params: Any, prefix: str = 'physics') -> None:
    """Check that every float field of a parameter dataclass is finite and meets its bounds.

    Bounds are declared in the field metadata as ``{'min': ..., 'max': ..., 'min_exclusive': bool}``.

    Raises:
        ParameterError: naming ``<prefix>.<field>`` that is out of range.
    """
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        name = f'{prefix}.{f.name}'
        if not np.isfinite(value):
            raise ParameterError(f'{name} must be finite, got {value!r}')
        lo = f.metadata.get('min')
        hi = f.metadata.get('max')
        if lo is not None:
            if f.metadata.get('min_exclusive', False) and not value > lo:
                raise ParameterError(f'{name} must be > {lo}, got {value}')
            if value < lo:
                raise ParameterError(f'{name} must be >= {lo}, got {value}')
        if hi is not None and value > hi:
            raise ParameterError(f'{name} must be <= {hi}, got {value}')


def stack_last(*parts: Any) -> NDArray[np.float64]:
    """Stack broadcast parts along a new last axis: ``(...)`` parts give ``(..., len(parts))``.

    The models' derivative assembly. Filling a preallocated array is several times cheaper than
    ``np.stack(np.broadcast_arrays(...))`` for the one-run case (scalars), where it is called
    four times per sample by RK4, and equal for batches.
    """
    shape = np.broadcast_shapes(*(np.shape(p) for p in parts))
    out = np.empty(shape + (len(parts),))
    for i, part in enumerate(parts):
        out[..., i] = part
    return out


class PlantModel(ABC):
    """Base class of the plant models.

    Class attributes describe the layout; instances hold the physics parameters.

    Attributes:
        name: Registry name (the ``model`` parameter of the plant node).
        params_type: Dataclass of the physics parameters (``physics.*`` node parameters).
        state_names: Names of the state entries, in order.
        joint_names: Names of the published joints (``JointState.name``).
        joint_kinds: One :data:`JointKind` per joint.
        position_index: State index of each joint's position.
        velocity_index: State index of each joint's velocity, or ``None`` when the model has no
            velocity state for it (paper 001 states; the sensor differences the position).
        actuated_joint: Index (into ``joint_names``) of the joint the actuator drives.
        effort_unit: Unit of the dead-zone output, for documentation ('N m', 'N', '1').
    """

    name: ClassVar[str]
    params_type: ClassVar[type]
    state_names: ClassVar[tuple[str, ...]]
    joint_names: ClassVar[tuple[str, ...]]
    joint_kinds: ClassVar[tuple[JointKind, ...]]
    position_index: ClassVar[tuple[int, ...]]
    velocity_index: ClassVar[tuple[int | None, ...]]
    actuated_joint: ClassVar[int] = 0
    effort_unit: ClassVar[str] = 'N m'

    def __init__(self, params: Any | None = None) -> None:
        self.params = params if params is not None else self.params_type()
        validate_params(self.params)

    @property
    def n_states(self) -> int:
        """Number of state entries."""
        return len(self.state_names)

    @property
    def delay_s(self) -> float:
        """Delay of the delayed terms (s); 0 when the model has none."""
        return 0.0

    @abstractmethod
    def dynamics(self, t: float, x: NDArray[np.float64], u: NDArray[np.float64] | float,
                 x_delayed: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """State derivative ``x'`` at time ``t`` (s).

        Args:
            t: Time (s).
            x: State, shape ``(..., n_states)``, SI units of :attr:`state_names`.
            u: Actuator effort after the dead-zone, shape ``(...)``.
            x_delayed: State at ``t - delay_s``, same shape as ``x`` (delay models only).

        Returns:
            ``x'``, shape ``(..., n_states)``.
        """

    @abstractmethod
    def default_initial_state(self) -> NDArray[np.float64]:
        """The initial state used when the ``initial_state`` parameter is empty."""

    def joint_positions(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """True joint positions, shape ``(..., n_joints)``."""
        return x[..., list(self.position_index)]

    def joint_velocities(self, x: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """True joint velocities, or ``None`` if some joint has no velocity state."""
        if any(i is None for i in self.velocity_index):
            return None
        return x[..., [int(i) for i in self.velocity_index]]  # type: ignore[arg-type]

    def energy(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Total mechanical energy (J), for models where it is defined."""
        raise NotImplementedError(f'model {self.name!r} defines no energy')

    def lock_mask(self) -> NDArray[np.bool_]:
        """States frozen when the rotor is blocked (all of them by default)."""
        return np.ones(self.n_states, dtype=bool)
