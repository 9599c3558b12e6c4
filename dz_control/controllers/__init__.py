"""Controllers and their registry (the controller node's ``controller`` parameter)."""
from __future__ import annotations

from dz_control.controllers.base import Controller, MeasuredState
from dz_plant.registry import Registry

__all__ = ['CONTROLLERS', 'CONTROLLER_NAMES', 'Controller', 'MeasuredState', 'controller_class']

#: Controller name -> class, imported when first used.
CONTROLLERS = Registry('controller', {
    'pd_gravity': 'dz_control.controllers.pd:PDGravity',
    'pddz': 'dz_control.controllers.pd:PDDZ',
    'backstepping': 'dz_control.controllers.backstepping:Backstepping',
    'arc': 'dz_control.controllers.adaptive:ARC',
    'afrc': 'dz_control.controllers.adaptive:AFRC',
})

#: Valid values of the ``controller`` parameter.
CONTROLLER_NAMES: tuple[str, ...] = CONTROLLERS.names


def controller_class(name: str) -> type[Controller]:
    """Return the controller class registered as ``name``.

    Raises:
        ParameterError: if ``name`` is not a registered controller.
    """
    return CONTROLLERS.load(name)
