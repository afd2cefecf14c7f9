"""Analytic terrain profiles y(x) with exact height, slope and second derivative.

A profile is a smooth function of the horizontal path coordinate ``x`` [m]. It is the one source of
terrain shape for the exact planar ground truth (:mod:`traction.sim.planar`) and for the PyBullet
terrains (:mod:`traction.sim.terrain`), so that the truth and the simulated ground never disagree.

All methods accept scalars or numpy arrays.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

__all__ = [
    "Bumps",
    "FlatProfile",
    "FractalProfile",
    "Profile",
    "RampProfile",
    "SineProfile",
    "Sines",
    "StepProfile",
]

FloatArray = NDArray[np.float64]


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return value


class Profile(abc.ABC):
    """A terrain profile: height as a smooth function of the horizontal coordinate."""

    @abc.abstractmethod
    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``(y, dy/dx, d²y/dx²)`` at ``x`` [m]: height [m], slope [-], and [1/m]."""

    def height(self, x: ArrayLike) -> FloatArray:
        """Terrain height y(x) in [m], at horizontal positions ``x`` in [m]."""
        return self.derivatives(x)[0]

    def slope(self, x: ArrayLike) -> FloatArray:
        """Terrain slope dy/dx (dimensionless), at horizontal positions ``x`` in [m]."""
        return self.derivatives(x)[1]

    def angle(self, x: ArrayLike) -> FloatArray:
        """Terrain slope angle atan(dy/dx) in [rad]: the contact angle of a wheel touching at x."""
        return np.arctan(self.slope(x))

    def curvature(self, x: ArrayLike) -> FloatArray:
        """Signed curvature y'' / (1 + y'²)^{3/2} in [1/m], positive in dips."""
        _, d1, d2 = self.derivatives(x)
        return d2 / (1.0 + d1 * d1) ** 1.5

    def sharp_corners(self) -> tuple[float, ...]:
        """Where the profile has a corner with no rounding, concave or convex, x in [m]: its
        curvature there is infinite, which :meth:`curvature` (0 on either side) cannot show.
        None by default."""
        return ()

    def sharp_dips(self) -> tuple[float, ...]:
        """The concave ones of :meth:`sharp_corners` (where a wheel would touch two faces)."""
        return ()

    def curvature_probes(self) -> FloatArray:
        """Extra x [m] where the curvature peaks over a stretch too short for a regular
        sampling to be sure to see (a ramp's blend); empty by default."""
        return np.empty(0)


@dataclass(frozen=True)
class FlatProfile(Profile):
    """Level ground at height ``height`` [m]."""

    level: float = 0.0

    def __post_init__(self) -> None:
        _finite("level", self.level)

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = np.asarray(x, dtype=float)
        zero = np.zeros_like(x)
        return zero + self.level, zero, zero.copy()


@dataclass(frozen=True)
class RampProfile(Profile):
    """Flat ground, then a straight incline of angle ``incline`` [rad] from ``start`` [m].

    The corner is rounded over ``blend`` [m] (a cubic blend of the slope, so that y'' exists and is
    bounded); ``blend = 0`` gives a sharp corner, which the planar truth rejects for r > 0 and
    the PyBullet world's tangent-plane contact too where it is concave (the foot of an
    incline: a wheel there touches two faces); its mesh contact accepts it.

    Attributes:
        incline: Incline angle in [rad], in (−π/2, π/2).
        start: Horizontal position where the blend starts, in [m].
        blend: Horizontal length of the rounded transition, in [m].
        length: Horizontal length of the incline after the blend, in [m]; ``inf`` for no top. A
            finite length ends in a plateau, with a second blend of the same length.
    """

    incline: float
    start: float = 0.0
    blend: float = 0.1
    length: float = math.inf

    def __post_init__(self) -> None:
        _finite("incline", self.incline)
        _finite("start", self.start)
        _finite("blend", self.blend)
        if not -0.5 * math.pi < self.incline < 0.5 * math.pi:
            raise ConfigError(f"ramp incline must be in (-pi/2, pi/2) rad, got {self.incline!r}")
        if self.blend < 0.0:
            raise ConfigError(f"ramp blend must be >= 0 m, got {self.blend!r}")
        if not self.length > 0.0:
            raise ConfigError(f"ramp length must be > 0 m, got {self.length!r}")

    def _corner(
        self, x: FloatArray, x0: float, m: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Height, slope, y'' of a ramp of slope m from x0, with a smooth blend of length b."""
        b = self.blend
        u = x - x0
        if b == 0.0:
            on = u > 0.0
            return np.where(on, m * u, 0.0), np.where(on, m, 0.0), np.zeros_like(u)
        s = np.clip(u / b, 0.0, 1.0)
        # slope = m * (3s² − 2s³) on the blend; integrate for the height.
        slope = m * (3 * s**2 - 2 * s**3)
        d2 = m * (6 * s - 6 * s**2) / b
        h_blend = m * b * (s**3 - 0.5 * s**4)
        h = np.where(u >= b, m * b * 0.5 + m * (u - b), h_blend)
        return h, slope, d2

    def _corners(self) -> list[tuple[float, float]]:
        """Each corner's start [m] and change of slope."""
        m = math.tan(self.incline)
        out = [(self.start, m)]
        if math.isfinite(self.length):
            out.append((self.start + self.blend + self.length, -m))
        return out

    def sharp_corners(self) -> tuple[float, ...]:
        return () if self.blend > 0.0 else tuple(x0 for x0, _ in self._corners())

    def sharp_dips(self) -> tuple[float, ...]:
        if self.blend > 0.0:
            return ()
        return tuple(x0 for x0, change in self._corners() if change > 0.0)

    def curvature_probes(self) -> FloatArray:
        if self.blend == 0.0:
            return np.empty(0)
        s = np.linspace(0.0, 1.0, 1001)
        return np.concatenate([x0 + self.blend * s for x0, _ in self._corners()])

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = np.asarray(x, dtype=float)
        m = math.tan(self.incline)
        y, d1, d2 = self._corner(x, self.start, m)
        if math.isfinite(self.length):
            y2, e1, e2 = self._corner(x, self.start + self.blend + self.length, -m)
            y, d1, d2 = y + y2, d1 + e1, d2 + e2
        return y, d1, d2


@dataclass(frozen=True)
class SineProfile:
    """One sine component ``amplitude · sin(2π x / wavelength + phase)``.

    Attributes:
        amplitude: In [m].
        wavelength: In [m], positive.
        phase: In [rad].
    """

    amplitude: float
    wavelength: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "wavelength", "phase"):
            _finite(name, getattr(self, name))
        if self.wavelength <= 0.0:
            raise ConfigError(f"sine wavelength must be > 0 m, got {self.wavelength!r}")


@dataclass(frozen=True)
class Sines(Profile):
    """Undulating terrain: a sum of sines, optionally faded in from flat ground.

    Attributes:
        components: The sine components.
        start: Ground is flat for x < ``start`` [m] and fades into the sines over ``fade`` [m].
        fade: Length of the smooth fade-in in [m]; 0 means the sines start at x = −∞.
    """

    components: tuple[SineProfile, ...]
    start: float = 0.0
    fade: float = 0.0

    def __post_init__(self) -> None:
        if not self.components:
            raise ConfigError("a sines profile needs at least one component")
        _finite("start", self.start)
        _finite("fade", self.fade)
        if self.fade < 0.0:
            raise ConfigError(f"fade must be >= 0 m, got {self.fade!r}")

    @classmethod
    def of(
        cls,
        amplitudes: Sequence[float],
        wavelengths: Sequence[float],
        phases: Sequence[float] | None = None,
        start: float = 0.0,
        fade: float = 0.0,
    ) -> Sines:
        """Build from parallel sequences of amplitudes [m], wavelengths [m] and phases [rad]."""
        phases = list(phases) if phases is not None else [0.0] * len(amplitudes)
        if not len(amplitudes) == len(wavelengths) == len(phases):
            raise ConfigError("amplitudes, wavelengths and phases must have the same length")
        comps = tuple(
            SineProfile(a, w, p) for a, w, p in zip(amplitudes, wavelengths, phases, strict=True)
        )
        return cls(comps, start=start, fade=fade)

    @property
    def _arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, float]:
        """Amplitudes, wave numbers and phases as arrays, and the raw height at ``start``
        (computed once; the dataclass is frozen)."""
        cached = self.__dict__.get("_cached_arrays")
        if cached is None:
            amp = np.array([c.amplitude for c in self.components])
            k = np.array([2.0 * math.pi / c.wavelength for c in self.components])
            phase = np.array([c.phase for c in self.components])
            g0 = float(np.sum(amp * np.sin(k * self.start + phase)))
            cached = (amp, k, phase, g0)
            object.__setattr__(self, "_cached_arrays", cached)
        return cached

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = np.asarray(x, dtype=float)
        amp, k, phase, g0 = self._arrays
        # All components at once: (..., n) phases, one sin and one cos call.
        arg = x[..., None] * k + phase
        s, co = np.sin(arg), np.cos(arg)
        y = s @ amp
        d1 = co @ (amp * k)
        d2 = -(s @ (amp * k * k))
        if self.fade == 0.0:
            return y, d1, d2
        if np.all(x >= self.start + self.fade):  # past the fade-in: w = 1, w' = w'' = 0
            return y - g0, d1, d2
        # w(x): smoothstep (quintic) from 0 at start to 1 at start + fade; f = w·g.
        u = np.clip((x - self.start) / self.fade, 0.0, 1.0)
        w = u**3 * (10 - 15 * u + 6 * u**2)
        w1 = 30 * u**2 * (1 - u) ** 2 / self.fade
        w2 = 60 * u * (1 - u) * (1 - 2 * u) / self.fade**2
        # Subtract g(start) so that the fade starts at height 0 without a step.
        y0 = y - g0
        return w * y0, w1 * y0 + w * d1, w2 * y0 + 2 * w1 * d1 + w * d2

    def _raw_height_at_start(self) -> float:
        """Height of the raw sum of sines at ``start`` [m]."""
        return float(
            sum(
                c.amplitude * math.sin(2 * math.pi * self.start / c.wavelength + c.phase)
                for c in self.components
            )
        )


@dataclass(frozen=True)
class Bumps(Profile):
    """Flat ground with smooth raised-cosine bumps (or dips, with negative heights).

    Each bump ``i`` is ``heights[i] · cos²(π (x − centres[i]) / widths[i])`` for
    ``|x − centres[i]| < widths[i] / 2``, which has a continuous slope and a bounded y''.

    Attributes:
        centres: Bump centres in [m].
        heights: Bump heights in [m] (negative for dips).
        widths: Full bump widths in [m], positive.
    """

    centres: tuple[float, ...]
    heights: tuple[float, ...]
    widths: tuple[float, ...]

    def __post_init__(self) -> None:
        if not len(self.centres) == len(self.heights) == len(self.widths):
            raise ConfigError("bump centres, heights and widths must have the same length")
        for name in ("centres", "heights", "widths"):
            for v in getattr(self, name):
                _finite(name, v)
        if any(w <= 0.0 for w in self.widths):
            raise ConfigError(f"bump widths must be > 0 m, got {self.widths!r}")

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = np.asarray(x, dtype=float)
        y = np.zeros_like(x)
        d1 = np.zeros_like(x)
        d2 = np.zeros_like(x)
        for c, h, w in zip(self.centres, self.heights, self.widths, strict=True):
            u = x - c
            inside = np.abs(u) < 0.5 * w
            k = 2.0 * math.pi / w
            # h cos²(πu/w) = h/2 (1 + cos(k u))
            y += np.where(inside, 0.5 * h * (1 + np.cos(k * u)), 0.0)
            d1 += np.where(inside, -0.5 * h * k * np.sin(k * u), 0.0)
            d2 += np.where(inside, -0.5 * h * k * k * np.cos(k * u), 0.0)
        return y, d1, d2


@dataclass(frozen=True)
class FractalProfile(Profile):
    """Seeded random rough terrain: a sum of sines with a power-law spectrum.

    Component ``j`` has wavelength ``longest / 2**(j/octave_steps)`` and amplitude proportional to
    ``wavelength**hurst``, with a random phase. The result is scaled so that its slope RMS is
    ``slope_rms``. Being a finite sum of sines, height, slope and curvature are exact.

    Build it with :meth:`generate`; the dataclass itself only holds the resulting sines.
    """

    sines: Sines
    seed: int = field(default=0, compare=True)

    @classmethod
    def generate(
        cls,
        rng: np.random.Generator,
        slope_rms: float,
        longest: float = 4.0,
        shortest: float = 0.25,
        hurst: float = 0.8,
        components: int = 24,
        start: float = 0.0,
        fade: float = 0.5,
        seed: int = 0,
    ) -> FractalProfile:
        """Draw a fractal profile.

        Args:
            rng: Source of the random phases and jitter.
            slope_rms: Root-mean-square slope (dimensionless, tan of an angle).
            longest: Longest wavelength in [m].
            shortest: Shortest wavelength in [m].
            hurst: Hurst exponent (0 < H < 1); larger is smoother.
            components: Number of sine components.
            start: Flat ground before this position [m].
            fade: Fade-in length [m].
            seed: Recorded for reference only.
        """
        if not (0.0 < shortest < longest):
            raise ConfigError(
                f"need 0 < shortest < longest wavelength, got {shortest!r}, {longest!r}"
            )
        if not slope_rms >= 0.0:
            raise ConfigError(f"slope_rms must be >= 0, got {slope_rms!r}")
        if components < 1:
            raise ConfigError(f"components must be >= 1, got {components!r}")
        lam = np.geomspace(longest, shortest, components)
        lam *= np.exp(rng.uniform(-0.05, 0.05, components))
        amp = lam**hurst
        phases = rng.uniform(0.0, 2.0 * math.pi, components)
        k = 2.0 * math.pi / lam
        rms = math.sqrt(0.5 * float(np.sum((amp * k) ** 2)))
        amp *= slope_rms / rms if rms > 0 else 0.0
        return cls(Sines.of(amp.tolist(), lam.tolist(), phases.tolist(), start, fade), seed=seed)

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.sines.derivatives(x)


@dataclass(frozen=True)
class StepProfile(Profile):
    """A vertical step of height ``rise`` [m] at ``at`` [m]: ``y = 0`` before, ``y = rise`` from
    ``at`` on (right-continuous). The one profile here that is not smooth.

    The slope is 0 on both treads. At ``x == at`` exactly it is ``±inf`` (the sign of ``rise``):
    the face is vertical, so the angle there is ±π/2. A wheel of radius r > 0 touching the top
    edge has a contact angle set by the wheel, not by this slope: the contact normal points from
    the edge ``(at, rise)`` to the wheel centre. The second derivative is reported as 0.

    Attributes:
        rise: Step height in [m]; negative for a step down.
        at: Horizontal position of the face in [m].
    """

    rise: float
    at: float = 0.0

    def __post_init__(self) -> None:
        _finite("rise", self.rise)
        _finite("at", self.at)

    def sharp_corners(self) -> tuple[float, ...]:
        return (self.at,) if self.rise != 0.0 else ()

    def sharp_dips(self) -> tuple[float, ...]:
        return self.sharp_corners()  # the foot of the face, up or down

    def derivatives(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = np.asarray(x, dtype=float)
        y = np.where(x >= self.at, self.rise, 0.0)
        face = math.copysign(math.inf, self.rise) if self.rise != 0.0 else 0.0
        d1 = np.where(x == self.at, face, 0.0)
        return y, d1, np.zeros_like(x)
