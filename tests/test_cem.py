"""The cross-entropy optimiser: update rule, determinism, checkpoint round trip, convergence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stick_mj.planning.cem import CEM


def test_table1_elite_count():
    assert CEM(np.zeros(3), 1.0, elite_frac=0.25, noise_factor=1.0, batch_size=50, seed=0).n_elite == 13


def test_update_rule_on_a_known_batch():
    cem = CEM(np.zeros(2), 1.0, elite_frac=0.5, noise_factor=2.0, batch_size=4, seed=0)
    cem.generation = 3
    thetas = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    stats = cem.tell(thetas, np.array([0.0, 3.0, 1.0, 2.0]))
    elites = thetas[[1, 3]]
    np.testing.assert_allclose(cem.mu, elites.mean(0))
    np.testing.assert_allclose(cem.sigma, elites.std(0) + 2.0 / 4)
    assert (stats.best, stats.mean, stats.elite_mean) == (3.0, 1.5, 2.5)
    np.testing.assert_array_equal(stats.best_theta, thetas[1])
    assert cem.generation == 4


def test_same_seed_same_batches_and_different_seed_differs():
    a, b, c = (CEM(np.zeros(5), 1.0, elite_frac=0.25, noise_factor=1.0, batch_size=8, seed=s) for s in (1, 1, 2))
    np.testing.assert_array_equal(a.ask(), b.ask())
    assert not np.array_equal(a.ask(), c.ask())


def _run(cem: CEM, generations: int) -> None:
    target = np.arange(cem.mu.size, dtype=float)
    for _ in range(generations):
        thetas = cem.ask()
        cem.tell(thetas, -((thetas - target) ** 2).sum(axis=1))


def test_checkpoint_round_trip_continues_bit_for_bit():
    straight = CEM(np.zeros(4), 1.0, elite_frac=0.25, noise_factor=1.0, batch_size=16, seed=7)
    _run(straight, 10)
    first = CEM(np.zeros(4), 1.0, elite_frac=0.25, noise_factor=1.0, batch_size=16, seed=7)
    _run(first, 4)
    # through JSON, as the training script's checkpoints store it
    state = json.loads(json.dumps({k: v.tolist() if isinstance(v, np.ndarray) else v
                                   for k, v in first.state_dict().items()}))
    resumed = CEM.from_state_dict(state)
    _run(resumed, 6)
    np.testing.assert_array_equal(resumed.mu, straight.mu)
    np.testing.assert_array_equal(resumed.sigma, straight.sigma)
    assert resumed.generation == 10


def test_converges_on_a_quadratic():
    cem = CEM(np.zeros(5), 2.0, elite_frac=0.25, noise_factor=0.5, batch_size=50, seed=0)
    _run(cem, 150)
    np.testing.assert_allclose(cem.mu, np.arange(5.0), atol=0.05)


@pytest.mark.parametrize("kwargs", [dict(batch_size=1), dict(elite_frac=0.0), dict(initial_std=0.0)])
def test_rejects_bad_settings(kwargs):
    args = dict(mu=np.zeros(2), initial_std=1.0, elite_frac=0.25, noise_factor=1.0, batch_size=8, seed=0) | kwargs
    with pytest.raises(ValueError):
        CEM(**args)
