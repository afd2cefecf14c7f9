"""How wrong settings and mis-scaled sensors show in the filters' innovations, and what they cost.

    python scripts/model_fit_study.py                     # all; 8 terrains x 2 seeds
    python scripts/model_fit_study.py --estimators ekf --terrains 2 --cases "fit,front +1%"
    python scripts/model_fit_study.py --estimators "ekf[speed_scale_psd=1e-7]" --variants paper

``traction estimate`` runs a filter with the noise it estimates from the log itself
(:func:`~traction.estimation.log.estimate_noise`) and the ``--wheelbase`` it is given. This
runs ``ekf`` and ``ekf-map``, which learn the front speed's scale by default
(``speed_scale_std`` 0.05), and both taking the speeds as equally scaled (``ekf/no-scale``,
``ekf-map/no-scale``: ``speed_scale_std`` None), so on the *training* terrains of
``scripts/tune_pair_ekf.py`` (never the benchmark's), for the paper's noise and the gyro
variant, with the log or the settings altered as in ``CASES``. For each it prints the RMS
error of each wheel after 5 s (mean ± std over terrains and seeds) and the mean squared
normalised innovation of the pitch and of the pitch rate
(:meth:`~traction.estimation.gate.OutlierGate.innovation_means`; about 1 where the model
fits), with the share of runs over ``traction estimate``'s warning level
(:data:`~traction.cli.estimate.MISFIT_RATIO`). docs/results/estimation-model-fit.md holds
the run. An estimator given as ``NAME[key=value;key=value]`` runs with those settings
(converted as ``traction estimate --param`` converts them).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import re
import warnings
from collections.abc import Callable

import numpy as np
from speed_gap_study import _noise, _terrains, training_parser  # scripts/speed_gap_study.py

from traction.cli.estimate import MISFIT_RATIO, declared_types, parse_params
from traction.errors import TractionError
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.gate import OutlierGate
from traction.estimation.log import PairLog, estimate_noise
from traction.estimation.stack import Sensor
from traction.sim.planar import measure


def _scaled_front(k: float) -> Callable[[PairLog], PairLog]:
    return lambda log: dataclasses.replace(log, v_front=k * log.v_front)


def _negated_pitch(log: PairLog) -> PairLog:
    rate = None if log.pitch_rate is None else -log.pitch_rate
    return dataclasses.replace(log, pitch=-log.pitch, pitch_rate=rate)


def _swapped(log: PairLog) -> PairLog:
    return dataclasses.replace(log, v_rear=log.v_front, v_front=log.v_rear)


def _same(log: PairLog) -> PairLog:
    return log


#: name: (what is done to the log, factor on the estimated noise's standard deviations, factor
#: on the wheelbase).
CASES: dict[str, tuple[Callable[[PairLog], PairLog], float, float]] = {
    "fit": (_same, 1.0, 1.0),
    "σ/2": (_same, 0.5, 1.0),
    "σ x2": (_same, 2.0, 1.0),
    "wheelbase x2": (_same, 1.0, 2.0),
    "wheelbase /2": (_same, 1.0, 0.5),
    "pitch negated": (_negated_pitch, 1.0, 1.0),
    "speeds swapped": (_swapped, 1.0, 1.0),
    "front +0.5%": (_scaled_front(1.005), 1.0, 1.0),
    "front +1%": (_scaled_front(1.01), 1.0, 1.0),
    "front +2%": (_scaled_front(1.02), 1.0, 1.0),
    "front +5%": (_scaled_front(1.05), 1.0, 1.0),
    "front -1%": (_scaled_front(0.99), 1.0, 1.0),
    "front -5%": (_scaled_front(0.95), 1.0, 1.0),
}
VARIANTS = ("paper", "gyro")
#: Estimator labels with settings: the pair filters taking the speeds as equally scaled.
CONFIGURED: dict[str, tuple[str, dict[str, object]]] = {
    "ekf/no-scale": ("ekf", {"speed_scale_std": None}),
    "ekf-map/no-scale": ("ekf-map", {"speed_scale_std": None}),
}
#: ``NAME[key=value;key=value]``: a registered estimator with settings.
_WITH_SETTINGS = re.compile(r"(?P<name>[^\[\]]+)\[(?P<settings>[^\[\]]*)\]")


def resolve(label: str) -> tuple[str, dict[str, object]]:
    """The registered name and settings an ``--estimators`` label stands for: one of
    :data:`CONFIGURED`, ``NAME[key=value;key=value]``, or a registered name."""
    if label in CONFIGURED:
        return CONFIGURED[label]
    match = _WITH_SETTINGS.fullmatch(label)
    if match is None:
        return label, {}
    name = match["name"]
    items = tuple(item for item in match["settings"].split(";") if item.strip())
    return name, parse_params(items, declared_types(PAIR_ESTIMATORS.get(name)))


def _run(job: tuple[str, str, str, int, int, int]) -> tuple[float, float, float, float]:
    """(rear RMS [deg], front RMS [deg], pitch mean ratio, pitch-rate mean ratio or NaN)."""
    name, variant, case, terrain_count, terrain, seed = job
    warnings.simplefilter("ignore")
    truth = _terrains(terrain_count)[terrain]
    log = measure(truth, _noise(truth, variant), np.random.default_rng([2000 + seed, terrain]))
    alter, noise_factor, wheelbase_factor = CASES[case]
    altered = alter(log)
    guessed = estimate_noise(altered)
    noise = SensorNoise(
        noise_factor * guessed.pitch_std,
        noise_factor * guessed.speed_std,
        None if guessed.pitch_rate_std is None else noise_factor * guessed.pitch_rate_std,
    )
    registered, params = resolve(name)
    est = PAIR_ESTIMATORS.make(registered, wheelbase_factor * 1.0, noise, **params)
    result = est.run(altered)
    rear, front = result.rms_error(log, after=5.0)  # against the true angles
    gate = getattr(est, "gate", None)
    if not isinstance(gate, OutlierGate):
        raise SystemExit(f"{name} has no outlier gate, so no innovation statistics")
    means = gate.innovation_means()
    pitch = means.get(Sensor.PITCH, (math.nan, 0))[0]
    rate = means.get(Sensor.PITCH_RATE, (math.nan, 0))[0]
    return math.degrees(rear), math.degrees(front), pitch, rate


def main() -> None:
    parser = training_parser(__doc__)
    parser.add_argument(
        "--estimators",
        default="ekf/no-scale,ekf-map/no-scale,ekf,ekf-map",
        help="pair estimators: registered names, CONFIGURED, or NAME[key=value;...]",
    )
    parser.add_argument("--variants", default=",".join(VARIANTS), help="noise variants")
    parser.add_argument("--cases", default=",".join(CASES), help="cases (CASES)")
    args = parser.parse_args()
    cases = args.cases.split(",")
    if unknown := sorted(set(cases) - set(CASES)):
        parser.error(f"unknown cases {unknown}: choose from {', '.join(CASES)}")
    names, variants = args.estimators.split(","), args.variants.split(",")
    for name in names:  # fail before the pool starts
        try:
            registered, params = resolve(name)
            PAIR_ESTIMATORS.make(registered, 1.0, SensorNoise(0.05, 0.01), **params)
        except TractionError as exc:
            parser.error(f"--estimators {name}: {exc}")
    cells = [(n, v, c) for n in names for v in variants for c in cases]
    runs = [(t, s) for t in range(args.terrains) for s in range(args.seeds)]
    jobs = [(*cell, args.terrains, t, s) for cell in cells for t, s in runs]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_run, jobs, chunksize=2)
    n = len(runs)
    print(
        f"{args.terrains} terrains x {args.seeds} seeds per cell; RMS after 5 s, mean ± std; "
        f"innovation ratio: mean (min-max); over: runs above {MISFIT_RATIO:g}\n"
    )
    print(
        "| estimator | noise | case | rear [deg] | front [deg] | pitch ratio | rate ratio | over |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for i, (name, variant, case) in enumerate(cells):
        a = np.array(scores[i * n : (i + 1) * n])
        over = int(np.count_nonzero(np.nanmax(a[:, 2:], axis=1) > MISFIT_RATIO))

        def ratio(col: np.ndarray) -> str:
            if np.all(np.isnan(col)):
                return "-"
            return f"{np.mean(col):.2f} ({np.min(col):.2f}-{np.max(col):.2f})"

        print(
            f"| {name} | {variant} | {case} | {a[:, 0].mean():.2f} ± {a[:, 0].std():.2f} | "
            f"{a[:, 1].mean():.2f} ± {a[:, 1].std():.2f} | {ratio(a[:, 2])} | "
            f"{ratio(a[:, 3])} | {over}/{n} |"
        )


if __name__ == "__main__":
    main()
