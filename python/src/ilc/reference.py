"""The samples r(0…N−1) a ReferenceSpec describes, as ilc-core computes them.

A chirp is r(t) = a·cos(2π(f0·t + (f1 − f0)·t²/(2·t_end))) at t = kT, with t_end = N·T
(``SweepEnd.TRIAL_END``) or (N − 1)·T (``SweepEnd.LAST_SAMPLE``). The arithmetic is done in
the same order as in Rust, so the samples agree with the server's to the last bit or two of
the cosine.
"""

from __future__ import annotations

import numpy as np

from .messages import Chirp, ReferenceSpec, Samples, SweepEnd


def samples(spec: ReferenceSpec) -> np.ndarray:
    if isinstance(spec, Samples):
        return np.array(spec.values, dtype=np.float64)
    if isinstance(spec, Chirp):
        periods = spec.n if spec.sweep_end == SweepEnd.TRIAL_END else spec.n - 1
        t_end = float(periods) * spec.sample_period
        t = np.arange(spec.n, dtype=np.float64) * spec.sample_period
        phase = spec.f0 * t + (spec.f1 - spec.f0) * t * t / (2.0 * t_end)
        return spec.amplitude * np.cos(2.0 * np.pi * phase)
    raise TypeError(f"not a ReferenceSpec: {spec!r}")


def sample_period(spec: ReferenceSpec) -> float:
    if isinstance(spec, (Chirp, Samples)):
        return spec.sample_period
    raise TypeError(f"not a ReferenceSpec: {spec!r}")
