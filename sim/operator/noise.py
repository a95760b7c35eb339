"""Ornstein–Uhlenbeck processes for perception and motor errors.

Perception errors of drivers are modelled as OU processes in SUMO's
``MSDriverState``; here they carry the slowly wandering misjudgement of
margins, offset and heading, and the operator's motor noise.

The process dx = −x/τ dt + σ·√(2/τ) dW has stationary SD σ and
autocorrelation exp(−|Δt|/τ). It is advanced with the exact discretisation

    x(t + Δt) = x(t)·a + σ·√(1 − a²)·ξ,  a = exp(−Δt/τ),  ξ ~ N(0, 1),

so the statistics do not depend on the step size (Gillespie 1996,
Phys. Rev. E 54:2084).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["OUProcess"]


class OUProcess:
    """A vector of independent Ornstein–Uhlenbeck processes.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the innovations.
    sigma : float or array-like of shape (n,)
        Stationary standard deviation of each component.
    tau_s : float
        Correlation time, s.
    size : int
        Number of components.

    Notes
    -----
    The process starts in its stationary distribution (x₀ ~ N(0, σ²)).
    """

    def __init__(self, rng: np.random.Generator, sigma, *, tau_s: float, size: int) -> None:
        if tau_s <= 0:
            raise ValueError(f"tau_s must be > 0, got {tau_s}")
        self._rng = rng
        self.sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (size,)).copy()
        self.tau_s = float(tau_s)
        self.value = self.sigma * rng.standard_normal(size)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance by ``dt_s`` seconds and return the new value, shape (n,)."""
        a = math.exp(-dt_s / self.tau_s)
        self.value = self.value * a + self.sigma * math.sqrt(
            1.0 - a * a
        ) * self._rng.standard_normal(self.value.shape[0])
        return self.value
