"""Named, lazily imported implementations: the one registry of plant models and controllers.

A registry maps a parameter value (``model: pmsm``, ``controller: afrc``) to ``'module:Class'``
and imports the module only when the name is used, so a process loads only the models and laws
it runs.
"""
from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from dz_plant.errors import ParameterError

__all__ = ['Registry']


class Registry:
    """``name -> 'module:Class'``, resolved on first use.

    Args:
        parameter: The parameter the names are values of (for error messages: ``model``).
        entries: ``{name: 'package.module:Class'}`` in the order the names are listed.
    """

    def __init__(self, parameter: str, entries: Mapping[str, str]) -> None:
        self.parameter = parameter
        self._entries = dict(entries)

    @property
    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def load(self, name: str) -> Any:
        """The class registered as ``name``.

        Raises:
            ParameterError: naming the parameter and the valid names, if ``name`` is unknown.
        """
        try:
            target = self._entries[name]
        except (KeyError, TypeError):
            raise ParameterError(f'{self.parameter} must be one of {", ".join(self.names)}; '
                                 f'got {name!r}') from None
        module, _, attr = target.partition(':')
        return getattr(importlib.import_module(module), attr)
