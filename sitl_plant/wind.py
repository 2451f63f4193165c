"""Mean wind + Von Kármán turbulence: paper eqs 23-31 (pure math, no I/O).

Forming filters (eqs 24-26), written as ``H(s) = σ·sqrt(k·T/π)·G(T·s)`` with ``T = L/V``::

    G_u(p) = (1 + 0.25 p) / (1 + 1.357 p + 0.1987 p²),                                   k = 2
    G_v(p) = G_w(p) = (1 + 2.7478 p + 0.3398 p²) / (1 + 2.9958 p + 1.9754 p² + 0.1539 p³), k = 1

driven by white noise of (two-sided) intensity q = π (``WindParams.white_noise_intensity``), i.e.
one-sided PSD 1 in the ω convention, so the output's one-sided PSD is |H(jω)|² with
∫₀^∞ |H(jω)|² dω ≈ σ² (0.969 σ² for u, 0.962 σ² for v, w: the rational forms approximate the Von Kármán
spectrum); another q scales every output by sqrt(q/π). Low-altitude scales eqs 27-30, V from eq 31.

Time variation (see docs/wind.md): in normalised time τ = ∫ dt / T each filter is time invariant and
its output is ``ζ = σ(h)·y(τ)`` with ``y`` a unit-shape stationary process; a change of L/V only changes
the step Δτ = dt·V/L. Each filter is kept in modal form (all poles are real and distinct) and advanced
by the exact discretisation of the linear SDE over Δτ (Φ = e^{ΛΔτ}, noise covariance Q(Δτ) in closed
form), which is unconditionally stable and exact in distribution for any Δτ: the variance stays the
local σ² however fast altitude and airspeed change.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from sitl_plant.config import WindParams

FT_M = 0.3048
MAX_ALTITUDE_M = 1000.0 * FT_M  # top of the handbook's low-altitude model; scales are held above it
_LOG_GRID = 256.0  # Δτ is quantised to steps of 1/256 in ln Δτ (≤ 0.2 % error in L/V)
_CACHE_MAX = 50_000
_NOISE_BLOCK = 2048  # rows of white noise drawn at a time


class FormingFilter:
    """One normalised forming filter ``sqrt(k/π)·N(p)/D(p)`` in modal (diagonal) form.

    ``N``, ``D`` are ascending-power coefficients in ``p = (L/V)·s``. Modes ``m_i`` obey
    ``dm_i/dτ = p_i m_i + n(τ)`` with ``n`` white of intensity π; output ``y = Σ c_i m_i`` with
    ``c_i = sqrt(k/π)·N(p_i)/D'(p_i)`` (partial fractions). ``y`` has unit-σ scale: ζ = σ·y.
    """

    def __init__(self, gain_factor: float, numerator: Sequence[float], denominator: Sequence[float]):
        num, den = np.asarray(numerator, float), np.asarray(denominator, float)
        poles = np.roots(den[::-1])
        if np.any(np.abs(poles.imag) > 1e-12) or np.any(poles.real >= 0.0) or len(poles) not in (2, 3):
            raise ValueError("forming filter needs 2 or 3 real, stable poles")
        self.poles = tuple(sorted(float(p) for p in poles.real))
        dden = np.polyder(den[::-1])
        self.output = tuple(math.sqrt(gain_factor / math.pi) * float(np.polyval(num[::-1], p) / np.polyval(dden, p))
                            for p in self.poles)
        self.order = len(self.poles)
        sums = np.add.outer(self.poles, self.poles)
        self.stationary_cov = -math.pi / sums  # P = ∫₀^∞ e^{Λs} π 11ᵀ e^{Λs} ds
        c = np.asarray(self.output)
        #: Var(y) = σ_filter²/σ² = (k/π) ∫₀^∞ |G(jx)|² dx: 0.9687 (u), 0.9623 (v, w)
        self.variance_ratio = float(c @ self.stationary_cov @ c)
        n = self.order
        self.stationary_chol = _cholesky([self.stationary_cov[i, : i + 1].tolist() for i in range(n)])
        #: lower-triangle (p_i + p_j, π / (p_i + p_j)) for Q(Δτ)
        self._pairs = tuple(tuple((self.poles[i] + self.poles[j], math.pi / (self.poles[i] + self.poles[j]))
                                  for j in range(i + 1)) for i in range(n))

    def discrete(self, dtau: float) -> tuple[float, ...]:
        """Exact discretisation over Δτ, flat: (Φ diagonal..., rows of the lower Cholesky factor of Q(Δτ)).

        ``m[k+1] = Φ m[k] + chol(Q) z[k]``, z unit normals; Q_ij = π ∫₀^Δτ e^{(p_i+p_j)u} du.
        """
        expm1 = math.expm1
        q = [[c * expm1(s * dtau) for s, c in row] for row in self._pairs]  # lower triangle
        return tuple(math.exp(p * dtau) for p in self.poles) + _cholesky(q)


def _cholesky(low: list[list[float]]) -> tuple[float, ...]:
    """Lower Cholesky factor, flat by rows, of a 2x2 or 3x3 SPD matrix given as its lower triangle.

    Unrolled (it runs on every new Δτ). Pivots lost to rounding at tiny Δτ (Q nearly rank one) clamp to 0.
    """
    sqrt = math.sqrt
    a00 = low[0][0]
    a10, a11 = low[1]
    l00 = sqrt(a00)
    l10 = a10 / l00
    d1 = a11 - l10 * l10
    l11 = sqrt(d1) if d1 > 0.0 else 0.0
    if len(low) == 2:
        return l00, l10, l11
    a20, a21, a22 = low[2]
    l20 = a20 / l00
    l21 = (a21 - l20 * l10) / l11 if l11 > 0.0 else 0.0
    d2 = a22 - l20 * l20 - l21 * l21
    return l00, l10, l11, l20, l21, sqrt(d2) if d2 > 0.0 else 0.0


def discrete_coefficients(key: int, filters: Sequence[FormingFilter]) -> tuple[float, ...]:
    """Concatenated :meth:`FormingFilter.discrete` of ``filters`` at the grid point Δτ = exp(key / 256)."""
    dtau = math.exp(key / _LOG_GRID)
    return sum((f.discrete(dtau) for f in filters), ())


def modal_step(coeffs_uv, coeffs_w, modes_u, modes_v, modes_w, z, gain_uv, gain_w):
    """One exact step of the three forming filters in modal form, m <- Φ m + chol(Q) z, and their outputs
    ζ = σ Σ c_i m_i (eqs 24-26): returns (modes u, v, w, (ζu, ζv, ζw)).

    ``coeffs_*``: :func:`discrete_coefficients` (u and v share Δτ_uv), ``z``: a row of 8 unit normals (u 2, v 3,
    w 3), ``gain_*``: σ times the noise gain. Unrolled plain arithmetic, so it runs on floats (the scalar model) and
    on (N,) arrays of lanes (sitl_plant/batch.py) alike.
    """
    fu0, fu1, lu00, lu10, lu11, fv0, fv1, fv2, lv00, lv10, lv11, lv20, lv21, lv22 = coeffs_uv
    fw0, fw1, fw2, lw00, lw10, lw11, lw20, lw21, lw22 = coeffs_w
    z0, z1, z2, z3, z4, z5, z6, z7 = z
    u0, u1 = modes_u
    u0 = fu0 * u0 + lu00 * z0
    u1 = fu1 * u1 + lu10 * z0 + lu11 * z1
    v0, v1, v2 = modes_v
    v0 = fv0 * v0 + lv00 * z2
    v1 = fv1 * v1 + lv10 * z2 + lv11 * z3
    v2 = fv2 * v2 + lv20 * z2 + lv21 * z3 + lv22 * z4
    w0, w1, w2 = modes_w
    w0 = fw0 * w0 + lw00 * z5
    w1 = fw1 * w1 + lw10 * z5 + lw11 * z6
    w2 = fw2 * w2 + lw20 * z5 + lw21 * z6 + lw22 * z7
    cu0, cu1 = _C_U
    c0, c1, c2 = _C_VW
    return ((u0, u1), (v0, v1, v2), (w0, w1, w2),
            (gain_uv * (cu0 * u0 + cu1 * u1), gain_uv * (c0 * v0 + c1 * v1 + c2 * v2),
             gain_w * (c0 * w0 + c1 * w1 + c2 * w2)))


#: Eqs 24 (u) and 25-26 (v, w) in p = (L/V)·s.
VK_FILTER_U = FormingFilter(2.0, (1.0, 0.25), (1.0, 1.357, 0.1987))
VK_FILTER_VW = FormingFilter(1.0, (1.0, 2.7478, 0.3398), (1.0, 2.9958, 1.9754, 0.1539))
_C_U, _C_VW = VK_FILTER_U.output, VK_FILTER_VW.output
_FILTERS_UV, _FILTERS_W = (VK_FILTER_U, VK_FILTER_VW), (VK_FILTER_VW,)  # u, v share Δτ = dt·V/L_u
_log = math.log


class VonKarmanTurbulence:
    """Von Kármán deviations (ζu, ζv, ζw), m/s, eqs 24-30, advanced by ``dt`` seconds per update.

    Altitude is floored at ``params.min_altitude_m`` (and held at 1000 ft, the top of the low-altitude
    model, above it); airspeed is floored at ``params.min_airspeed_mps``.
    Randomness: a private stream is derived once from ``rng`` (two integers drawn); :meth:`reset`
    restarts that stream, so a reset replays the same turbulence. The filters start in a draw from
    their stationary distribution (which in normalised time does not depend on L/V), so the record is
    stationary from t = 0.
    """

    def __init__(self, params: WindParams, rng: np.random.Generator, dt: float):
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt: must be > 0 (got {dt!r})")
        self.params = params
        self.dt = float(dt)
        self._sigma_w = 0.1 * params.w20_mps  # eq 29
        # output gain: σ_w scaled by the driving noise's intensity relative to π (1 by default)
        self._noise_gain = math.sqrt(params.white_noise_intensity / math.pi)
        self._gain_w = self._sigma_w * self._noise_gain
        self._alt_scale = 1.0 if params.altitude_units == "paper" else 1.0 / FT_M
        self._min_alt = float(params.min_altitude_m)
        self._min_speed = float(params.min_airspeed_mps)
        self._entropy = [int(x) for x in rng.integers(0, 2**63 - 1, size=2)]
        # Exact-discretisation coefficients per quantised ln Δτ: u and v share Δτ = dt·V/L_u, w has dt·V/L_w.
        self._cache_uv: dict[int, tuple[float, ...]] = {}
        self._cache_w: dict[int, tuple[float, ...]] = {}
        self.reset()

    # --- scales (eqs 27-30) ---------------------------------------------------------------------

    def scales(self, altitude_m: float) -> tuple[float, float, float, float, float, float]:
        """(L_u, L_v, L_w, σ_u, σ_v, σ_w) in metres and m/s at the (floored) altitude, eqs 27-30."""
        h = min(max(float(altitude_m), self._min_alt), MAX_ALTITUDE_M)
        a04 = (0.177 + 0.000823 * h * self._alt_scale) ** 0.4  # h in metres ("paper") or feet ("handbook")
        l_uv = h / (a04 * a04 * a04)  # eq 28, h / a^1.2 (handbook: feet in, feet out = metres in, metres out)
        s_uv = self._sigma_w / a04  # eq 30
        return l_uv, l_uv, h, s_uv, s_uv, self._sigma_w  # eq 27: L_w = h; eq 29: σ_w = 0.1 W20

    def filter_std(self, altitude_m: float) -> tuple[float, float, float]:
        """Standard deviations (m/s) the forming filters produce: σ·sqrt(variance_ratio·intensity/π)."""
        *_, su, sv, sw = self.scales(altitude_m)
        ru = math.sqrt(VK_FILTER_U.variance_ratio) * self._noise_gain
        rvw = math.sqrt(VK_FILTER_VW.variance_ratio) * self._noise_gain
        return su * ru, sv * rvw, sw * rvw

    # --- state --------------------------------------------------------------------------------

    def reset(self) -> None:
        """Restart the private noise stream and redraw the stationary initial state."""
        self._rng = np.random.default_rng(self._entropy)
        self._rows: list[list[float]] = []
        self._next = 0
        z = self._take_rows(1)[0].tolist()
        self._mu = _mix(VK_FILTER_U.stationary_chol, z[0:2])
        self._mv = _mix(VK_FILTER_VW.stationary_chol, z[2:5])
        self._mw = _mix(VK_FILTER_VW.stationary_chol, z[5:8])
        self.last_deviation = (0.0, 0.0, 0.0)

    def _take_rows(self, n: int) -> np.ndarray:
        """Next ``n`` rows of 8 unit normals (u: 2, v: 3, w: 3), continuing the buffered stream."""
        buffered = np.asarray(self._rows[self._next:self._next + n], dtype=float).reshape(-1, 8)
        self._next += len(buffered)
        if len(buffered) == n:
            return buffered
        return np.vstack([buffered, self._rng.standard_normal((n - len(buffered), 8))])

    def _step_sizes(self, altitude_m: float, airspeed_mps: float) -> tuple[float, float, float, float]:
        """(Δτ_uv, Δτ_w, g_uv, g_w): normalised steps dt·V/L and output gains (σ × noise gain) at (h, V)."""
        l_uv, _, l_w, s_uv, _, s_w = self.scales(altitude_m)
        v = max(float(airspeed_mps), self._min_speed)
        if not math.isfinite(v):
            raise ValueError(f"airspeed_mps: must be finite (got {airspeed_mps!r})")
        return self.dt * v / l_uv, self.dt * v / l_w, s_uv * self._noise_gain, s_w * self._noise_gain

    @staticmethod
    def _fill(cache: dict, key: int, filters: tuple[FormingFilter, ...]) -> tuple[float, ...]:
        """Concatenated :meth:`FormingFilter.discrete` of ``filters`` at Δτ = exp(key / grid), cached."""
        if len(cache) >= _CACHE_MAX:
            cache.clear()
        coeffs = cache[key] = discrete_coefficients(key, filters)
        return coeffs

    def _coefficients(self, cache: dict, dtau: float, filters: tuple[FormingFilter, ...]) -> tuple[float, ...]:
        """Coefficients at Δτ quantised to the ln grid (the one rule both paths use)."""
        key = round(math.log(dtau) * _LOG_GRID)
        return cache.get(key) or self._fill(cache, key, filters)

    # --- stepping -----------------------------------------------------------------------------

    def update(self, altitude_m: float, airspeed_mps: float) -> tuple[float, float, float]:
        """Advance one step dt at this altitude (m) and airspeed V (m/s, eq 31); return (ζu, ζv, ζw) m/s."""
        if self._sigma_w == 0.0:
            return self.last_deviation
        # scales() and _step_sizes() inlined: this runs 400 times a simulated second
        h = altitude_m if altitude_m > self._min_alt else self._min_alt  # NaN -> floor too
        if h > MAX_ALTITUDE_M:
            h = MAX_ALTITUDE_M
        speed = airspeed_mps if airspeed_mps > self._min_speed else self._min_speed
        a04 = (0.177 + 0.000823 * h * self._alt_scale) ** 0.4
        s_uv = self._gain_w / a04
        dtau_uv = self.dt * speed * a04 * a04 * a04 / h
        dtau_w = self.dt * speed / h
        try:  # the key rule of _coefficients(), inlined
            key_uv, key_w = round(_log(dtau_uv) * _LOG_GRID), round(_log(dtau_w) * _LOG_GRID)
        except OverflowError:
            raise ValueError(f"airspeed_mps: must be finite (got {airspeed_mps!r})") from None
        coeffs_uv = self._cache_uv.get(key_uv) or self._fill(self._cache_uv, key_uv, _FILTERS_UV)
        coeffs_w = self._cache_w.get(key_w) or self._fill(self._cache_w, key_w, _FILTERS_W)
        if self._next >= len(self._rows):
            self._rows, self._next = self._rng.standard_normal((_NOISE_BLOCK, 8)).tolist(), 0
        z = self._rows[self._next]
        self._next += 1
        self._mu, self._mv, self._mw, dev = modal_step(coeffs_uv, coeffs_w, self._mu, self._mv, self._mw, z, s_uv,
                                                       self._gain_w)
        self.last_deviation = dev
        return dev

    def record(self, n_steps: int, altitude_m: float, airspeed_mps: float) -> np.ndarray:
        """Vectorised path: the next ``n_steps`` updates at fixed altitude/airspeed, shape (n, 3) m/s.

        Consumes the same noise and leaves the same state as ``n_steps`` calls of :meth:`update`.
        """
        n = int(n_steps)
        if n <= 0 or self._sigma_w == 0.0:
            return np.zeros((max(n, 0), 3))
        dtau_uv, dtau_w, s_uv, s_w = self._step_sizes(altitude_m, airspeed_mps)
        coeffs_uv = self._coefficients(self._cache_uv, dtau_uv, _FILTERS_UV)
        coeffs_w = self._coefficients(self._cache_w, dtau_w, _FILTERS_W)
        z = self._take_rows(n)
        out = np.empty((n, 3))
        parts = ((VK_FILTER_U, coeffs_uv[:5], s_uv, self._mu, slice(0, 2)),
                 (VK_FILTER_VW, coeffs_uv[5:], s_uv, self._mv, slice(2, 5)),
                 (VK_FILTER_VW, coeffs_w, s_w, self._mw, slice(5, 8)))
        from scipy.signal import lfilter  # imported here: only long records need it, and it costs ~1 s

        finals = []
        for axis, (filt, coeffs, sigma, state, cols) in enumerate(parts):
            k = filt.order
            phi = coeffs[:k]
            low = np.zeros((k, k))
            low[np.tril_indices(k)] = coeffs[k:]
            drive = z[:, cols] @ low.T
            modes = np.empty((n, k))
            for i in range(k):  # first-order recursions m[j] = φ m[j-1] + drive[j]
                modes[:, i] = lfilter([1.0], [1.0, -phi[i]], drive[:, i], zi=[phi[i] * state[i]])[0]
            out[:, axis] = sigma * (modes @ np.asarray(filt.output))
            finals.append(tuple(float(x) for x in modes[-1]))
        self._mu, self._mv, self._mw = finals
        self.last_deviation = tuple(float(x) for x in out[-1])
        return out


def _mix(low: Sequence[float], z: Sequence[float]) -> tuple[float, ...]:
    """L @ z for a lower-triangular L given flat by rows."""
    out, start = [], 0
    for i in range(len(z)):
        out.append(sum(low[start + j] * z[j] for j in range(i + 1)))
        start += i + 1
    return tuple(out)


class WindModel:
    """Total wind NED (m/s) = mean + Von Kármán deviations, eq 23, advanced by ``dt`` per update.

    Deviations are added per inertial axis as eq 23 does: ζu → north (x), ζv → east (y), ζw → down (z).
    Altitude h = −z and airspeed V (eq 31) from the velocity relative to the previous total wind
    (the mean wind at the first step); both are floored inside :class:`VonKarmanTurbulence`.
    """

    def __init__(self, params: WindParams, rng: np.random.Generator, dt: float):
        self.params = params
        self.dt = float(dt)
        self.turbulence = VonKarmanTurbulence(params, rng, dt)
        self._mean = tuple(float(x) for x in params.mean_ned_mps)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: the same turbulence replays, V starts from the mean wind."""
        self.turbulence.reset()
        self._last_wind = self._mean

    @property
    def last_deviation(self) -> tuple[float, float, float]:
        """Turbulence part (ζu, ζv, ζw) of the last wind returned, m/s."""
        return self.turbulence.last_deviation

    @property
    def last_wind(self) -> tuple[float, float, float]:
        return self._last_wind

    def update(self, t: float, position_ned_m: Sequence[float], velocity_ned_mps: Sequence[float]
               ) -> tuple[float, float, float]:
        """Advance one step dt; return the total wind (wn, we, wd) m/s. ``t`` (s) is informational."""
        wn, we, wd = self._last_wind
        rn = velocity_ned_mps[0] - wn
        re = velocity_ned_mps[1] - we
        rd = velocity_ned_mps[2] - wd
        du, dv, dw = self.turbulence.update(-float(position_ned_m[2]), math.sqrt(rn * rn + re * re + rd * rd))
        mn, me, md = self._mean
        wind = (mn + du, me + dv, md + dw)
        self._last_wind = wind
        return wind


__all__ = ["FormingFilter", "VK_FILTER_U", "VK_FILTER_VW", "VonKarmanTurbulence", "WindModel", "FT_M",
           "MAX_ALTITUDE_M", "discrete_coefficients", "modal_step"]
