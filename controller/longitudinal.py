"""Longitudinal (speed) control: P (5.11, 5.12) and PI with anti-windup (THEORY 5.7.1-5.7.2).

    e = r - y                                                       (5.11)
    u_unsat = K_p e + K_i I + K_ff r + u_ff      (K_i = 0: the P law 5.12)
    u = rate_limit(clip(u_unsat, u_min, u_max))

On the cruise plant (5.8) a P law leaves e_ss = k r / (k + K_p); the integral removes it, and
the feed-forward K_ff r (K_ff = k for the plant's drag) or an explicit u_ff (e.g. the hill term
m g sin(slope)) removes most of it before the integral has to.

Anti-windup, chosen by `anti_windup`:
- "conditional" (default): the integral is frozen while the output is limited (by saturation or
  by the rate limit) and the error would push it further into that limit;
- "back_calculation": I' = e + (u - u_unsat) / (K_i T_t), i.e. the integral is bled back so the
  unsaturated output tracks the limit with time constant T_t = `tracking_time_s`;
- "none": plain integration (for comparison only: it winds up).

The output unit is whatever the plant takes (a force [N], a throttle fraction, a speed [m/s]);
r and y are in the measured unit (m/s for a speed loop).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

from controller.params import choice, number, validate

AntiWindup = Literal["conditional", "back_calculation", "none"]
_ANTI_WINDUP_MODES: tuple[str, ...] = ("conditional", "back_calculation", "none")


def p_control(r: float, y_m: float, k_p: float) -> float:
    """P law (5.11, 5.12): u = K_p (r - y_m), in the plant's input unit."""
    return k_p * (r - y_m)


def _required(declared: Any) -> Any:
    """A declared field (controller.params) without its default: the caller must give it."""
    return dataclasses.field(metadata=declared.metadata)


@dataclass(frozen=True, slots=True)
class PIParams:
    """Gains and limits of the PI(+FF) law.

    k_p: proportional gain [u per unit of error]; k_i: integral gain [u per (error * s)], 0 = P;
    k_ff: static feed-forward on the reference [u per unit of r]; u_min/u_max: output limits
    [u]; rate_max: output slew limit [u/s] (inf = none); anti_windup: see the module docstring;
    tracking_time_s: back-calculation time constant T_t [s].
    """

    k_p: float = _required(number(0.0, 0.0, 1e6, "u/error", "proportional gain"))
    k_i: float = number(0.0, 0.0, 1e6, "u/(error s)", "integral gain, 0 = P only")
    k_ff: float = number(0.0, -1e6, 1e6, "u/r", "static feed-forward on the reference")
    u_min: float = -math.inf
    u_max: float = math.inf
    rate_max: float = math.inf
    anti_windup: AntiWindup = choice("conditional", _ANTI_WINDUP_MODES, "anti-windup scheme")
    tracking_time_s: float = number(0.1, 1e-6, 1e3, "s", "back-calculation time constant T_t")

    def __post_init__(self) -> None:
        """Validate every declared field, then the limits (which may be infinite)."""
        validate(self)
        if math.isnan(self.u_min) or math.isnan(self.u_max) or not self.u_min < self.u_max:
            raise ValueError(
                f"u_min={self.u_min!r}, u_max={self.u_max!r}: expected u_min < u_max"
            )
        if math.isnan(self.rate_max) or self.rate_max <= 0.0:
            raise ValueError(f"rate_max={self.rate_max!r}: expected > 0 (inf for no limit)")


class LongitudinalStatus(NamedTuple):
    """What one PI step did.

    error: r - y; integral: I after the step [error * s]; u_unsat: output before limits;
    saturated_high / saturated_low: output held at u_max / u_min; rate_limited: the slew
    limit cut the change this step; integrating: False when anti-windup froze the integral.
    """

    error: float
    integral: float
    u_unsat: float
    saturated_high: bool
    saturated_low: bool
    rate_limited: bool
    integrating: bool

    @property
    def saturated(self) -> bool:
        """True when any limit (output or rate) shaped this step's output."""
        return self.saturated_high or self.saturated_low or self.rate_limited


class PIController:
    """PI(+FF) controller with output/rate limits and anti-windup; `step` once per tick."""

    def __init__(self, params: PIParams, u0: float = 0.0, integral0: float = 0.0) -> None:
        """Start from output u0 (for the rate limit) and integral state integral0."""
        self.params = params
        self.reset(u0, integral0)

    def reset(self, u0: float = 0.0, integral0: float = 0.0) -> None:
        """Reset the previous output [u] and the integral [error * s]."""
        if not (math.isfinite(u0) and math.isfinite(integral0)):
            raise ValueError(f"u0={u0!r}, integral0={integral0!r}: expected finite numbers")
        self._u_prev = u0
        self._integral = integral0

    @property
    def integral(self) -> float:
        """Current integral state I [error * s]."""
        return self._integral

    @property
    def output(self) -> float:
        """Output of the last step (or u0) [u]."""
        return self._u_prev

    def step(self, r: float, y: float, dt_s: float,
             u_ff: float = 0.0) -> tuple[float, LongitudinalStatus]:
        """One tick: reference r, measurement y, period dt_s [s], extra feed-forward u_ff [u].

        Returns the limited output and its status. Non-finite inputs raise ValueError and leave
        the state untouched (never a silent wrong command).
        """
        u_prev = self._u_prev
        u, e, integral, u_unsat, integrating = self._advance(r, y, dt_s, u_ff)
        p = self.params
        rate_lo = u_prev - p.rate_max * dt_s
        rate_hi = u_prev + p.rate_max * dt_s
        clipped = min(max(u_unsat, p.u_min), p.u_max)
        status = LongitudinalStatus(
            error=e,
            integral=integral,
            u_unsat=u_unsat,
            saturated_high=u_unsat > p.u_max and u >= p.u_max,
            saturated_low=u_unsat < p.u_min and u <= p.u_min,
            rate_limited=(clipped > rate_hi or clipped < rate_lo),
            integrating=integrating,
        )
        return u, status

    def step_output(self, r: float, y: float, dt_s: float, u_ff: float = 0.0) -> float:
        """step(r, y, dt_s, u_ff) without building the status: the limited output [u] only."""
        return self._advance(r, y, dt_s, u_ff)[0]

    def _advance(self, r: float, y: float, dt_s: float,
                 u_ff: float) -> tuple[float, float, float, float, bool]:
        """The PI update (state written); -> (u, e, integral, u_unsat, integrating)."""
        if not math.isfinite(r + y + dt_s + u_ff):  # a NaN or inf among them (or an overflow)
            for name, value in (("r", r), ("y", y), ("dt_s", dt_s), ("u_ff", u_ff)):
                if not math.isfinite(value):
                    raise ValueError(f"{name}={value!r}: expected a finite number")
        if dt_s <= 0.0:
            raise ValueError(f"dt_s={dt_s!r}: expected > 0")
        p = self.params
        e = r - y
        u_static = p.k_p * e + p.k_ff * r + u_ff
        integral = self._integral
        if p.anti_windup == "back_calculation":
            # Integrate with the current state, then bleed by the limited-vs-unlimited gap.
            u_unsat = u_static + p.k_i * integral
            u = self._limit(u_unsat, dt_s)
            if p.k_i > 0.0:
                integral += dt_s * (e + (u - u_unsat) / (p.k_i * p.tracking_time_s))
            integrating = True
        else:
            candidate = integral + e * dt_s
            u_unsat = u_static + p.k_i * candidate
            u = self._limit(u_unsat, dt_s)
            pushing_high = u_unsat > u and e > 0.0
            pushing_low = u_unsat < u and e < 0.0
            integrating = p.anti_windup == "none" or not (pushing_high or pushing_low)
            if integrating:
                integral = candidate
            else:
                u_unsat = u_static + p.k_i * integral
                u = self._limit(u_unsat, dt_s)
        self._integral = integral
        self._u_prev = u
        return u, e, integral, u_unsat, integrating

    def _limit(self, u_unsat: float, dt_s: float) -> float:
        """Clip to [u_min, u_max], then to the slew window around the previous output."""
        p = self.params
        u = min(max(u_unsat, p.u_min), p.u_max)
        if p.rate_max != math.inf:  # rate_max > 0 (validated): finite unless +inf
            step = p.rate_max * dt_s
            u_prev = self._u_prev
            if u < u_prev - step:  # min(max(u, u_prev - step), u_prev + step), no calls
                u = u_prev - step
            if u > u_prev + step:
                u = u_prev + step
        return u
