"""The rover-estimator plugin interface: contact angles of all six wheels."""

from __future__ import annotations

import abc

from ..errors import ConfigError
from ..rover import RockerBogie
from .rover_types import RoverEstimate, RoverMeasurement, RoverNoise

__all__ = ["Estimator"]


class Estimator(abc.ABC):
    """Estimates the six contact angles of a rocker-bogie rover from its sensors.

    Plugins implement :meth:`reset` and :meth:`step`, are built as ``cls(rover, noise,
    **params)``, and load by name from the ``traction.estimators`` entry-point group (or as
    ``module:Class``). ``step`` must accept measurements holding NaN (dropouts) and never return
    NaN.

    Args:
        rover: The geometry (the only source of lengths).
        noise: Sensor noise to assume.
    """

    #: Registry name, set by each plugin.
    name: str = ""

    def __init__(self, rover: RockerBogie, noise: RoverNoise) -> None:
        if not isinstance(rover, RockerBogie):
            raise ConfigError(f"rover must be a RockerBogie, got {type(rover).__name__}")
        if not isinstance(noise, RoverNoise):
            raise ConfigError(f"noise must be a RoverNoise, got {type(noise).__name__}")
        self.rover = rover
        self.noise = noise
        #: Set here, so that a trial can tell a plugin built without this __init__.
        self.base_initialised = True
        self.reset()

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget everything: the next :meth:`step` starts a new run."""

    @abc.abstractmethod
    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        """Consume one measurement and return the six contact angles."""
