"""TD3 and PPO share one Agent interface (learning.agent), with the same signatures, and one dispatch
from an algorithm's name to its class."""

import inspect

import numpy as np
import pytest

from robofish_ros.learning.agent import Agent, agent_class
from robofish_ros.learning.config import ALGOS
from robofish_ros.learning.ppo import PPO
from robofish_ros.learning.td3 import TD3

METHODS = ("learn", "predict", "deploy_actor", "sidecar", "save", "save_checkpoint", "load")


def _params(cls, name):
    sig = inspect.signature(getattr(cls, name))
    return [(p.name, p.kind, p.default) for p in sig.parameters.values()]


@pytest.mark.parametrize("name", METHODS)
def test_td3_and_ppo_have_the_protocols_signatures(name):
    want = _params(Agent, name)
    assert _params(TD3, name) == want
    assert _params(PPO, name) == want


def test_one_dispatch_from_algorithm_to_class():
    assert {algo: agent_class(algo) for algo in ALGOS} == {"td3": TD3, "ddpg": TD3, "ppo": PPO, "td3-nocpg": TD3}
    with pytest.raises(ValueError, match=r"^unknown algo 'sac' \(expected one of td3, ddpg, ppo, td3-nocpg\)$"):
        agent_class("sac")


@pytest.mark.parametrize("cls", [TD3, PPO])
def test_save_takes_a_seed_and_extra_sidecar_fields(tmp_path, cls):
    import json
    agent = cls(5, 1, seed=3, meta={"task": "target"})
    path = agent.save(tmp_path / "a.safetensors", k=0, meta={"validation": {"score": 0.5}})
    side = json.loads((tmp_path / "a.safetensors.json").read_text())
    assert side["seed"] == 3 and side["validation"] == {"score": 0.5} and agent.seeds == [3]
    back = cls.load(path, 5, 1, "target")
    o = np.linspace(-1, 1, 10, dtype=np.float32).reshape(2, 5)
    np.testing.assert_array_equal(back.predict(o), agent.predict(o))
    if cls is PPO:
        with pytest.raises(ValueError, match="one seed"):
            agent.save(tmp_path / "b.safetensors", k=1)


@pytest.mark.parametrize("cls", [TD3, PPO])
def test_an_agents_policy_takes_its_name_and_sidecar_from_the_agent(cls):
    from robofish_ros.learning.policies import from_agent

    named = cls(5, 1, seed=0, meta={"task": "target", "name": "td3-target"})
    assert from_agent(named).name == "td3-target"
    assert from_agent(named, name="mine").name == "mine"
    assert from_agent(cls(5, 1, seed=0, meta={"task": "target"})).name == "net"
    assert from_agent(named).meta == named.sidecar(0) and from_agent(named).meta["seed"] == 0  # what it ships with
