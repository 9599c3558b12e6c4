"""The shape of every repeated ``dz-bench`` figure: ``{median, min, max, n}``."""
from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

__all__ = ['spread']


def spread(values: Sequence[float]) -> dict[str, Any]:
    """Median, min and max of repeated measurements (``None`` each, ``n`` 0, when there is
    none: a figure no run gave)."""
    v = [float(x) for x in values]
    if not v:
        return {'median': None, 'min': None, 'max': None, 'n': 0}
    return {'median': statistics.median(v), 'min': min(v), 'max': max(v), 'n': len(v)}
