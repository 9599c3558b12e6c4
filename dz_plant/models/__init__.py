"""Plant models and their registry (the plant node's ``model`` parameter)."""
from __future__ import annotations

import importlib

from dz_plant.errors import ParameterError
from dz_plant.models.base import PlantModel, validate_params

__all__ = ['MODEL_NAMES', 'PlantModel', 'model_class', 'make_model', 'validate_params']

# Registry: model name -> 'module:Class'. Imported lazily so that a model's module is only loaded
# when it is used.
_REGISTRY: dict[str, str] = {
    'pmsm': 'dz_plant.models.pmsm:PMSM',
    'cart_pendulum': 'dz_plant.models.pendulum:CartPendulum',
    'furuta': 'dz_plant.models.pendulum:Furuta',
    'delay_example_1': 'dz_plant.models.delay:DelayExample1',
    'delay_example_2': 'dz_plant.models.delay:DelayExample2',
}

#: The valid values of the ``model`` parameter.
MODEL_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def model_class(name: str) -> type[PlantModel]:
    """Return the model class registered as ``name``.

    Raises:
        ParameterError: if ``name`` is not a registered model.
    """
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise ParameterError(
            f'model must be one of {", ".join(MODEL_NAMES)}; got {name!r}') from None
    module, cls = target.split(':')
    return getattr(importlib.import_module(module), cls)


def make_model(name: str, params: object | None = None) -> PlantModel:
    """Instantiate the model ``name`` with ``params`` (its ``params_type``) or its defaults."""
    return model_class(name)(params)
