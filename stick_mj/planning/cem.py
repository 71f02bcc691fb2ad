"""A generic cross-entropy optimiser (report 3.9, Table 1; original ``ceo.rs``).

It keeps a diagonal Gaussian ``N(mu, diag(sigma^2))`` over a parameter vector. Each
generation ``g`` (counting from 0):

1. sample a batch ``theta_k = mu + sigma * eps_k``, ``eps_k ~ N(0, I)``;
2. score it (higher is better; the caller does this);
3. keep the ``n_elite = round(elite_frac * batch_size)`` best (half rounded up: 13 of 50);
4. ``mu = mean(elites)`` and ``sigma = std(elites) + noise_factor / (g + 1)``: the extra
   noise keeps the search from collapsing early and decays harmonically.

The optimiser owns a seeded numpy generator; :meth:`state_dict` / :meth:`from_state_dict`
capture everything (mu, sigma, generation and the generator's state) so a run restored from
a checkpoint draws exactly the same batches as one that was never interrupted.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class CEMStats:
    """What one generation did."""

    generation: int
    best: float
    mean: float
    elite_mean: float
    sigma: float  # mean sigma after the update
    best_theta: np.ndarray


class CEM:
    """Cross-entropy maximisation of a score over R^P."""

    def __init__(self, mu: np.ndarray, initial_std: float, *, elite_frac: float, noise_factor: float,
                 batch_size: int, seed: int):
        if batch_size < 2:
            raise ValueError(f"batch_size must be at least 2, not {batch_size}")
        if not 0 < elite_frac <= 1:
            raise ValueError(f"elite_frac must be in (0, 1], not {elite_frac}")
        if initial_std <= 0 or noise_factor < 0:
            raise ValueError("initial_std must be positive and noise_factor non-negative")
        self.mu = np.asarray(mu, dtype=float).copy()
        self.sigma = np.full_like(self.mu, float(initial_std))
        self.elite_frac = float(elite_frac)
        self.noise_factor = float(noise_factor)
        self.batch_size = int(batch_size)
        # rounded half up like the original (Rust's f64::round): 0.25 * 50 -> 13
        self.n_elite = max(1, math.floor(elite_frac * batch_size + 0.5))
        self.generation = 0
        self.rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        """The next batch of candidates, ``(batch_size, P)``."""
        eps = self.rng.standard_normal((self.batch_size, self.mu.size))
        return self.mu + self.sigma * eps

    def tell(self, thetas: np.ndarray, scores: np.ndarray) -> CEMStats:
        """Update mu and sigma from the scored batch (higher score is better)."""
        scores = np.asarray(scores, dtype=float)
        if scores.shape != (thetas.shape[0],):
            raise ValueError(f"scores must have shape ({thetas.shape[0]},), not {scores.shape}")
        # stable sort so ties keep batch order: the same scores always give the same elites
        order = np.argsort(-scores, kind="stable")
        elite = order[: self.n_elite]
        self.mu = thetas[elite].mean(axis=0)
        self.sigma = thetas[elite].std(axis=0) + self.noise_factor / (self.generation + 1)
        stats = CEMStats(
            generation=self.generation,
            best=float(scores[order[0]]),
            mean=float(scores.mean()),
            elite_mean=float(scores[elite].mean()),
            sigma=float(self.sigma.mean()),
            best_theta=thetas[order[0]].copy(),
        )
        self.generation += 1
        return stats

    def state_dict(self) -> dict:
        """Everything needed to continue the run bit for bit."""
        return {
            "mu": self.mu.copy(),
            "sigma": self.sigma.copy(),
            "elite_frac": self.elite_frac,
            "noise_factor": self.noise_factor,
            "batch_size": self.batch_size,
            "generation": self.generation,
            "rng": copy.deepcopy(self.rng.bit_generator.state),
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> CEM:
        cem = cls(state["mu"], 1.0, elite_frac=state["elite_frac"], noise_factor=state["noise_factor"],
                  batch_size=state["batch_size"], seed=0)
        cem.sigma = np.asarray(state["sigma"], dtype=float).copy()
        cem.generation = int(state["generation"])
        cem.rng.bit_generator.state = copy.deepcopy(state["rng"])
        return cem
