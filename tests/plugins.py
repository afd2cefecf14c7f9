"""Test plugins (importable by worker processes as ``tests.plugins:…``)."""

from __future__ import annotations

import copy
import math

import numpy as np

from traction.control import Command, Controller
from traction.estimation import (
    EstimateStatus,
    Estimator,
    PairEstimate,
    PairEstimator,
    PairMeasurement,
    RoverEstimate,
    RoverMeasurement,
    RoverNoise,
    SensorNoise,
)
from traction.estimation.log import PairEstimates, PairLog
from traction.rover import RockerBogie


class ExplodingEstimator(Estimator):
    """Raises on the fifth step: a broken third-party plugin."""

    name = "exploding"

    def reset(self) -> None:
        self._n = 0

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        self._n += 1
        if self._n >= 5:
            raise RuntimeError("plugin bug")
        return RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)


class FailingPairEstimator(PairEstimator):
    """A pair-estimator plugin that raises on its third step."""

    name = "failing"

    def reset(self) -> None:
        self._n = 0

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        self._n += 1
        if self._n >= 3:
            raise ZeroDivisionError("plugin bug")
        return PairEstimate(0.0, 0.0, 1.0, 1.0, EstimateStatus.OK)


class NaNPairEstimator(FailingPairEstimator):
    """A pair-estimator plugin that outputs NaN (breaking the contract)."""

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        return PairEstimate(math.nan, 0.0, 1.0, 1.0, EstimateStatus.OK)


class EqualTorques(Controller):
    """The same torque on every wheel: the measured pitch's share of the weight, plus a
    proportional body-speed loop (``speed_kp`` in [1/s]); ignores the estimate."""

    name = "equal-torques"

    def __init__(self, rover: RockerBogie, dt: float, *, speed_kp: float = 4.0) -> None:
        self.speed_kp = speed_kp
        super().__init__(rover, dt)

    def reset(self) -> None:
        pass

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        rover = self.rover
        rates = measurement.wheel_rates[np.isfinite(measurement.wheel_rates)]
        speed = rover.wheel_radius * float(np.median(rates)) if rates.size else target_speed
        pitch = measurement.body_pitch if math.isfinite(measurement.body_pitch) else 0.0
        force = rover.total_mass * (
            rover.gravity * math.sin(pitch) + self.speed_kp * (target_speed - speed)
        )
        return Command(torques=self.saturate(np.full(6, rover.wheel_radius * force / 6.0)))


class ContractBreakingEstimator(Estimator):
    """Breaks the rover-estimator contract in the way ``fault`` names, from the third step."""

    name = "contract-breaking"

    def __init__(self, rover: RockerBogie, noise: object, *, fault: str = "shape") -> None:
        self.fault = fault
        super().__init__(rover, noise)  # type: ignore[arg-type]

    def reset(self) -> None:
        self._n = 0

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        self._n += 1
        ok = RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)
        if self._n < 3:
            return ok
        if self.fault == "shape":
            return RoverEstimate(np.zeros(4), np.ones(4), (EstimateStatus.OK,) * 4)
        if self.fault == "nan":
            return RoverEstimate(np.full(6, math.nan), np.ones(6), ok.status)
        if self.fault == "std":
            return RoverEstimate(np.zeros(6), -np.ones(6), ok.status)
        if self.fault == "status":
            return RoverEstimate(np.zeros(6), np.ones(6), ("fine",) * 6)  # type: ignore[arg-type]
        if self.fault == "degrees":
            return RoverEstimate(np.full(6, 12.0), np.ones(6), ok.status)
        if self.fault == "plain-status":  # EstimateStatus is a StrEnum: 'ok' reads as OK
            return RoverEstimate(np.zeros(6), np.ones(6), ("ok",) * 6)  # type: ignore[arg-type]
        return (np.zeros(6), np.ones(6))  # type: ignore[return-value]


class HugeTorques(EqualTorques):
    """Asks for a thousand times the motor limit on every wheel, without saturating."""

    name = "huge-torques"

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        return Command(torques=np.full(6, 1e3 * self.rover.motor_torque_limit))


class NaNTorques(EqualTorques):
    """Returns NaN torques."""

    name = "nan-torques"

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        return Command(torques=np.full(6, math.nan))


class BatchPairEstimator(PairEstimator):
    """A pair estimator overriding ``run(log)`` as the interface had it before ``progress``
    (a batch estimator): the flat-ground answer for every row."""

    name = "batch"

    def reset(self) -> None:
        pass

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        p = 0.0 if math.isnan(measurement.pitch) else measurement.pitch
        return PairEstimate(p, p, 0.1, 0.1, EstimateStatus.OK)

    def run(self, log: PairLog) -> PairEstimates:  # type: ignore[override]
        self.reset()
        steps = [self.step(m) for m in log.measurements()]
        return PairEstimates.from_steps(np.asarray(log.t, float), steps)


class TunablePairEstimator(BatchPairEstimator):
    """A pair estimator with a setting of its own, for a rover chain's ``pair_params``."""

    name = "tunable"

    def __init__(self, wheelbase: float, noise: SensorNoise, *, alpha: float = 0.5) -> None:
        self.alpha = alpha
        super().__init__(wheelbase, noise)


class BufferEstimator(Estimator):
    """Returns one buffer, updated in place, every step (the pitch as every angle)."""

    name = "buffer"

    def reset(self) -> None:
        self._buf = np.zeros(6)

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        if not math.isnan(measurement.body_pitch):
            self._buf[:] = measurement.body_pitch
        return RoverEstimate(self._buf, np.ones(6), (EstimateStatus.OK,) * 6)


class InPlaceEstimator(Estimator):
    """Scales its measurement's wheel rates in place (into wheel-centre speeds)."""

    name = "in-place"

    def reset(self) -> None:
        pass

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        v = measurement.wheel_rates
        v *= self.rover.wheel_radius
        return RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)


class LateAttributeEstimator(Estimator):
    """Sets what reset() uses after super().__init__() (which calls reset())."""

    name = "late-attribute"

    def __init__(self, rover: RockerBogie, noise: RoverNoise, *, gain: float = 1.0) -> None:
        super().__init__(rover, noise)
        self.gain = gain

    def reset(self) -> None:
        self._value = 0.0 * self.gain

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        return RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)


class PickyController(EqualTorques):
    """Refuses a gain <= 0 with a plain ValueError, as third-party code does."""

    name = "picky"

    def __init__(self, rover: RockerBogie, dt: float, *, gain: float = 1.0) -> None:
        if not gain > 0:
            raise ValueError(f"gain must be > 0, got {gain!r}")
        super().__init__(rover, dt)


class DitherController(EqualTorques):
    """Equal torques with a random dither: a random plugin, drawing from the ``rng`` it is
    given (a trial seeds it), which it rewinds on reset()."""

    name = "dither"

    def __init__(
        self,
        rover: RockerBogie,
        dt: float,
        *,
        dither: float = 0.01,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.dither = dither
        self._rng_start = copy.deepcopy(rng if rng is not None else np.random.default_rng())
        super().__init__(rover, dt)

    def reset(self) -> None:
        super().reset()
        self._rng = copy.deepcopy(self._rng_start)

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        cmd = super().step(measurement, estimate, target_speed)
        noise = self.dither * self._rng.standard_normal(6)
        return Command(torques=self.saturate(cmd.torques + noise))


class JitterPairEstimator(BatchPairEstimator):
    """The flat-ground answer plus a random jitter from the ``rng`` it is given."""

    name = "jitter"

    def __init__(
        self, wheelbase: float, noise: SensorNoise, *, rng: np.random.Generator | None = None
    ) -> None:
        self._rng_start = copy.deepcopy(rng if rng is not None else np.random.default_rng())
        super().__init__(wheelbase, noise)

    def reset(self) -> None:
        self._rng = copy.deepcopy(self._rng_start)

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        e = super().step(measurement)
        jitter = 0.01 * float(self._rng.standard_normal())
        return PairEstimate(e.gamma_rear + jitter, e.gamma_front, 0.1, 0.1, e.status)


class NoSuperController(EqualTorques):
    """Forgets to call the base class's __init__."""

    name = "no-super"

    def __init__(self, rover: RockerBogie, dt: float) -> None:
        self.speed_kp = 4.0


class SelfRoverController(EqualTorques):
    """Keeps the rover itself but skips the base class's __init__ (and so its reset())."""

    name = "self-rover"

    def __init__(self, rover: RockerBogie, dt: float) -> None:
        self.rover, self.dt, self.speed_kp = rover, dt, 4.0


class NeedsRngPairEstimator(JitterPairEstimator):
    """A random pair estimator whose rng has no default, with a setting of its own."""

    name = "needs-rng"

    def __init__(
        self, wheelbase: float, noise: SensorNoise, *, rng: np.random.Generator, gain: float = 1.0
    ) -> None:
        self.gain = gain
        super().__init__(wheelbase, noise, rng=rng)


class NoSuperPairEstimator(BatchPairEstimator):
    """Skips PairEstimator.__init__ (and so its reset())."""

    name = "no-super-pair"

    def __init__(self, wheelbase: float, noise: SensorNoise) -> None:
        self.noise = noise
