"""The controller plugin interface and its command type."""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..checks import is_finite_number
from ..errors import ConfigError
from ..estimation.rover_types import RoverEstimate, RoverMeasurement, freeze_field
from ..rover import RockerBogie

__all__ = ["Command", "Controller", "check_period", "check_target_speed"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    """What a controller asks of the wheels at one step.

    Attributes:
        torques: Six wheel torques in [N·m], already saturated at the motor limit.
        net_force: Horizontal force the speed loop demanded, in [N] (NaN if none).
        qp_found: Per side (left, right), whether the traction QP found a distribution
            (True for controllers without a QP).
        qp_status: Per side, the QP's status string ("" without a QP).
        max_ratio: Per side, the optimised largest traction/normal ratio (NaN without a QP).
        fallback: Whether a fallback distribution replaced a failed QP on either side.
        solve_time: Wall time spent in the optimiser this step, in [s].
        model_angles: The six contact angles the force model used, in [rad]: the estimates,
            or what replaced them (traction-qp's stall observer); None for controllers
            without a force model.
    """

    torques: FloatArray
    net_force: float = math.nan
    qp_found: tuple[bool, bool] = (True, True)
    qp_status: tuple[str, str] = ("", "")
    max_ratio: tuple[float, float] = (math.nan, math.nan)
    fallback: bool = False
    solve_time: float = 0.0
    model_angles: FloatArray | None = None

    def __post_init__(self) -> None:
        freeze_field(self, "torques")
        freeze_field(self, "model_angles")


def check_period(dt: float) -> float:
    """``dt`` as a control period in [s]; raises :class:`ConfigError` unless finite and > 0
    (subclasses deriving default gains from ``dt`` call it before dividing by it)."""
    if not (is_finite_number(dt) and dt > 0):
        raise ConfigError(f"dt must be a positive period in [s], got {dt!r}")
    return float(dt)


def check_target_speed(target_speed: float) -> float:
    """``target_speed`` as a speed in [m/s]; raises :class:`ConfigError` unless finite (a NaN
    target is a caller's error, not numerical trouble: the speed loop would read it as full
    acceleration)."""
    if not is_finite_number(target_speed):
        raise ConfigError(f"target_speed must be a finite speed in [m/s], got {target_speed!r}")
    return float(target_speed)


class Controller(abc.ABC):
    """Turns measurements and contact-angle estimates into wheel torques.

    Plugins implement :meth:`reset` and :meth:`step`, are built as ``cls(rover, dt, **params)``,
    and load by name from the ``traction.controllers`` entry-point group (or as
    ``module:Class``). They must never raise inside the control loop on numerical trouble:
    report it in the :class:`Command` instead.

    Args:
        rover: The geometry and mass properties.
        dt: Control period in [s].
    """

    #: Registry name, set by each plugin.
    name: str = ""

    def __init__(self, rover: RockerBogie, dt: float) -> None:
        if not isinstance(rover, RockerBogie):
            raise ConfigError(f"rover must be a RockerBogie, got {type(rover).__name__}")
        self.rover = rover
        self.dt = check_period(dt)
        #: Set here, so that a trial can tell a plugin built without this __init__.
        self.base_initialised = True
        self.reset()

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget integrator states: the next :meth:`step` starts a new run."""

    @abc.abstractmethod
    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        """One control step towards ``target_speed`` [m/s] along the path."""

    def saturate(self, torques: FloatArray) -> FloatArray:
        """Clip torques to the motor limit (NaN becomes 0)."""
        limit = self.rover.motor_torque_limit
        return np.clip(np.nan_to_num(np.asarray(torques, float), nan=0.0), -limit, limit)
