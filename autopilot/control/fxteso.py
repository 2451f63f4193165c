"""Fixed-time extended state observer (FxtESO), eq 39, one per channel.

Channel model (eqs 35-38): ζ̇1 = ζ2, ζ̇2 = ζ3 + b̂u, ζ̇3 = γ, output y = ζ1. The observer is

    ẑ1' = ẑ2 + κ1 sig^α1(e) + ε1 sig^β1(e)
    ẑ2' = ẑ3 + κ2 sig^α2(e) + ε2 sig^β2(e) + b̂u                      (eq 39), e = y − ẑ1
    ẑ3' =      κ3 sig^α3(e) + ε3 sig^β3(e) + χ sign(e)

Discretisation (docs/control.md): one control period is integrated in sub-steps; each sub-step predicts the
chain exactly with ẑ3 + b̂u held, then corrects with the innovation against the measurement linearly
interpolated between the previous and the newest sample (so one sub-step is the classic "current" observer
that uses y_k at once). Sub-step lengths adapt to the local stiffness of the high-degree (β) terms, which grows
as |e|^(β1−1); near e = 0 one sub-step per period suffices.

Pure math: no I/O, no clocks; plain floats and :mod:`math` for speed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from autopilot.config import FxtESOGains
from autopilot.control.state import Stateful

#: Largest sub-step length times the local observer bandwidth (hω per sub-step) -- see docs/control.md.
SUBSTEP_RHO = 0.2
#: The innovation is clipped to ±this (channel units) only to rule out float overflow; no physical error
#: comes near it, and the fixed-time tests run up to it.
ERROR_LIMIT = 1e9


def sign(x: float) -> float:
    """sign(x) of eq 1 (0 at 0)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def sig_half(x: float) -> float:
    """sig^½(x) = sqrt(|x|) sign(x), by the correctly rounded ``math.sqrt`` (the ASMC laws, eqs 46, 83)."""
    return math.sqrt(x) if x >= 0.0 else -math.sqrt(-x)


def sig(x: float, r: float) -> float:
    """sig^r(x) = |x|^r sign(x) (Section 2)."""
    if x > 0.0:
        return x ** r
    if x < 0.0:
        return -((-x) ** r)
    return 0.0


def fastest_pole(c1: float, c2: float, c3: float) -> float:
    """Largest |root| of s³ + c1 s² + c2 s + c3 (the bandwidth of a linear third-order observer)."""
    return float(np.max(np.abs(np.roots([1.0, c1, c2, c3]))))


class ExtendedStateObserver(Stateful, ABC):
    """Shared discretisation of a third-order ESO; subclasses give the injection terms and local bandwidth.

    ``update(y, bu, dt)`` integrates one control period of length ``dt`` s (default: the nominal period)
    with the nominal input ``bu`` held, ending at the sample ``y``, and returns ``(ẑ1, ẑ2, ẑ3)``.
    """

    STATE = ("z1", "z2", "z3", "_y_prev", "last_substeps")

    def __init__(self, dt: float, z0: tuple[float, float, float] = (0.0, 0.0, 0.0), max_substeps: int = 64):
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt: must be a finite number > 0 (got {dt!r})")
        if max_substeps < 1:
            raise ValueError(f"max_substeps: must be >= 1 (got {max_substeps!r})")
        self.dt = float(dt)
        self.max_substeps = int(max_substeps)
        self._z0 = tuple(float(v) for v in z0)
        self.reset()

    def reset(self, z0: tuple[float, float, float] | None = None) -> None:
        if z0 is not None:
            self._z0 = tuple(float(v) for v in z0)
        self.z1, self.z2, self.z3 = self._z0
        self._y_prev: float | None = None
        self.last_substeps = 0

    def begin(self, y: float) -> None:
        """Record the first sample without integrating: at t_0 the estimate is the initial condition."""
        self._y_prev = float(y)

    @property
    def state(self) -> tuple[float, float, float]:
        return (self.z1, self.z2, self.z3)

    @abstractmethod
    def injection(self, e: float) -> tuple[float, float, float]:
        """Output-error injection terms (g1, g2, g3) added to ẑ1', ẑ2', ẑ3'."""

    @abstractmethod
    def bandwidth(self, e: float) -> float:
        """Local bandwidth (rad/s) of the error dynamics at output error ``e`` (sets the sub-step length)."""

    def update(self, y: float, bu: float, dt: float | None = None) -> tuple[float, float, float]:
        h = self.dt if dt is None else dt
        y_prev = y if self._y_prev is None else self._y_prev
        self._y_prev = y
        if self.max_substeps > 1:
            e = y_prev - self.z1
            if SUBSTEP_RHO < h * self.bandwidth(e if -ERROR_LIMIT <= e <= ERROR_LIMIT else ERROR_LIMIT):
                return self._substeps(y_prev, y, bu, h)
        # one sub-step covers the period (the usual case near convergence): no sub-step bookkeeping
        self.z1, self.z2, self.z3 = z = self._substep(self.z1, self.z2, self.z3, h, bu, y)
        self.last_substeps = 1
        return z

    def _substep(self, z1: float, z2: float, z3: float, d: float, bu: float, y_end: float
                 ) -> tuple[float, float, float]:
        """One sub-step of ``d`` s: predict exactly for the chain with ẑ3 + b̂u held, then correct with the
        innovation against ``y_end``, the measurement at the sub-step's end."""
        w = z3 + bu
        z1 += d * (z2 + 0.5 * d * w)
        z2 += d * w
        e = y_end - z1
        g1, g2, g3 = self.injection(e if -ERROR_LIMIT <= e <= ERROR_LIMIT else math.copysign(ERROR_LIMIT, e))
        return z1 + d * g1, z2 + d * g2, z3 + d * g3

    def _substeps(self, y_prev: float, y: float, bu: float, h: float) -> tuple[float, float, float]:
        """:meth:`update` in adaptive sub-steps, the measurement interpolated linearly from y_prev to y."""
        dy = y - y_prev
        z1, z2, z3 = self.z1, self.z2, self.z3
        done = 0.0
        n = 0
        nmax = self.max_substeps
        bandwidth = self.bandwidth
        while done < h:
            rest = h - done
            left = nmax - n
            if left <= 1:
                d = rest
            else:
                e = y_prev + dy * (done / h) - z1
                d = SUBSTEP_RHO / bandwidth(e if -ERROR_LIMIT <= e <= ERROR_LIMIT else ERROR_LIMIT)
                d = rest if d >= rest else max(d, rest / left)
            done = h if d == rest else done + d
            z1, z2, z3 = self._substep(z1, z2, z3, d, bu, y_prev + dy * (done / h))
            n += 1
        self.z1, self.z2, self.z3 = z1, z2, z3
        self.last_substeps = n
        return z1, z2, z3


class FxtESO(ExtendedStateObserver):
    """Eq 39 for one channel. ``kappa``, ``eps``, ``alphas``, ``betas`` are (·1, ·2, ·3) triples."""

    def __init__(self, kappa: tuple[float, float, float], eps: tuple[float, float, float],
                 alphas: tuple[float, float, float], betas: tuple[float, float, float], chi: float,
                 dt: float, z0: tuple[float, float, float] = (0.0, 0.0, 0.0), max_substeps: int = 64):
        self.k1, self.k2, self.k3 = (float(v) for v in kappa)
        self.e1, self.e2, self.e3 = (float(v) for v in eps)
        self.a1, self.a2, self.a3 = (float(v) for v in alphas)
        self.b1, self.b2, self.b3 = (float(v) for v in betas)
        self.chi = float(chi)
        # Linearised about |e| = 1 the α and β parts have gains κ_i and ε_i; away from it the β part's
        # bandwidth scales as |e|^(β1−1) (homogeneity, Lemma 1). The α part's grows without bound as e → 0
        # (finite-time convergence); explicit schemes then chatter at a level far below sensor noise, so it
        # is not resolved by sub-stepping (docs/control.md).
        self._w_kappa = fastest_pole(self.k1, self.k2, self.k3)
        self._w_eps = fastest_pole(self.e1, self.e2, self.e3)
        super().__init__(dt, z0, max_substeps)

    def injection(self, e: float) -> tuple[float, float, float]:
        if e == 0.0:
            return 0.0, 0.0, 0.0
        m, s = (e, 1.0) if e > 0.0 else (-e, -1.0)
        return (s * (self.k1 * m ** self.a1 + self.e1 * m ** self.b1),
                s * (self.k2 * m ** self.a2 + self.e2 * m ** self.b2),
                s * (self.k3 * m ** self.a3 + self.e3 * m ** self.b3 + self.chi))

    def bandwidth(self, e: float) -> float:
        m = e if e > 1.0 else (-e if e < -1.0 else 1.0)
        return self._w_kappa + self._w_eps * m ** (self.b1 - 1.0)


def fxteso_for_channel(gains: FxtESOGains, channel: int, dt: float, z1_0: float = 0.0) -> FxtESO:
    """The FxtESO of channel ``channel`` (index into CHANNELS) with the configured gains; ẑ2(0) = ẑ3(0) = 0."""
    i = channel
    return FxtESO((gains.kappa1[i], gains.kappa2[i], gains.kappa3[i]), (gains.eps1[i], gains.eps2[i], gains.eps3[i]),
                  gains.alphas, gains.betas, gains.chi[i], dt, (z1_0, 0.0, 0.0), gains.max_substeps)


__all__ = ["sign", "sig", "sig_half", "fastest_pole", "ExtendedStateObserver", "FxtESO", "fxteso_for_channel", "SUBSTEP_RHO", "ERROR_LIMIT"]
