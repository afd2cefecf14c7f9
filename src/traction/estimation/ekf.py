"""The project's contact-angle EKF: kinematic process model, rigidity constraint, terrain memory.

Where the paper's filter treats the contact angles as random walks observed through the closed
form (whose pitch rate must come from differentiating a noisy pitch), this filter puts the
kinematics into the model itself:

* **Process.** The pitch is propagated by Eq. (2),
  ``α̇ = (v2 sin(γ2 − α) − v1 sin(γ1 − α)) / l``, so the pitch measurements inform the contact
  angles directly and no pitch rate is needed. Each contact angle follows the terrain's curvature,
  ``γ̇ = κ v``, with the curvature a random walk *in distance travelled* (terrain continuity: a
  stationary vehicle's angles do not drift). The speeds are random walks.
* **Rigidity constraint.** Eq. (1), ``v1 cos(γ1 − α) − v2 cos(γ2 − α) = 0``, is a
  pseudo-measurement of zero: the speed ratio then informs ``|γ − α|`` without any closed form,
  and no degenerate case needs special handling.
* **Chord rule.** The pitch is the mean direction of the wheel-centre path between the wheels.
  Integrating a cubic (Hermite) slope profile through both ends gives
  ``α ≈ (γ1 + γ2)/2 + l (κ1 − κ2)/12``, a pseudo-measurement that makes the common mode of the
  two angles observable (without it both angles drift together wherever α̇ ≈ 0 and v2 ≈ v1).
  The rule's error is a property of the ground between the wheels (largest where a corner lies
  between them), which changes only as the vehicle moves. With ``chord_length`` set the rule's
  information is counted per distance travelled instead of per step, so a vehicle creeping or
  standing over a corner does not become ever more certain of the rule's wrong answer. With
  ``chord_gate`` set (off by default) the terrain memory checks the rule: where the ground a
  wheel remembers between the two says the rule is wrong (a step's face between them), it
  is left out of that step.
* **Terrain memory.** A wheel rolls over ground the other wheel crossed one wheelbase of travel
  earlier. Each wheel's angle estimate is stored against its horizontal position (from odometry);
  when the other wheel reaches that position the stored angle and curvature become a
  pseudo-measurement, with an inflated variance because successive stored values are correlated.
  Reversing works the same way with the roles swapped.

* **Sign hypotheses.** Eq. (1) sees the front relative angle ``θ2 = γ2 − α`` only through its
  cosine, so where θ2 crosses zero the posterior has two modes, ``±|θ2|``, which only the pitch
  dynamics tell apart, a little later. One EKF linearised on the wrong mode locks onto the
  mirror image. So while the sign of θ̂2 is within ``split_sigmas`` standard deviations of
  uncertain, the filter runs as a two-component Gaussian sum: the prior is split along θ2 into
  two moment-preserving halves (means ``±split_delta·σ``, variance ``(1 − split_delta²)·σ²``),
  each component is updated on its own side (both with the same terrain-memory readings), the
  weights follow the measurement likelihoods, and a component is dropped below
  ``prune_weight`` or merged with the other once both sit on the same side and closer than
  ``merge_sigmas`` σ. The estimate is the mixture's mean and spread. The split is along the
  *leading* wheel's relative angle: the front wheel's going forward, the rear wheel's
  reversing (the trailing wheel's sign comes with its terrain memory). Without the split the sign is
  left to the *sign gate*, which weakens Eq. (1) near θ ≈ 0 instead. The RTS smoother runs
  over the history of the component most probable at the end (a split counts as part of that
  step's update, a merge replaces that step's posterior). The mixture's arithmetic is in
  :mod:`traction.estimation.mixture`; the reading budgets (per second, per distance, the
  bucket) in :mod:`traction.estimation.budget`.

State ``x = [α, v1, v2, γ1, γ2, κ1, κ2, b]`` in [rad, m/s, m/s, rad, rad, 1/m, 1/m, 1], where
``b`` is the log of the front speed reading's scale against the rear's (``speed_scale_std``;
without it, ``speed_scale_std=None``, the state stops at ``κ2``); measurements ``[α, v1,
e^b v2]``, the measured pitch rate when there is one, the rigidity constraint and the chord
rule and the terrain-memory pseudo-measurements, stacked into one filterpy update per step.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..checks import is_finite_number
from ..errors import ConfigError
from .base import check_time_stamp, check_wheelbase, is_real_number
from .budget import DistanceCount, ReadingBucket, reading_weakening
from .gate import OutlierGate
from .kalman import (
    SPEED_SCALE_STD,
    UNKNOWN_ANGLE_STD,
    KalmanPairEstimator,
    PropagatedEKF,
    check_log_scale,
    step_status,
)
from .memory import MEMORY_HORIZON, MemoryOffset, TerrainMemory
from .mixture import Hypothesis, merge, moments, normalise, relative_angle, split, weigh
from .slip import Forkable, SlipTest
from .stack import KalmanStep, MeasurementStack, Sensor
from .stops import StopDetector
from .types import EstimateStatus, PairEstimate, PairMeasurement, SensorNoise

__all__ = ["ContactEKF"]

_A, _V1, _V2, _G1, _G2, _K1, _K2 = range(7)
_DIM = 7
#: With ``speed_scale_std``, the eighth state: the log of the front speed reading's scale
#: against the rear's.
_B = 7
_LOG_2PI = math.log(2.0 * math.pi)

#: One terrain-memory reading: (angle index, curvature index, γ [rad], var γ, κ [1/m], var κ).
_Reading = tuple[int, int, float, float, float, float]


#: Seconds without a wheel-speed reading after which the terrain memory's bucket
#: (``memory_burst``) rests and the memory is read as counted per second: the filter's
#: predicted travel drifts in a long gap (5 s, as the speed check's
#: :attr:`~traction.estimation.kalman.KalmanPairEstimator.SPEED_CHECK_GAP`).
BUCKET_GAP = 5.0
#: A wheel's memory readings more than this many memory cells of travel apart end a run of
#: them, for the memory offset (``memory_offset_length``): the offset fades over the gap and
#: the first reading back counts only its own step's travel. Closer readings (a log whose
#: step is longer than a cell reads the memory only on some steps) count every metre between.
_OFFSET_GAP_CELLS = 4


def _pitch_density(stack: MeasurementStack, kf: ExtendedKalmanFilter) -> float | None:
    """The log predictive density of the pitch reading in the update ``kf`` just ran with
    ``stack`` (its first row, where the pitch was read and kept), or None."""
    if not len(stack) or stack.sensor[0] != Sensor.PITCH:
        return None
    y, s = float(kf.y[0, 0]), float(kf.S[0, 0])
    return -0.5 * (y * y / s + math.log(s) + _LOG_2PI)


class ContactEKF(KalmanPairEstimator):
    """The project's best online contact-angle estimator (see the module docstring).

    Args:
        wheelbase: Wheel-centre distance l in [m].
        noise: Sensor noise used for R.
        curvature_psd: Growth of the curvature variance per distance travelled, in units of the
            wheelbase: ``curvature_psd / l³`` in [1/m³]. (Terrain features scale with the
            vehicle: curvature goes as 1/l and distance as l, so one default fits a 1 m test
            vehicle and a 0.14 m bogie. Where the ground does not scale with the vehicle, set
            it to ``1.5 · (1.6 l / λ)³`` for ground whose shortest features are λ long: a
            0.2 m pair on the benchmark's 1.6 m waves took 4.16° to 1.80° front RMS with
            0.012, docs/results/estimation-regimes.md.)
        angle_psd: Extra growth of the angle variance per distance travelled, in units of the
            wheelbase: ``angle_psd / l`` in [rad²/m].
        speed_psd: Spectral density of the speed random walk, in [(m/s)²/s].
        pitch_psd: Model error of the pitch propagation, in [rad²/s].
        rigidity_scale: Standard deviation of the rigidity constraint as a multiple of the speed
            noise (dimensionless). Eq. (1) is exact, but it is nearly quadratic in the angles
            where γ ≈ α, and a tight linearised constraint can lock the EKF onto the mirrored
            (wrong-sign) solution; a few σ_v keeps it robust.
        memory: Whether to use the terrain memory.
        memory_cell: Terrain-memory cell length as a fraction of the wheelbase.
        memory_inflation: Factor on the remembered variances (their errors are correlated from
            one step to the next, so each reading is worth less than its variance says).
        memory_rate: Most independent memory readings per second, in [Hz]: at a higher sample
            rate each reading's variance is scaled by ``rate / memory_rate`` (see
            :func:`~traction.estimation.stack.reading_weakening`), so the memory weighs as
            much per second as at this rate, where ``memory_inflation`` was tuned. While both
            wheels stand still (``stop_sigmas``) it is not read at all: each reading would
            repeat the same cells' errors, and the pair would converge to them (the Sojourner
            stalled at a face: docs/results/closed-loop-stall.md). None to read every sample
            fully (standing too, with ``memory_length`` None; the way before session 10).
            With ``memory_length`` and ``memory_burst`` (the defaults) it caps how fast the
            saved readings are spent, so a pair that keeps up reads the memory as counted per
            second.
        memory_length: Pay for the memory by distance: one full reading per this fraction
            of the wheelbase of travel (dimensionless); None (with ``memory_burst`` None) to
            count it per second alone (``memory_rate``), the way before session 28. A
            remembered cell's error repeats for as long as the wheel stands on it, so one
            reading per ``memory_length · l`` of travel is what it is worth; read per second,
            a crawling wheel reads the same cell many times over and follows it (see
            :meth:`_chord_step`, which counts the chord rule the same way): at a tenth of the
            paper benchmark's speed (0.02 m/s) the per-second count gave 13.0° / 18.4° where
            the memory off gave 0.88° / 1.69° and the default 0.86° / 1.66°
            (docs/results/estimation-memory-speed.md). 0.004 by default: the benchmark's
            travel per sample, so that there the memory reads as it was tuned. Without the
            bucket (``memory_burst`` None) it cost the rover's ``rough`` 13 % of slip at
            0.004 and 55 % at 0.0071 (docs/results/closed-loop-stall.md).
        memory_burst: With ``memory_length``: the travel, as a fraction of the wheelbase
            (dimensionless), whose readings the memory may save up and spend faster, at up to
            ``memory_rate`` per second: a token bucket that gains one reading per
            ``memory_length · l`` of travel, holds at most ``memory_burst / memory_length``,
            and pays for each moving step's reading with its weight, whether or not the
            memory holds anything there yet (the factor on the reading's variance is one
            over what it spends, at most 100; nothing is read while both wheels stand still
            or with an empty bucket; after more than :data:`BUCKET_GAP` without a speed
            reading, whose travel is a guess, it reads as per second and leaves the bucket
            as it is). A pair that keeps up with one reading per step reads the memory
            exactly as counted per second; one crawling for longer than the bucket lasts
            reads it per distance. 1 wheelbase by default (the rover chain too, with
            ``memory_length`` 0.0071); None for no bucket, each reading paid for as travelled
            (docs/results/estimation-memory-speed.md).
        memory_offset_length: Take each remembered angle less its learned offset: the
            travel, as a fraction of the wheelbase (dimensionless), over which a wheel's
            memory readings learn their mean disagreement with the filter's predicted angle
            (an exponential mean, :class:`~.memory.MemoryOffset`). The memory then hands the wheel
            the terrain's shape and leaves its level to the wheel's own sensors; the loop it
            closes around the pair passes on slow errors, the level's, wheelbase after
            wheelbase. Over a stretch of more than four memory cells without readings (the
            first wheelbase, where nothing is remembered yet) the offset fades, and the first
            reading back counts only its own step's travel; shorter gaps count whole. None
            (off) by default: on the benchmark 1.0 cost the rear wheel 0.03° (6 seeds, 0.86°
            against 0.83°), and the front gained 0.01°. The rover chain sets 1.0: in closed loop
            the Sojourner's incline slipped 13 % less (24 seeds, a paired 95 % interval of
            ±12 %) and the fsrl-microrover's ``step`` 6 % less, ``rough`` as much as before
            (+3 %, 40 seeds, within the noise; docs/results/closed-loop-stall.md).
        odometry_std: Relative position error per metre of travel, for the memory lookup [m/m].
        chord_std: Standard deviation of the chord rule, in [rad]; None to leave it out.
        chord_length: Correlation length of the chord rule's error, as a fraction of the
            wheelbase (dimensionless); None to treat it as white. The error depends on the
            ground between the wheels, so one step's reading repeats the last one's unless
            the vehicle has moved: with a length set, the rule is read once the travel ``d``
            [m] since its last reading is at least ``chord_length · l / 100``, with the
            variance ``chord_std² · max(1, chord_length · l / d)``: one full reading per
            ``chord_length · l`` of travel, none while standing (see :meth:`_chord_step`).
            None by default: on the smooth training terrains the white rule was as accurate
            or better, with and without a gyro; on the rover's rough training terrains 0.1
            was, and the rover chain sets it (docs/results/estimation-training.md).
        chord_gate: The terrain memory's check on the chord rule, in standard deviations
            ``chord_std`` (dimensionless): the rule is left out of a step where the ground a
            wheel remembers between the two predicts its error beyond this
            (:meth:`_checked_chord_var`); None not to check it. The rule assumes a smooth
            slope profile between the wheels; across a step's face, both wheels on level
            ground, it reads the chord's climb as a slope under both wheels. Needs
            ``memory``. None (off) by default: on planar steps it lowered the error while
            the face lay between the wheels at the rover's bogie scale, but raised it over
            the whole run at the paper's scale, and in closed loop it was mixed
            (docs/results/chord-check.md).
        sign_gate: How strongly the rigidity constraint is weakened while the sign of a relative
            angle is uncertain (dimensionless, 0 to never weaken it). None (the default): 0 with
            sign hypotheses, 1 without. It must be 0 with sign hypotheses: an inflated R changes
            a component's likelihood and would bias the weights.
        sign_hypotheses: Whether to split into two sign hypotheses while the front relative
            angle's sign is uncertain (see the module docstring); off, the sign gate alone.
        split_sigmas: Split while ``|θ̂2| < split_sigmas · σ(θ2)`` (dimensionless).
        split_delta: Offset of the two halves, in σ(θ2), between 0 and 1 (dimensionless).
        prune_weight: Drop a component whose weight falls below this (dimensionless).
        merge_sigmas: Merge the two components once they are on the same side of the pitch and
            closer than this many σ(θ2) (dimensionless).
        initial_angle_std: Prior standard deviation of both contact angles about the pitch when
            the filter starts (the flat-ground guess), in [rad].
        outlier_sigmas: Leave a sensor reading (pitch, a speed, the pitch rate) out of the
            update where its innovation exceeds this many of its standard deviations
            (dimensionless; None never to). See :class:`~traction.estimation.gate.OutlierGate`.
        outlier_hold: Longest run of one sensor's rejections, in [s]; a sensor still
            disagreeing after that is believed again.
        stop_sigmas: A wheel whose mean speed reading over the last 0.5 s is within this many
            of the mean's σ of zero counts as stopped: the Jacobians are taken at zero speed
            for it (dimensionless, 0 never to; see :meth:`_linearisation_speed` and
            :class:`~traction.estimation.stops.StopDetector`).
        speed_scale_std: Prior spread of the front speed reading's scale against the rear's
            (the log of their ratio, dimensionless), which the filter then estimates as an
            eighth state: wheels of different radii or wear. The default is
            :data:`~traction.estimation.kalman.SPEED_SCALE_STD` (0.05); None: the two readings
            are taken as equally scaled. Eq. (1) sees the angles only through their cosines,
            so the speed ratio is nearly flat in them: front speeds read 1 % high give
            ``ekf`` 8.6° / 21.7° RMS on the training terrains with the paper's noise with
            None, 1.05° / 3.30° with 0.05; where the speeds agree, 0.62° / 2.16° and
            0.52° / 1.99°. Where the relative angles stay small (long waves) the scale and
            the angles trade off, and learning it costs about 0.3–0.5° of front RMS with
            the paper's noise (0.05° with a gyro) on perfectly scaled speeds
            (docs/results/estimation-model-fit.md, ``scripts/speed_scale_cost.py``).
        speed_scale_psd: Random walk of that log scale, in [1/s] (tyres wearing, loads
            shifting); None: 1e-8 (only with ``speed_scale_std``). A fresh start keeps the
            scale learned so far.
        speed_scale_mean: Prior mean of that scale (dimensionless; None: 1, only with
            ``speed_scale_std``): a scale learned on an earlier log from the same wheels
            (driving the same way: the learned value's small bias follows the leading
            wheel), passed with its ± as ``speed_scale_std``. Learning from the default
            prior costs most in the first 10–20 s; on the 3.5–4.9 m waves of
            ``scripts/speed_scale_cost.py`` with front speeds 1 % high, starting from a
            calibration took the front RMS from 5.82° to 2.90° (paper noise), and where the
            speeds agree from 1.72° to 1.59° (docs/results/estimation-model-fit.md).
        slip_test: Whether to test for a wheel slipping (:mod:`traction.estimation.slip`):
            where one wheel's speed jumps off the other's, a copy of the filter without that
            speed runs beside it, and where the pitch readings favour the copy the filter
            takes it over and holds the wheel out until it reads like the other again. Off
            by default. On the benchmark it never takes a copy over (the outputs are bit
            for bit those without it); a front or rear wheel reading 5–10 % high for 2 s
            leaves ``ekf`` at about its slip-free error from 7 s after the slip's start,
            where without the test it is 11–17° off at the front for the next 13 s (paper
            noise, docs/results/estimation-slip.md). Only a reading moving *up* starts a
            test (a driven wheel slipping, not a braked one skidding). A test costs a
            second filter for up to 3 s. In the rover's closed loop on ``rough`` it costs a
            little (mean slip 0.0115 against 0.0106, 12 seeds).

    The sign-mixture settings were chosen on the random training terrains of
    ``scripts/tune_pair_ekf.py --estimator ekf``, not on the benchmark terrain (grids in
    docs/results/estimation-training.md); the other defaults date from the first version.
    """

    name = "ekf"
    REAR, FRONT = _G1, _G2
    KEPT_COUNTERS = ("fresh_starts", "splits", "slip_tests", "slips")

    def __init__(
        self,
        wheelbase: float,
        noise: SensorNoise,
        *,
        curvature_psd: float = 1.5,
        angle_psd: float = 1e-4,
        speed_psd: float = 1e-3,
        pitch_psd: float = 1e-6,
        rigidity_scale: float = 3.0,
        memory: bool = True,
        memory_cell: float = 0.01,
        memory_inflation: float = 50.0,
        memory_rate: float | None = 50.0,
        odometry_std: float = 0.02,
        chord_std: float | None = math.radians(2.0),
        sign_gate: float | None = None,
        sign_hypotheses: bool = True,
        split_sigmas: float = 1.0,
        split_delta: float = 0.6,
        prune_weight: float = 1e-7,
        merge_sigmas: float = 0.5,
        initial_angle_std: float = math.radians(20.0),
        outlier_sigmas: float | None = 5.0,
        outlier_hold: float = 0.5,
        stop_sigmas: float = 3.0,
        chord_length: float | None = None,
        chord_gate: float | None = None,
        memory_length: float | None = 0.004,
        memory_burst: float | None = 1.0,
        memory_offset_length: float | None = None,
        speed_scale_std: float | None = SPEED_SCALE_STD,
        speed_scale_psd: float | None = None,
        speed_scale_mean: float | None = None,
        slip_test: bool = False,
    ) -> None:
        if not isinstance(slip_test, bool):
            raise ConfigError(f"slip_test must be True or False, got {slip_test!r}")
        for key, value in (
            ("curvature_psd", curvature_psd),
            ("angle_psd", angle_psd),
            ("speed_psd", speed_psd),
            ("pitch_psd", pitch_psd),
            ("memory_cell", memory_cell),
            ("memory_inflation", memory_inflation),
            ("odometry_std", odometry_std),
            ("rigidity_scale", rigidity_scale),
            ("split_sigmas", split_sigmas),
            ("merge_sigmas", merge_sigmas),
            ("initial_angle_std", initial_angle_std),
            *((("chord_std", chord_std),) if chord_std is not None else ()),
            *((("chord_length", chord_length),) if chord_length is not None else ()),
            *((("memory_length", memory_length),) if memory_length is not None else ()),
            *((("memory_burst", memory_burst),) if memory_burst is not None else ()),
            *(
                (("memory_offset_length", memory_offset_length),)
                if memory_offset_length is not None
                else ()
            ),
            *((("chord_gate", chord_gate),) if chord_gate is not None else ()),
            *((("memory_rate", memory_rate),) if memory_rate is not None else ()),
            *((("speed_scale_std", speed_scale_std),) if speed_scale_std is not None else ()),
        ):
            if not (is_finite_number(value) and value > 0):
                raise ConfigError(f"{key} must be a number > 0, got {value!r}")
        if not (is_real_number(split_delta) and 0.0 < split_delta < 1.0):
            raise ConfigError(f"split_delta must be between 0 and 1, got {split_delta!r}")
        if not (is_real_number(prune_weight) and 0.0 < prune_weight < 0.5):
            raise ConfigError(f"prune_weight must be between 0 and 0.5, got {prune_weight!r}")
        if sign_gate is None:
            sign_gate = 0.0 if sign_hypotheses else 1.0
        if not (is_finite_number(sign_gate) and sign_gate >= 0):
            raise ConfigError(f"sign_gate must be >= 0, got {sign_gate!r}")
        if sign_hypotheses and sign_gate > 0:
            raise ConfigError(
                "sign_gate must be 0 with sign_hypotheses=True (the gate's inflated R would bias "
                "the hypotheses' weights); leave sign_gate unset or pass sign_hypotheses=False"
            )
        self.curvature_psd = curvature_psd / wheelbase**3
        self.angle_psd = angle_psd / wheelbase
        self.speed_psd = speed_psd
        self.pitch_psd = pitch_psd
        self.rigidity_std = rigidity_scale * noise.speed_std
        if not (is_finite_number(stop_sigmas) and stop_sigmas >= 0):
            raise ConfigError(f"stop_sigmas must be a number >= 0, got {stop_sigmas!r}")
        #: Which wheels stand still (from the raw speed readings).
        self.stops = StopDetector(noise.speed_std, float(stop_sigmas))
        self.use_memory = memory
        self.memory_inflation = memory_inflation
        self.memory_rate = memory_rate
        #: This step's factor on the remembered variances (:func:`reading_weakening`), None
        #: not to read the memory this step.
        self._memory_weakening: float | None = 1.0
        self.odometry_std = odometry_std
        check_wheelbase(wheelbase)  # (the memory's sizes need it before the base's check)
        self.memory = TerrainMemory(memory_cell * wheelbase, MEMORY_HORIZON * wheelbase)
        self.chord_std = chord_std
        #: The chord rule's count per distance (None: white; :attr:`chord_distance`).
        self._chord_count = (
            None if chord_length is None else DistanceCount(float(chord_length) * wheelbase)
        )
        #: The chord rule's variance [rad²] this step, None where it is not read.
        self._chord_var: float | None = None
        self.chord_gate = None if chord_gate is None or not memory else float(chord_gate)
        #: The chord rule's variance [rad²] this step after the memory's check
        #: (:meth:`_checked_chord_var`), None where it is not read.
        self._chord_var_checked: float | None = None
        #: The last chord-rule error [rad] the memory predicted (NaN: none; diagnostics).
        self.chord_error = math.nan
        memory_distance = None if memory_length is None else float(memory_length) * wheelbase
        if memory_burst is not None and memory_length is None:
            raise ConfigError(
                f"memory_burst is {memory_burst!r} (by default 1.0, in the rover chain too) and "
                "needs memory_length, the travel that pays for one memory reading: to count "
                "the memory per second, pass memory_burst=none as well (on the command line "
                "-p memory_burst=none, or -p pair_params.memory_burst=none for a rover chain)"
            )
        if memory_burst is not None and memory_length is not None and memory_burst < memory_length:
            raise ConfigError(
                f"memory_burst ({memory_burst!r}) must be at least memory_length "
                f"({memory_length!r}): a bucket that holds less than one reading would weaken "
                "every reading (or never read the memory); pass memory_burst=none for no bucket"
            )
        #: The memory's bucket (``memory_burst``, holding ``memory_burst / memory_length``
        #: readings; None: none).
        self._memory_bucket = (
            None
            if memory_burst is None or memory_length is None or memory_distance is None
            else ReadingBucket(memory_distance, float(memory_burst) / float(memory_length))
        )
        #: The memory's count per distance without a bucket (None: a bucket, or per second).
        self._memory_count = (
            DistanceCount(memory_distance)
            if memory_distance is not None and self._memory_bucket is None
            else None
        )
        #: The remembered angles' learned offsets (``memory_offset_length`` times the
        #: wheelbase; None: off).
        self._memory_offset = (
            None
            if memory_offset_length is None
            else MemoryOffset(
                float(memory_offset_length) * wheelbase, _OFFSET_GAP_CELLS * self.memory.cell
            )
        )
        #: Seconds since the last row with a wheel speed, 0 on a row with one (set by
        #: :meth:`filter_step`; NaN before any).
        self._speedless = 0.0
        self.sign_gate = sign_gate
        self.sign_hypotheses = sign_hypotheses
        self.split_sigmas = split_sigmas
        self.split_delta = split_delta
        self.log_prune = math.log(prune_weight)
        self.merge_sigmas = merge_sigmas
        self.initial_angle_std = float(initial_angle_std)
        self._learn_speed_scale(speed_scale_std, speed_scale_psd, _B, speed_scale_mean)
        #: The state's dimension: 7, or 8 with the speed scale.
        self.dim = dim = _DIM if speed_scale_std is None else _DIM + 1
        # Chord rule: the pitch is the mean direction of the centre path between the wheels;
        # integrating a cubic (Hermite) slope profile gives α ≈ (γ1+γ2)/2 + l (κ1 − κ2)/12.
        chord = np.zeros(dim)
        chord[_A], chord[_G1], chord[_G2] = -1.0, 0.5, 0.5
        chord[_K1], chord[_K2] = wheelbase / 12.0, -wheelbase / 12.0
        self._chord_row = chord
        #: The outlier gate on the sensor readings (its ``rejected`` counts are diagnostics).
        self.gate = OutlierGate(outlier_sigmas, outlier_hold)
        self._stacks = (MeasurementStack(dim), MeasurementStack(dim))  # one per component
        self._dt = 0.0
        self._eye = np.eye(dim)
        self._Q = np.zeros((dim, dim))
        #: Whether the filter tests for a slipping wheel (``slip_test``).
        self.slip_test = slip_test
        #: The slip test, None without one (and in a test's twin).
        self._slip = SlipTest(noise.speed_std) if slip_test else None
        #: The log predictive density of the last step's pitch reading (NaN: none was read, or
        #: no slip test, which alone uses it; its twin has ``slip_test`` set too).
        self.pitch_loglik = math.nan
        super().__init__(wheelbase, noise)

    # -- settings read back (fixed at construction) -----------------------------------------
    @property
    def chord_distance(self) -> float | None:
        """The chord error's correlation length in [m] (``chord_length`` times the wheelbase;
        None: white)."""
        return None if self._chord_count is None else self._chord_count.length

    @property
    def memory_distance(self) -> float | None:
        """The travel [m] that pays for one memory reading (``memory_length`` times the
        wheelbase; None: counted per second)."""
        counted = self._memory_bucket or self._memory_count
        return None if counted is None else counted.length

    @property
    def memory_bucket(self) -> float | None:
        """The most memory readings the bucket holds (None: no bucket; ``memory_burst``)."""
        return None if self._memory_bucket is None else self._memory_bucket.capacity

    @property
    def memory_offset_distance(self) -> float | None:
        """The travel [m] over which the remembered angles' offset is learned (None: read
        them as remembered; ``memory_offset_length`` times the wheelbase)."""
        return None if self._memory_offset is None else self._memory_offset.length

    # -- model -------------------------------------------------------------------------------
    def rates(self, x: np.ndarray) -> np.ndarray:
        """Continuous-time state derivative ``ẋ = f(x)`` (column vector)."""
        a, v1, v2, g1, g2, k1, k2 = x[:_DIM, 0]
        out = np.zeros((self.dim, 1))
        out[_A, 0] = (v2 * math.sin(g2 - a) - v1 * math.sin(g1 - a)) / self.wheelbase
        out[_G1, 0] = k1 * v1
        out[_G2, 0] = k2 * v2
        return out

    def rates_jacobian(self, x: np.ndarray) -> np.ndarray:
        """``∂f/∂x`` at ``x``."""
        a, v1, v2, g1, g2, k1, k2 = x[:_DIM, 0]
        s1, c1 = math.sin(g1 - a), math.cos(g1 - a)
        s2, c2 = math.sin(g2 - a), math.cos(g2 - a)
        inv_l = 1.0 / self.wheelbase
        A = np.zeros((self.dim, self.dim))
        A[_A, _A] = (v1 * c1 - v2 * c2) * inv_l
        A[_A, _V1] = -s1 * inv_l
        A[_A, _V2] = s2 * inv_l
        A[_A, _G1] = -v1 * c1 * inv_l
        A[_A, _G2] = v2 * c2 * inv_l
        A[_G1, _V1], A[_G1, _K1] = k1, v1
        A[_G2, _V2], A[_G2, _K2] = k2, v2
        return A

    def propagate(self, x: np.ndarray) -> np.ndarray:
        """Advance the state by the current step (midpoint rule)."""
        dt = self._dt
        mid = x + 0.5 * dt * self.rates(x)
        return x + dt * self.rates(mid)

    def process_noise(self, x: np.ndarray, dt: float) -> np.ndarray:
        """Process noise over ``dt``: curvature and angle noise scale with distance travelled."""
        Q = np.zeros((self.dim, self.dim))
        Q[_A, _A] = self.pitch_psd * dt
        Q[_V1, _V1] = Q[_V2, _V2] = self.speed_psd * dt
        if self.dim > _DIM:
            Q[_B, _B] = self.speed_scale_psd * dt
        q = self.curvature_psd
        for g, k, v in ((_G1, _K1, x[_V1, 0]), (_G2, _K2, x[_V2, 0])):
            ds = abs(v) * dt
            sgn = 1.0 if v >= 0 else -1.0
            Q[g, g] = q * ds**3 / 3.0 + self.angle_psd * ds
            Q[g, k] = Q[k, g] = sgn * q * ds**2 / 2.0
            Q[k, k] = q * ds
        return Q

    # -- measurement model -------------------------------------------------------------------
    @staticmethod
    def rigidity(x: np.ndarray) -> float:
        """Eq. (1) residual ``v1 cos(γ1 − α) − v2 cos(γ2 − α)`` [m/s]."""
        a, v1, v2, g1, g2 = x[:5, 0]
        return float(v1 * math.cos(g1 - a) - v2 * math.cos(g2 - a))

    @staticmethod
    def rigidity_jacobian(x: np.ndarray) -> np.ndarray:
        """``∂ rigidity / ∂x`` (a row as long as the state)."""
        a, v1, v2, g1, g2 = x[:5, 0]
        s1, c1 = math.sin(g1 - a), math.cos(g1 - a)
        s2, c2 = math.sin(g2 - a), math.cos(g2 - a)
        row = np.zeros(x.shape[0])
        row[_A] = v1 * s1 - v2 * s2
        row[_V1] = c1
        row[_V2] = -c2
        row[_G1] = -v1 * s1
        row[_G2] = v2 * s2
        return row

    def _rigidity_var(self, xs: list[float], P: np.ndarray) -> float:
        """Variance of the rigidity pseudo-measurement, inflated while a relative angle's sign is
        uncertain.

        Eq. (1) depends on the relative angles θ = γ2 − α and β = α − γ1 only through their
        cosines: it cannot tell θ from −θ. Linearised about an estimate of the wrong sign it pulls
        the state further onto the mirrored solution, and near θ ≈ 0 a small error decides the
        sign. So while |θ̂| is within a few of its own standard deviations of zero, the constraint
        is weakened by ``1 + sign_gate · σ²/θ̂²`` (per wheel), leaving the sign to the pitch
        dynamics and the chord rule.
        """
        inflate = 1.0
        for g in (_G1, _G2):
            rel = xs[g] - xs[_A]
            var = float(P[g, g] + P[_A, _A] - 2.0 * P[g, _A])
            inflate += self.sign_gate * var / (rel * rel + 1e-12)
        return self.rigidity_std**2 * min(inflate, 1e6)

    def reset(self) -> None:
        super().reset()
        self._x_rear = 0.0
        #: The wheel centres' heights [m] for the memory (rear, front; from 0 at the start).
        self._heights = [0.0, 0.0]
        #: The last step's time step [s] (:meth:`elapsed`).
        self._step_dt = 0.0
        self.memory.clear()
        for budget in (self._memory_bucket, self._memory_count, self._memory_offset):
            if budget is not None:
                budget.clear()
        self.stops.clear()
        self._hypotheses: list[Hypothesis] = []
        #: The leading wheel's angle index (front going forward, rear reversing); it changes
        #: only once the rear speed is clearly past zero, so a stop does not make it flicker.
        self._lead = _G2
        #: The angle index the current pair of hypotheses was split on.
        self._split_on = _G2
        #: Number of sign splits since the last reset (diagnostics).
        self.splits = 0
        self.gate.reset()
        if self._chord_count is not None:
            self._chord_count.clear()
        #: The time stamp [s] of the last step (NaN before the first), to tell a repeated one.
        self._memory_stamp = math.nan
        self._chord_var = None
        self._chord_var_checked = None
        self.chord_error = math.nan
        #: Slip tests started and wheels found slipping (``slip_test``; diagnostics).
        self.slip_tests = 0
        self.slips = 0
        if self._slip is not None:
            self._slip.clear()

    def record(self, on: bool = True) -> None:
        super().record(on)
        for h in self._hypotheses:
            h.steps = [] if on else None
        if on and self._hypotheses:
            self.recording = max(self._hypotheses, key=lambda h: h.log_weight).steps

    # -- slip test (see traction.estimation.slip) -------------------------------------------
    def step(self, measurement: PairMeasurement) -> PairEstimate:
        """:meth:`KalmanPairEstimator.step`, inside the slip test where ``slip_test`` is on:
        where the test finds a wheel slipping, or this filter starts afresh during a test
        while the twin runs on, the step's estimate is the twin's."""
        self.pitch_loglik = math.nan
        test = self._slip
        if test is None:
            return super().step(measurement)
        test.before_step(self, measurement)
        trial = test.trial
        twin_estimate = None if trial is None else trial.twin.step(measurement)
        estimate = super().step(measurement)
        if (
            trial is not None
            and test.trial is None
            and estimate.status == EstimateStatus.RESTARTED
            and twin_estimate is not None
            and twin_estimate.status != EstimateStatus.RESTARTED
        ):
            # This filter broke down on the wheel's readings (a fresh start cleared the test)
            # while the twin without them ran on: the twin was right.
            test.take_over(self, trial)
            estimate = twin_estimate
        elif test.after_step(self, measurement) and twin_estimate is not None:
            estimate = twin_estimate
        test.observe(measurement)
        return estimate

    def fork(self) -> ContactEKF:
        """An independent copy of this filter with no slip test of its own (a slip test's
        twin). Recorded steps are shared with the copy, not copied: they never change once
        recorded, so a fork costs the same however long the recording."""
        test, self._slip = self._slip, None
        memo: dict[int, object] = {}
        for steps in (self.recording, *(h.steps for h in self._hypotheses)):
            if steps is not None and id(steps) not in memo:
                memo[id(steps)] = list(steps)
        try:
            return copy.deepcopy(self, memo)
        finally:
            self._slip = test

    def adopt(self, twin: Forkable) -> None:
        """Take over the whole state of ``twin`` (from :meth:`fork`), keeping this filter's
        slip test and its outlier gate's counts."""
        test, counts = self._slip, self.gate.counts()
        vars(self).update(vars(twin))
        self._slip = test
        # The rows so far were reported as this filter's gate decided: keep its counts.
        self.gate.restore_counts(counts)

    def running(self) -> bool:
        """Whether the filter has started from a complete row."""
        return self._kf is not None

    def start_filter(self, m: PairMeasurement) -> ExtendedKalmanFilter:
        kf = PropagatedEKF(self.dim, 3)
        x = [m.pitch, m.v_rear, m.v_front, m.pitch, m.pitch, 0.0, 0.0]
        sv = self.noise.speed_std
        spread = self.initial_angle_std
        var = [self.noise.pitch_std**2, sv**2, sv**2, spread**2, spread**2, 1.0, 1.0]
        if self.speed_scale_std is not None:
            # The prior's scale, or what the filter before this fresh start had learned; the
            # front speed state starts from its reading divided by it (the reading is e^b v2).
            b, b_var = self._scale_prior()
            x[_V2] = m.v_front / math.exp(b)
            x.append(b)
            var.append(b_var)
        kf.x = np.array([x]).T
        kf.P = np.diag(var)
        return kf

    def predict(self, kf: ExtendedKalmanFilter, dt: float) -> np.ndarray:
        F = self._predict_filter(kf, dt)
        self._x_rear += dt * self._rear_speed_x(kf.x)
        return F

    def update(self, kf: ExtendedKalmanFilter, m: PairMeasurement) -> EstimateStatus:
        stack = self._stacks[0]
        pitch = float(kf.x[_A, 0])
        self._chord_var_checked = self._checked_chord_var(pitch)
        readings = self._memory_readings(pitch, float(kf.x[_G1, 0]), float(kf.x[_G2, 0]))
        self._stack_rows(stack, kf, m, readings)
        rejected = self.gate.update(m.t, ((stack, kf),))
        if self.slip_test:
            density = _pitch_density(stack, kf)
            self.pitch_loglik = math.nan if density is None else density
        self._remember(kf.x[:, 0], kf.P.diagonal())
        return step_status(m, rejected, self.stops.both_stopped)

    @staticmethod
    def _rear_speed_x(x: np.ndarray) -> float:
        """Horizontal speed of the rear wheel centre, ``v1 cos γ1`` [m/s], of a state."""
        return float(x[_V1, 0]) * math.cos(float(x[_G1, 0]))

    def _front_x(self, pitch: float) -> float:
        """The front wheel centre's horizontal position [m] (odometry), at pitch ``pitch``."""
        return self._x_rear + self.wheelbase * math.cos(pitch)

    def _remember(self, x: np.ndarray, var: np.ndarray) -> None:
        """Write both wheels' angle and curvature (mean ``x``, variances ``var``) to memory,
        and with ``chord_gate`` the heights of their centres (advanced by ``v sin γ`` over the
        step: only their differences across a wheelbase are used, by the chord check)."""
        if not self.use_memory:
            return
        xs, vs = x.tolist(), var.tolist()
        front = self._front_x(xs[_A])
        dt, heights = self._step_dt, self._heights
        for wheel, pos, v, g, k in (
            (0, self._x_rear, _V1, _G1, _K1),
            (1, front, _V2, _G2, _K2),
        ):
            if self.chord_gate is not None:
                heights[wheel] += dt * xs[v] * math.sin(xs[g])
            self.memory.write(wheel, pos, xs[g], vs[g], xs[k], vs[k], heights[wheel])

    def _predict_filter(self, kf: ExtendedKalmanFilter, dt: float) -> np.ndarray:
        """Set F and Q for a step of ``dt`` [s] and predict one filter; return F."""
        # The same model as rates(), rates_jacobian(), propagate() and process_noise(), written
        # out in scalars: at this size numpy's per-call overhead, not arithmetic, sets the cost
        # (tests/test_estimators.py checks the two agree).
        xs = kf.x[:, 0].tolist()
        a, v1, v2, g1, g2, k1, k2 = xs[:_DIM]
        inv_l = 1.0 / self.wheelbase
        s1, c1 = math.sin(g1 - a), math.cos(g1 - a)
        s2, c2 = math.sin(g2 - a), math.cos(g2 - a)
        j1, j2 = self._linearisation_speed(v1, 0), self._linearisation_speed(v2, 1)
        F = self._eye.copy()
        F[_A, _A] += dt * (j1 * c1 - j2 * c2) * inv_l
        F[_A, _V1] = -dt * s1 * inv_l
        F[_A, _V2] = dt * s2 * inv_l
        F[_A, _G1] = -dt * j1 * c1 * inv_l
        F[_A, _G2] = dt * j2 * c2 * inv_l
        F[_G1, _V1], F[_G1, _K1] = dt * k1, dt * j1
        F[_G2, _V2], F[_G2, _K2] = dt * k2, dt * j2
        # Midpoint rule: only α, γ1 and γ2 move.
        h = 0.5 * dt
        am = a + h * (v2 * s2 - v1 * s1) * inv_l
        g1m, g2m = g1 + h * k1 * v1, g2 + h * k2 * v2
        a_next = a + dt * (v2 * math.sin(g2m - am) - v1 * math.sin(g1m - am)) * inv_l
        nxt = [[a_next], [v1], [v2], [g1 + dt * k1 * v1], [g2 + dt * k2 * v2], [k1], [k2]]
        Q = self._Q
        if self.dim > _DIM:
            nxt.append([xs[_B]])
            Q[_B, _B] = self.speed_scale_psd * dt
        next_x = np.array(nxt)
        Q[_A, _A] = self.pitch_psd * dt
        Q[_V1, _V1] = Q[_V2, _V2] = self.speed_psd * dt
        q = self.curvature_psd
        for g, k, v in ((_G1, _K1, v1), (_G2, _K2, v2)):
            ds = abs(v) * dt
            Q[g, g] = q * ds**3 / 3.0 + self.angle_psd * ds
            Q[g, k] = Q[k, g] = (q if v >= 0 else -q) * ds**2 / 2.0
            Q[k, k] = q * ds
        kf.F, kf.Q = F, Q
        if isinstance(kf, PropagatedEKF):
            kf.x_next = next_x
        kf.predict()
        return F

    def _linearisation_speed(self, v: float, wheel: int) -> float:
        """The speed [m/s] of wheel ``wheel`` (0 rear, 1 front) the Jacobians are taken at: the
        estimate ``v``, or 0 where the wheel stands still (:attr:`stops`).

        A stopped wheel's angle cannot be observed: Eq. (1), Eq. (2) and ``γ̇ = κ v`` see it
        only through ``v``. Linearised at an estimated speed that is noise (a few mm/s either
        way), the pitch rate's noise would be read as information on the angle, step after
        step: a gyro-equipped filter standing still for 5 s drifted by 14° while its σ shrank
        from 20° to 8°. Taken at ``v = 0`` the rows and the propagation leave a stopped
        wheel's angle alone (the pitch, and a white chord rule, still fix their common mode;
        a chord rule counted per distance is not read while standing).
        """
        return 0.0 if self.stops.stopped(wheel) else v

    def _memory_readings(
        self, pitch: float, angle_rear: float, angle_front: float
    ) -> list[_Reading]:
        """What the terrain memory holds for each wheel's current position, given the pitch
        [rad] that places the front wheel and the predicted angles [rad] (empty without
        memory or before any record).

        With ``memory_offset_length`` each remembered angle is read less its learned offset
        (:class:`~.memory.MemoryOffset`)."""
        weaken = self._memory_weakening
        if not self.use_memory or weaken is None:
            return []
        lag = self.odometry_std * self.wheelbase
        front = self._front_x(pitch)
        out: list[_Reading] = []
        for wheel, pos, g, k, angle in (
            (0, self._x_rear, _G1, _K1, angle_rear),
            (1, front, _G2, _K2, angle_front),
        ):
            seen = self.memory.read(wheel, pos)
            if seen is not None:
                gamma, gvar, kappa, kvar = seen
                if self._memory_offset is not None:
                    gamma -= self._memory_offset.learn(wheel, gamma - angle)
                inflate = self.memory_inflation
                gvar = weaken * (inflate * gvar + (kappa * lag) ** 2)
                out.append((g, k, gamma, gvar, kappa, weaken * (inflate * kvar)))
        return out

    def _checked_chord_var(self, pitch: float) -> float | None:
        """The chord rule's variance [rad²] this step after the terrain memory's check, given
        the pitch [rad] that places the front wheel (None where the rule is not read).

        Where a wheel has been at both wheels' places (the front wheel going forward, else the
        rear), its remembered heights and angles there predict the rule's error, ``δ``
        (:meth:`TerrainMemory.chord_error`); beyond ``chord_gate · chord_std`` the rule is
        left out of this step, and the remembered angle under the trailing wheel fixes the
        common mode of the two angles instead. On smooth ground ``δ`` is a fraction of a
        degree and the rule is read as before; with a step's face between the wheels it is
        the face's share of the pitch. Left out, not weakened: ``δ`` is the same from one
        step to the next, so a rule read at every step with a variance raised by ``δ²``
        still adds up to a confident wrong answer (on planar steps its error across the step
        fell by half where leaving it out took three quarters off, chord-check.md).
        """
        var = self._chord_var
        self.chord_error = math.nan
        if var is None or self.chord_std is None or self.chord_gate is None:
            return var
        front = self._front_x(pitch)
        error = self.memory.chord_error(1, self._x_rear, front)
        if error is None:
            error = self.memory.chord_error(0, self._x_rear, front)
        if error is None:
            return var
        self.chord_error = error
        return None if abs(error) > self.chord_gate * self.chord_std else var

    def _stack_rows(
        self,
        stack: MeasurementStack,
        kf: ExtendedKalmanFilter,
        m: PairMeasurement,
        readings: list[_Reading],
    ) -> None:
        """Stack every available measurement and the terrain-memory ``readings`` for one
        update of ``kf`` (linearised at its prior) into ``stack``."""
        x, P = kf.x, kf.P
        xs = x[:, 0].tolist()
        a, v1, v2, g1, g2 = xs[:5]
        stack.clear()
        sv2 = self.noise.speed_std**2
        if not math.isnan(m.pitch):
            stack.direct(_A, m.pitch, a, self.noise.pitch_std**2, Sensor.PITCH)
        if not math.isnan(m.v_rear):
            stack.direct(_V1, m.v_rear, v1, sv2, Sensor.V_REAR)
        if not math.isnan(m.v_front):
            if self.dim > _DIM:  # the reading is the front speed times the scale e^b
                scale = check_log_scale(xs[_B], self.name)
                row = stack.next_row()
                row[_V2], row[_B] = scale, scale * v2
                stack.push(m.v_front, scale * v2, sv2, Sensor.V_FRONT)
            else:
                stack.direct(_V2, m.v_front, v2, sv2, Sensor.V_FRONT)
        s1, c1 = math.sin(g1 - a), math.cos(g1 - a)
        s2, c2 = math.sin(g2 - a), math.cos(g2 - a)
        j1, j2 = self._linearisation_speed(v1, 0), self._linearisation_speed(v2, 1)
        if m.has_pitch_rate and self.noise.pitch_rate_std is not None:
            # Eq. (2), the first rows of rates() and rates_jacobian(), in scalars.
            inv_l = 1.0 / self.wheelbase
            row = stack.next_row()
            row[_A] = (j1 * c1 - j2 * c2) * inv_l
            row[_V1] = -s1 * inv_l
            row[_V2] = s2 * inv_l
            row[_G1] = -j1 * c1 * inv_l
            row[_G2] = j2 * c2 * inv_l
            rate = (v2 * s2 - v1 * s1) * inv_l
            stack.push(m.pitch_rate, rate, self.noise.pitch_rate_std**2, Sensor.PITCH_RATE)
        # The rigidity constraint (rigidity() and rigidity_jacobian(), in scalars).
        row = stack.next_row()
        row[_A] = j1 * s1 - j2 * s2
        row[_V1] = c1
        row[_V2] = -c2
        row[_G1] = -j1 * s1
        row[_G2] = j2 * s2
        stack.push(0.0, v1 * c1 - v2 * c2, self._rigidity_var(xs, P))
        if self._chord_var_checked is not None:
            k1, k2 = xs[_K1], xs[_K2]
            chord = -a + 0.5 * (g1 + g2) + self.wheelbase * (k1 - k2) / 12.0
            stack.add(self._chord_row, 0.0, chord, self._chord_var_checked)
        for g, k, gamma, gvar, kappa, kvar in readings:
            stack.direct(g, gamma, xs[g], gvar)
            stack.direct(k, kappa, xs[k], kvar)

    def elapsed(self, t: float) -> float:
        """As :meth:`KalmanPairEstimator.elapsed`, and advance the chord rule's travel (and the
        memory's, with ``memory_length``, and the memory offset's, with
        ``memory_offset_length``): call it once per step (both filter-step paths do)."""
        dt = super().elapsed(t)
        self._step_dt = dt
        counted = (
            self._chord_count is not None
            or self._memory_count is not None
            or self._memory_bucket is not None
            or self._memory_offset is not None
        )
        travel = self._travel(dt) if counted else 0.0
        if self._memory_offset is not None:
            self._memory_offset.advance(travel)
        self._chord_var = self._chord_step(travel)
        # A repeated time stamp (dt = 0 after the first step) reads the same ground again.
        repeated = t == self._memory_stamp
        self._memory_stamp = t
        if self._memory_bucket is not None:
            self._memory_weakening = self._spend_memory(dt, travel, repeated)
        elif self._memory_count is not None:
            self._memory_weakening = self._memory_count.weakening(travel)
        else:
            # So does every step while both wheels stand still: weighed per second, such a
            # reading adds nothing (None: no memory reading this step).
            same_ground = self.memory_rate is not None and (repeated or self.stops.both_stopped)
            self._memory_weakening = (
                None if same_ground else reading_weakening(dt, self.memory_rate)
            )
        return dt

    def _travel(self, dt: float) -> float:
        """The pair's travel over a step of ``dt`` [s], in [m]: ``(|v1| + |v2|) dt / 2``, the
        current filter's speeds [m/s], zero for a stopped wheel."""
        kf = self._kf
        if kf is None or dt <= 0:
            return 0.0
        v1 = self._linearisation_speed(float(kf.x[_V1, 0]), 0)
        v2 = self._linearisation_speed(float(kf.x[_V2, 0]), 1)
        return 0.5 * (abs(v1) + abs(v2)) * dt

    def _spend_memory(self, dt: float, travel: float, repeated: bool) -> float | None:
        """The memory bucket (``memory_burst``) over a step of ``dt`` [s] and ``travel``
        [m]: gain its readings and spend this step's reading's weight, at most
        ``memory_rate · dt`` (1 at or below that rate). Return the factor on the reading's
        variance, one over its weight, or None not to read: both wheels standing, a
        ``repeated`` time stamp, or less than 1/100 of a reading in the bucket. A row
        without a speed reading counts the travel the filter predicts, as any row (a log
        whose speeds come on every other row must pay for all its readings); past
        :data:`BUCKET_GAP` without speeds, whose prediction drifts (its speeds fell by
        30 % over a 15.5 s gap, and the bucket ran dry), the memory is read as counted per
        second and the bucket left as it is. So is a filter's first step, with no travel yet."""
        bucket = self._memory_bucket
        if bucket is None or repeated or self.stops.both_stopped:
            return None
        long_gap = not self._speedless <= BUCKET_GAP  # (NaN: no speed yet)
        if long_gap or dt <= 0.0:  # (dt 0 unrepeated: a filter's first step)
            return reading_weakening(dt, self.memory_rate)
        return bucket.spend(travel, 1.0 / reading_weakening(dt, self.memory_rate))

    def _chord_step(self, travel: float) -> float | None:
        """The chord rule's variance [rad²] for a step of ``travel`` [m] (:meth:`_travel`),
        or None not to read it: ``chord_std²`` every step (white), or without
        :attr:`chord_distance` counted per distance (:class:`~.budget.DistanceCount`: one full
        reading per ``chord_distance`` of travel, none while standing)."""
        if self.chord_std is None:
            return None
        var = self.chord_std**2
        if self._chord_count is None:
            return var
        weakening = self._chord_count.weakening(travel)
        return None if weakening is None else var * weakening

    # -- sign hypotheses (traction.estimation.mixture) ---------------------------------------
    def filter_step(self, measurement: PairMeasurement) -> PairEstimate:
        self.stops.add(measurement.t, measurement.v_rear, measurement.v_front)
        # How long this row is past the last with a wheel speed (0 on a row with one; NaN
        # before any), for the memory bucket.
        self._speedless = 0.0 if self.has_speed(measurement) else measurement.t - self._t_speeds
        if not self.sign_hypotheses:
            return super().filter_step(measurement)
        m = measurement
        if not self._hypotheses:
            check_time_stamp(math.nan, m.t)
            if not m.complete:
                p = 0.0 if math.isnan(m.pitch) else m.pitch
                if self.recording is not None:
                    self.recording.clear()
                return PairEstimate(
                    p, p, UNKNOWN_ANGLE_STD, UNKNOWN_ANGLE_STD, EstimateStatus.DROPOUT
                )
            self._kf = self.start_filter(m)
            self._t = m.t
            self._hypotheses = [Hypothesis(self._kf, 0.0, self.recording)]
        dt = self.elapsed(m.t)
        hs = self._hypotheses
        # Predict every component; the odometry follows the mixture.
        priors = []
        speed = 0.0
        for h in hs:
            F = self._predict_filter(h.kf, dt) if dt > 0 else np.eye(self.dim)
            speed += math.exp(h.log_weight) * self._rear_speed_x(h.kf.x)
            priors.append((F, h.kf.x.copy(), h.kf.P.copy()) if h.steps is not None else None)
        self._x_rear += dt * speed if dt > 0 else 0.0
        # The leading wheel meets new ground; the trailing one has the memory to fix its sign.
        # Decided on a clear speed only (three speed σ past zero), so a stop does not flip it.
        if abs(speed) > 3.0 * self.noise.speed_std:
            self._lead = _G2 if speed > 0 else _G1
        # Every component reads the memory at the same place (the mixture's front position), so
        # that all weigh the same measurements. (A split preserves the mixture's mean pitch.)
        weights = [math.exp(h.log_weight) for h in hs]
        pitch, angle_rear, angle_front = (
            sum(w * float(h.kf.x[i, 0]) for w, h in zip(weights, hs, strict=True))
            for i in (_A, _G1, _G2)
        )
        readings = self._memory_readings(pitch, angle_rear, angle_front)
        self._chord_var_checked = self._checked_chord_var(pitch)
        # Split a lone component whose leading sign is uncertain (the halves share its prior),
        # unless the leading wheel is back on remembered ground, whose reading fixes the sign.
        if len(hs) == 1 and not any(r[0] == self._lead for r in readings):
            theta, sd = relative_angle(hs[0].kf, self._lead, _A)
            if abs(theta) < self.split_sigmas * sd:
                hs = split(hs[0], self._lead, _A, self.split_delta)
                self.splits += 1
                self._split_on = self._lead
                priors = priors * 2
        # Update each component on its own side; weigh it by its measurement likelihood. A
        # sensor reading is left out only where every component finds it an outlier, so that
        # all weigh the same rows.
        stacks = self._stacks[: len(hs)]
        for h, stack in zip(hs, stacks, strict=True):
            self._stack_rows(stack, h.kf, m, readings)
        rejected = self.gate.update(
            m.t, [(stack, h.kf) for h, stack in zip(hs, stacks, strict=True)]
        )
        densities = []  # per component: its prior log weight plus the pitch's log density
        for h, stack in zip(hs, stacks, strict=True):
            rows = len(stack)
            if rows:
                density = _pitch_density(stack, h.kf) if self.slip_test else None
                if density is not None:
                    densities.append(h.log_weight + density)
                weigh(h, rows, self.name)
        self.pitch_loglik = math.nan
        if densities:
            top = max(densities)
            self.pitch_loglik = top + math.log(sum(math.exp(v - top) for v in densities))
        normalise(hs)
        for h, prior in zip(hs, priors, strict=True):
            if prior is not None and h.steps is not None:
                h.steps.append(KalmanStep.of(*prior, h.kf.x.copy(), h.kf.P.copy()))
        hs = [h for h in hs if h.log_weight >= self.log_prune]
        if len(hs) == 2:  # merged only on the angle the pair was split on
            hs = merge(hs, self._split_on, _A, self.merge_sigmas)
        normalise(hs)
        self._hypotheses = hs
        best = max(hs, key=lambda h: h.log_weight)
        self._kf = best.kf
        if best.steps is not None:
            self.recording = best.steps
        x, P = moments(hs) if len(hs) > 1 else (best.kf.x[:, 0], best.kf.P)
        self._remember(x, P.diagonal())
        status = step_status(m, rejected, self.stops.both_stopped)
        return PairEstimate(
            float(x[_G1]),
            float(x[_G2]),
            math.sqrt(max(float(P[_G1, _G1]), 0.0)),
            math.sqrt(max(float(P[_G2, _G2]), 0.0)),
            status,
        )
