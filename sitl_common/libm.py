"""Elementwise libm for numpy arrays, bit-identical to :mod:`math` (what the batch engine computes with).

numpy sends some float64 ufuncs (``power``, ``log``, ``exp``, ``arcsin``, ``arctan2``, ...) to SIMD kernels
(SVML on AVX-512) whose last bit differs from the platform libm that :mod:`math` calls, in a few per cent of
arguments. The batch engine reproduces the scalar path's floats exactly, so it takes those functions from here.
Each is chosen once, at import, by a probe against :mod:`math` on 4096 arguments:

* numpy's own ufunc when it agrees on every probe (``sin``, ``cos`` here; all of them when numpy runs without
  AVX-512, e.g. ``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR"``);
* for ``pow``, ``np.float_power`` (its float64 loop calls libm ``pow`` and has no SIMD kernel);
* otherwise :mod:`math` mapped over the elements (about 0.1 µs each).

:data:`CHOICE` names what was picked per function. ``sqrt``, ``fmod``, ``abs`` and the four operations are
correctly rounded in numpy everywhere and need no help. Pure functions, no I/O.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

_PROBES = 4096


def _mapped(scalar: Callable[..., float]) -> Callable[..., np.ndarray]:
    """``scalar`` (a :mod:`math` function) applied to every element of its broadcast array arguments."""

    def elementwise(*args):
        first = args[0]
        if type(first) is np.ndarray and first.ndim == 1 and all(
                type(a) is np.ndarray and a.shape == first.shape for a in args):  # the usual case: lanes
            return np.fromiter(map(scalar, *(a.tolist() for a in args)), float, first.size)
        arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
        flat = [a.ravel().tolist() for a in arrays]
        return np.fromiter(map(scalar, *flat), float, arrays[0].size).reshape(arrays[0].shape)

    elementwise.__name__ = f"mapped_{scalar.__name__}"
    return elementwise


def _agrees(candidate: Callable, scalar: Callable, probes: tuple[np.ndarray, ...]) -> bool:
    with np.errstate(all="ignore"):
        got = np.asarray(candidate(*probes), dtype=float)
    want = np.fromiter(map(scalar, *(p.tolist() for p in probes)), float, len(probes[0]))
    return bool(np.array_equal(got, want))


def _pick(name: str, scalar: Callable, candidates: tuple[Callable, ...], probes: tuple[np.ndarray, ...]):
    for candidate in candidates:
        if _agrees(candidate, scalar, probes):
            CHOICE[name] = f"numpy.{candidate.__name__}"
            return candidate
    CHOICE[name] = f"math.{scalar.__name__} mapped"
    return _mapped(scalar)


#: Which implementation each function got on this machine (for reports and benchmarks).
CHOICE: dict[str, str] = {}

_rng = np.random.default_rng(20240612)
_unit = _rng.uniform(-1.0, 1.0, _PROBES)
_positive = np.exp(_rng.uniform(-20.0, 10.0, _PROBES))
_angles = _rng.uniform(-7.0, 7.0, _PROBES)

#: x ** y for x >= 0 (as Python's float ``**`` and ``math.pow``).
pow = _pick("pow", math.pow, (np.power, np.float_power), (_positive, _rng.uniform(0.0, 2.0, _PROBES)))
log = _pick("log", math.log, (np.log,), (_positive,))
exp = _pick("exp", math.exp, (np.exp,), (_rng.uniform(-30.0, 5.0, _PROBES),))
asin = _pick("asin", math.asin, (np.arcsin,), (_unit,))
atan2 = _pick("atan2", math.atan2, (np.arctan2,), (_unit, _rng.uniform(-1.0, 1.0, _PROBES)))
sin = _pick("sin", math.sin, (np.sin,), (_angles,))
cos = _pick("cos", math.cos, (np.cos,), (_angles,))



def round_log(x: np.ndarray, scale: float) -> np.ndarray:
    """``round(math.log(x) * scale)`` per element, as int64 (half to even, as ``round``), exactly.

    Only the rounding needs libm's log: numpy's (SIMD) log is within a few ulp of it, so the result can differ
    only where ``log(x) * scale`` lies within 1e-6 of a half-integer; those few elements are redone with
    :mod:`math`.
    """
    scaled = np.log(x) * scale
    keys = np.rint(scaled)
    near = np.abs(np.abs(scaled - keys) - 0.5) < 1e-6
    if near.any():
        keys[near] = [round(math.log(v) * scale) for v in np.asarray(x)[near].tolist()]
    return keys.astype(np.int64)


__all__ = ["pow", "log", "exp", "asin", "atan2", "sin", "cos", "round_log", "CHOICE"]
