"""The common plant interface: the true robot advanced sample by sample (model.md §2, §5, §7).

Timing contract (§5): :meth:`Simulator.reset` returns ``y_0``; each :meth:`Simulator.step`
applies ``u_k`` over ``[t_k, t_{k+1})`` (zero-order hold, possibly delayed) and returns
``y_{k+1}``, the measurement an estimator may use for its estimate at ``t_{k+1}``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from plant.kernels import rk4_plant
from plant.params import RobotParams

#: Initial state of every case of §7: ``[x, psi, delta, x', psi', delta']``.
DEFAULT_X0 = (0.0, 0.05, 0.0, 0.0, 0.0, 0.0)


def _triple(value: float | Sequence[float], name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


@dataclass(frozen=True)
class Disturbance:
    """Additive acceleration disturbance ``d_i(t) = a_i sin(w_i t + phi_i)`` (§7).

    Parameters
    ----------
    amplitude : sequence of 3 floats
        ``a_i`` on ``x''``, ``psi''``, ``delta''`` (m/s², rad/s², rad/s²).
    frequency : sequence of 3 floats
        Angular frequencies ``w_i`` (rad/s).
    phase : sequence of 3 floats
        Phases ``phi_i`` (rad); a cosine is a phase of pi/2.
    """

    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def as_array(self) -> np.ndarray:
        """Return the ``(3, 3)`` array of rows amplitude, frequency, phase."""
        return np.vstack([
            _triple(self.amplitude, "disturbance.amplitude"),
            _triple(self.frequency, "disturbance.frequency"),
            _triple(self.phase, "disturbance.phase"),
        ])

    def __call__(self, t: float) -> np.ndarray:
        """Evaluate ``d(t)``."""
        a = self.as_array()
        return a[0] * np.sin(a[1] * t + a[2])


@dataclass(frozen=True)
class MassSchedule:
    """Piecewise-constant true body mass: ``initial``, then ``(time, mass)`` steps (§7)."""

    initial: float = 6.0
    steps: tuple[tuple[float, float], ...] = field(default_factory=tuple)

    def validate(self, params: RobotParams) -> None:
        """Raise ``ValueError`` for a mass not above ``m_l`` or unsorted or negative step times."""
        params.check_mass(self.initial, "mass.initial")
        last = -math.inf
        for i, (t, m) in enumerate(self.steps):
            if not math.isfinite(t) or t < 0 or t <= last:
                raise ValueError(f"mass.steps[{i}] time must be >= 0 and increasing, got {t!r}")
            params.check_mass(m, f"mass.steps[{i}] mass")
            last = t

    def at(self, t: float) -> float:
        """Mass in force at time ``t`` (a step at ``t_s`` acts from ``t_s`` on)."""
        mass = self.initial
        for ts, m in self.steps:
            if t >= ts - 1e-12:
                mass = m
        return mass


def _whole_samples(delay: float, dt: float, name: str) -> int:
    if not math.isfinite(delay) or delay < 0:
        raise ValueError(f"{name} must be finite and >= 0 s, got {delay!r}")
    k = round(delay / dt)
    if abs(k * dt - delay) > 1e-9 * max(1.0, delay):
        raise ValueError(f"{name} must be a whole number of samples of dt = {dt} s, got {delay!r}")
    return int(k)


class Simulator:
    """True robot, sensor and actuator path, advanced one sample ``dt`` at a time (§2, §7).

    Parameters
    ----------
    params : RobotParams
        Known robot parameters (§1).
    dt : float
        Sample time (s), > 0. Default 1 ms.
    x0 : sequence of 6 floats
        Initial state ``[x, psi, delta, x', psi', delta']``.
    mass : float or MassSchedule
        True body mass M (kg), constant or a schedule of steps.
    disturbance : Disturbance, optional
        Additive acceleration disturbance ``d(t)``.
    input_delay, output_delay : float
        Actuator and sensor delays (s); whole numbers of samples.
    noise_power : float or sequence of 3 floats
        White-noise power per output channel; the sample variance is ``power / dt``.
    missing_samples : sequence of int
        Sample indices ``k`` whose measurement is NaN (sensor dropout on demand).
    dropout_rate : float
        Probability in ``[0, 1)`` that a sample is missing, drawn from the seeded stream.
    """

    def __init__(
        self,
        params: RobotParams | None = None,
        *,
        dt: float = 1e-3,
        x0: Sequence[float] = DEFAULT_X0,
        mass: float | MassSchedule = 6.0,
        disturbance: Disturbance | None = None,
        input_delay: float = 0.0,
        output_delay: float = 0.0,
        noise_power: float | Sequence[float] = 0.0,
        missing_samples: Sequence[int] = (),
        dropout_rate: float = 0.0,
    ) -> None:
        self.params = params if params is not None else RobotParams()
        if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
            raise ValueError(f"dt must be finite and > 0 s, got {dt!r}")
        self.dt = float(dt)
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != (6,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be 6 finite numbers, got {x0!r}")
        self.x0 = x0.copy()
        self.mass_schedule = mass if isinstance(mass, MassSchedule) else MassSchedule(float(mass))
        self.mass_schedule.validate(self.params)
        self.disturbance = disturbance if disturbance is not None else Disturbance()
        self._dist = self.disturbance.as_array()
        self.input_delay_steps = _whole_samples(input_delay, self.dt, "input_delay")
        self.output_delay_steps = _whole_samples(output_delay, self.dt, "output_delay")
        power = np.broadcast_to(np.asarray(noise_power, dtype=np.float64), (3,)).copy()
        if not np.all(np.isfinite(power)) or np.any(power < 0):
            raise ValueError(f"noise_power must be finite and >= 0, got {noise_power!r}")
        self.noise_power = power
        self.noise_std = np.sqrt(power / self.dt)
        self.missing_samples = frozenset(int(k) for k in missing_samples)
        if any(k < 0 for k in self.missing_samples):
            raise ValueError(f"missing_samples must be >= 0, got {sorted(self.missing_samples)}")
        if not math.isfinite(dropout_rate) or not 0.0 <= dropout_rate < 1.0:
            raise ValueError(f"dropout_rate must be in [0, 1), got {dropout_rate!r}")
        self.dropout_rate = float(dropout_rate)
        self._p = self.params.as_array()
        self.reset()

    # -- truth (read-only) ---------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Current time ``t_k = k dt`` (s)."""
        return self.k * self.dt

    @property
    def state(self) -> np.ndarray:
        """Copy of the true state ``X(t_k)``."""
        return self._x.copy()

    @property
    def mass(self) -> float:
        """True body mass in force over ``[t_k, t_{k+1})`` (kg)."""
        return self.mass_schedule.at(self.t)

    @property
    def applied_input(self) -> np.ndarray:
        """The input that acted over the last step (after the actuator delay)."""
        return self._u_applied.copy()

    # -- interface -----------------------------------------------------------------------------
    def reset(self, seed: int | np.random.SeedSequence | None = 0) -> np.ndarray:
        """Restore ``X(0) = x0``, reseed the sensor and return the first measurement ``y_0``."""
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        noise_ss, dropout_ss = ss.spawn(2)
        self._noise_rng = np.random.default_rng(noise_ss)
        self._dropout_rng = np.random.default_rng(dropout_ss)
        self.k = 0
        self._x = self.x0.copy()
        self._u_applied = np.zeros(2)
        self._u_buffer: deque[np.ndarray] = deque(
            [np.zeros(2)] * self.input_delay_steps, maxlen=self.input_delay_steps + 1
        )
        self._y_buffer: deque[np.ndarray] = deque(
            [self._x[:3].copy()] * self.output_delay_steps, maxlen=self.output_delay_steps + 1
        )
        return self._measure()

    def step(self, u: Sequence[float]) -> np.ndarray:
        """Apply ``u_k`` over one sample (after the actuator delay) and return ``y_{k+1}``."""
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise ValueError(f"u must be 2 finite numbers [tau_psi, tau_delta], got {u!r}")
        self._u_buffer.append(u.copy())
        self._u_applied = self._u_buffer.popleft()
        mass = self.mass_schedule.at(self.t)
        self._x = rk4_plant(self._x, self._u_applied, mass, self._p, self._dist, self.t, self.dt)
        self.k += 1
        return self._measure()

    def _measure(self) -> np.ndarray:
        self._y_buffer.append(self._x[:3].copy())
        y = self._y_buffer.popleft()
        if np.any(self.noise_std > 0):
            y = y + self.noise_std * self._noise_rng.standard_normal(3)
        dropped = self.dropout_rate > 0 and self._dropout_rng.random() < self.dropout_rate
        if dropped or self.k in self.missing_samples:
            y = np.full(3, np.nan)
        return y
