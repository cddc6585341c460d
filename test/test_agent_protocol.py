"""TD3 and PPO share one Agent interface (learning.agent), with the same signatures, and one dispatch
from an algorithm's name to its class."""

import inspect
import re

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
    assert {algo: agent_class(algo) for algo in ALGOS} == {"td3": TD3, "ddpg": TD3, "ppo": PPO, "td3-nocpg": TD3,
                                                           "td3-kappa": TD3}
    with pytest.raises(ValueError, match=r"^unknown algo 'sac' \(expected one of td3, ddpg, ppo, td3-nocpg, td3-kappa\)$"):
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


def test_load_agent_refuses_by_name_and_dispatches_on_the_sidecars_algorithm(tmp_path):
    import json

    from robofish_ros.learning.policies import load_agent

    missing = tmp_path / "none.safetensors"
    with pytest.raises(FileNotFoundError, match=r"^policy file .*none\.safetensors not found$"):
        load_agent(missing)
    ppo = PPO(5, 1, seed=2, meta={"task": "station"}).save(tmp_path / "p.safetensors")
    td3 = TD3(5, 1, seed=4, meta={"task": "target"}).save(tmp_path / "t.safetensors")
    assert type(load_agent(ppo)) is PPO and load_agent(ppo).seeds == [2]
    assert type(load_agent(td3)) is TD3 and load_agent(td3).seeds == [4]
    # a DDPG sidecar says ddpg; it loads as a one-critic TD3
    from robofish_ros.learning.config import TD3Config
    ddpg = TD3(5, 1, TD3Config.ddpg(), seed=1).save(tmp_path / "d.safetensors")
    assert json.loads((tmp_path / "d.safetensors.json").read_text())["algo"] == "ddpg"
    assert load_agent(ddpg).n_critics == 1
    (tmp_path / "t.safetensors.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"^policy file .*t\.safetensors has no sidecar t\.safetensors\.json "
                                                r"\(it says which algorithm and task\)$"):
        load_agent(td3)
    (tmp_path / "t.safetensors.json").write_text(json.dumps({"obs_dim": 5}))
    with pytest.raises(ValueError, match=r"t\.safetensors\.json: unknown algo None \(expected td3, ddpg or ppo\)$"):
        load_agent(td3)
    # what load_agent is asked to require reaches the class's load
    with pytest.raises(ValueError, match="obs"):
        load_agent(ppo, obs_dim=7)


def test_an_old_torch_policy_file_loads_under_its_stem_and_its_task(tmp_path):
    import json

    from robofish_ros.learning import io
    from robofish_ros.learning.policies import load

    agent = TD3(5, 1, seed=0, meta={"task": "obstacle", "name": "trained"})
    state = {k: v.state_dict() for k, v in agent.seed_nets(0).items() if not k.endswith("_t")}
    src = tmp_path / "old-one.pt"
    io.save_torch(src, state, agent.sidecar(0))
    assert json.loads((tmp_path / "old-one.pt.json").read_text())["algo"] == "td3"
    pol = load(str(src))
    assert pol.name == "old-one" and pol.task == "obstacle"
    o = np.linspace(-1, 1, 10, dtype=np.float32).reshape(2, 5)
    np.testing.assert_allclose(pol.act(o, {}), agent.predict(o), atol=1e-6)
    assert load(str(src), task="obstacle").name == "old-one"
    with pytest.raises(ValueError, match=r"^policy .*old-one\.pt was trained for task 'obstacle', not 'target'$"):
        load(str(src), task="target")


@pytest.mark.parametrize("cls", [TD3, PPO])
def test_an_agents_policy_takes_its_task_and_drive_from_the_agent(cls):
    from robofish_ros.learning.policies import from_agent

    direct = from_agent(cls(5, 1, seed=0, meta={"task": "obstacle", "direct": True}))
    assert (direct.task, direct.direct) == ("obstacle", True)
    cpg = from_agent(cls(5, 1, seed=0, meta={}))
    assert (cpg.task, cpg.direct) == (None, False)


def test_a_broken_sidecar_is_named_in_the_error(tmp_path):
    from robofish_ros.learning.policies import load_agent

    path = TD3(5, 1, seed=0).save(tmp_path / "t.safetensors")
    (tmp_path / "t.safetensors.json").write_text("{broken")
    with pytest.raises(ValueError, match="^" + re.escape(f"{tmp_path / 't.safetensors.json'}: not valid JSON (Expecting")):
        load_agent(path)


def test_a_safetensors_file_is_read_by_the_control_layer_not_through_torch(tmp_path, monkeypatch):
    """learning.policies.load hands safetensors files (and builtin:, pid) to control.load_policy, the numpy
    reader; only old .pt files go through the torch agent."""
    from robofish_ros.learning import policies

    path = TD3(5, 1, seed=0, meta={"task": "target"}).save(tmp_path / "t.safetensors")

    def no_torch(*a, **k):
        raise AssertionError("read through the torch agent")
    monkeypatch.setattr(policies, "load_agent", no_torch)
    assert policies.load(str(path)).task == "target" and policies.load(str(path), task="target").name == "t"


@pytest.mark.parametrize("spec", ["pid", "builtin:td3-target"])
def test_the_names_of_builtin_policies_win_over_a_file_of_that_name(tmp_path, monkeypatch, spec):
    """``pid`` and ``builtin:NAME`` are names, never paths: a stray file of that name in the working folder
    is not read (here it is a torch file with a sidecar, which the .pt path would load)."""
    import shutil

    from robofish_ros.learning import io
    from robofish_ros.learning.policies import load

    monkeypatch.chdir(tmp_path)
    agent = TD3(5, 1, seed=0, meta={"task": "station"})
    io.save_torch(tmp_path / "x.pt", {k: v.state_dict() for k, v in agent.seed_nets(0).items() if not k.endswith("_t")},
                  agent.sidecar(0))
    shutil.copy(tmp_path / "x.pt", tmp_path / spec)
    shutil.copy(tmp_path / "x.pt.json", tmp_path / f"{spec}.json")
    pol = load(spec)
    assert pol.task != "station"  # the stray file's task: it was not read
