"""Detection and fitting on rotsim's maps: :func:`estimators.detect` runs any estimator of
:mod:`estimators.registry` (morph, cfar, matched, fit, posterior, focus, coherent) and returns
one table schema (:mod:`estimators.interface`). The names here are imported when first used,
so ``import estimators`` loads no estimator."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from estimators.interface import detect as detect
    from estimators.morph import detect_image as detect_image
    from estimators.morph import detect_map as detect_map

__all__ = ["detect", "detect_image", "detect_map"]

_LAZY = {
    "detect": "estimators.interface",
    "detect_image": "estimators.morph",
    "detect_map": "estimators.morph",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'estimators' has no attribute {name!r}")
