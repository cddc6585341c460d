"""A benchmark nobody here wrote: our TD3 and PPO solve Gymnasium's Pendulum-v1 (slow: ~2 and ~5 min).

Run with ``bash scripts/test.sh --slow`` or ``robofish bench pendulum --algo td3|ppo``.
"""

import pytest

from robofish_ros.learning.pendulum import SETTINGS, SOLVED, solve


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_solves_pendulum_within_the_documented_budget(algo):
    r = solve(algo)
    assert r["train_steps"] == SETTINGS[algo]["steps"]
    assert r["mean_return"] >= SOLVED, r
