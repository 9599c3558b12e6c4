"""Controllers and their registry (the controller node's ``controller`` parameter)."""
from __future__ import annotations

import importlib

from dz_control.controllers.base import Controller, MeasuredState
from dz_plant.errors import ParameterError

__all__ = ['CONTROLLER_NAMES', 'Controller', 'MeasuredState', 'controller_class']

_REGISTRY: dict[str, str] = {
    'pd_gravity': 'dz_control.controllers.pd:PDGravity',
    'pddz': 'dz_control.controllers.pd:PDDZ',
    'backstepping': 'dz_control.controllers.backstepping:Backstepping',
    'arc': 'dz_control.controllers.adaptive:ARC',
    'afrc': 'dz_control.controllers.adaptive:AFRC',
}

#: Valid values of the ``controller`` parameter.
CONTROLLER_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def controller_class(name: str) -> type[Controller]:
    """Return the controller class registered as ``name``.

    Raises:
        ParameterError: if ``name`` is not a registered controller.
    """
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise ParameterError(
            f'controller must be one of {", ".join(CONTROLLER_NAMES)}; got {name!r}') from None
    module, cls = target.split(':')
    return getattr(importlib.import_module(module), cls)
