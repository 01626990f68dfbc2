"""rotsim: a differentiable JAX simulator and estimators for rotating mmWave FMCW radars.

The public names below are imported from their modules when first used (``rotsim.Radar``,
``from rotsim import simulate``), so a command imports only the modules it needs."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rotsim.beam import AbstractBeam as AbstractBeam
    from rotsim.beam import CosineBeam as CosineBeam
    from rotsim.beam import GaussianBeam as GaussianBeam
    from rotsim.beam import TabulatedBeam as TabulatedBeam
    from rotsim.beam import default_beam as default_beam
    from rotsim.config import ConfigError as ConfigError
    from rotsim.config import RadarConfig as RadarConfig
    from rotsim.dataset import load_map as load_map
    from rotsim.dataset import make_map as make_map
    from rotsim.dataset import save_map as save_map
    from rotsim.maps import range_angle_map as range_angle_map
    from rotsim.scene import load_scene as load_scene
    from rotsim.signal import Clutter as Clutter
    from rotsim.signal import Leakage as Leakage
    from rotsim.signal import Radar as Radar
    from rotsim.signal import simulate as simulate
    from rotsim.targets import Car as Car
    from rotsim.targets import Drone as Drone
    from rotsim.targets import Person as Person
    from rotsim.targets import PointTarget as PointTarget

_LAZY = {
    "AbstractBeam": "rotsim.beam",
    "CosineBeam": "rotsim.beam",
    "GaussianBeam": "rotsim.beam",
    "TabulatedBeam": "rotsim.beam",
    "default_beam": "rotsim.beam",
    "ConfigError": "rotsim.config",
    "RadarConfig": "rotsim.config",
    "load_map": "rotsim.dataset",
    "make_map": "rotsim.dataset",
    "save_map": "rotsim.dataset",
    "range_angle_map": "rotsim.maps",
    "load_scene": "rotsim.scene",
    "Clutter": "rotsim.signal",
    "Leakage": "rotsim.signal",
    "Radar": "rotsim.signal",
    "simulate": "rotsim.signal",
    "Car": "rotsim.targets",
    "Drone": "rotsim.targets",
    "Person": "rotsim.targets",
    "PointTarget": "rotsim.targets",
}
__all__ = [
    "AbstractBeam",
    "CosineBeam",
    "GaussianBeam",
    "TabulatedBeam",
    "default_beam",
    "ConfigError",
    "RadarConfig",
    "load_map",
    "make_map",
    "save_map",
    "range_angle_map",
    "load_scene",
    "Clutter",
    "Leakage",
    "Radar",
    "simulate",
    "Car",
    "Drone",
    "Person",
    "PointTarget",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("rotsim")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            value = "0+unknown"
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module 'rotsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
