"""The control layer's public API: load_policy / default_policy_spec, the policy file format
(safetensors + sidecar), its refusals (one clear message each), convert-policy for old .pt files."""

import json
import shutil

import numpy as np
import pytest

from robofish_ros.control import (BUILTINS, POLICY_DIR, NetPolicy, PIDCPGPolicy, Policy, PolicyFileError,
                                  default_policy_spec, load_policy)
from robofish_ros.control import policy_file as pf

NETS = [b for b in BUILTINS if b != "pid"]


def test_default_policy_spec():
    assert default_policy_spec("target") == "builtin:td3-target"
    assert default_policy_spec("obstacle") == "builtin:td3-obstacle"
    assert default_policy_spec("station") == "builtin:td3-station"
    assert default_policy_spec("target", direct=True) == "builtin:td3nocpg-target"
    with pytest.raises(ValueError, match="no shipped direct-drive"):
        default_policy_spec("station", direct=True)
    with pytest.raises(ValueError, match="unknown task 'swim'"):
        default_policy_spec("swim")


@pytest.mark.parametrize("name", NETS)
def test_every_builtin_is_a_safetensors_pair_that_acts(name):
    path = POLICY_DIR / f"{name}.safetensors"
    assert pf.sniff(path) == "safetensors" and pf.sidecar_path(path).is_file()
    assert not list(POLICY_DIR.glob("*.pt")), "no pickle ships in the package"
    pol = load_policy(f"builtin:{name}")
    assert isinstance(pol, NetPolicy) and isinstance(pol, Policy) and pol.name == name
    pol.reset(3)
    obs = np.random.default_rng(0).standard_normal((3, pol.obs_dim)).astype(np.float32)
    a = pol.act(obs, {})
    assert a.shape == (3, pol.act_dim) and a.dtype == np.float64 and np.all(np.abs(a) <= 1.0)
    # one fish at a time: the same fish gets the same action whatever the batch
    assert np.array_equal(pol.act(obs[1:2], {}), a[1:2])
    # the file keeps the critics too (fine-tuning), and every sidecar key of the training run
    tensors, side = pf.read(path)
    assert any(k.startswith(("q1.", "critic.")) for k in tensors)
    for key in ("algo", "obs_dim", "act_dim", "task", "direct", "config", "command", "code_version", "config_hash",
                "train_args", "validation", "normalisation"):
        assert key in side, key


def test_pid_reads_info_not_obs():
    pol = load_policy("pid")
    assert isinstance(pol, PIDCPGPolicy) and load_policy("builtin:pid").pid_cfg == pol.pid_cfg
    pol.reset(2)
    a = pol.act(np.zeros((2, 12), np.float32), {"heading_error": np.array([0.5, -0.5]), "r": np.zeros(2)})
    assert a.shape == (2, 1) and a[0, 0] > 0 > a[1, 0] and a[0, 0] == -a[1, 0]


def test_load_policy_refuses_another_task():
    with pytest.raises(ValueError, match="trained for task 'target', not 'station'"):
        load_policy("builtin:td3-target", task="station")
    assert load_policy("builtin:td3-station", task="station").act_dim == 2


def _copy(tmp_path, name="td3-target"):
    dst = tmp_path / f"{name}.safetensors"
    shutil.copy(POLICY_DIR / f"{name}.safetensors", dst)
    shutil.copy(POLICY_DIR / f"{name}.safetensors.json", pf.sidecar_path(dst))
    return dst


def test_a_copied_file_is_the_builtin(tmp_path):
    p = _copy(tmp_path)
    a, b = load_policy(str(p)), load_policy("builtin:td3-target")
    assert a.name == "td3-target" and a.task == "target"
    o = np.random.default_rng(1).standard_normal((5, 12)).astype(np.float32)
    assert np.array_equal(a.act(o, {}), b.act(o, {}))


def _rewrite(path, **changes):
    tensors, side = pf.read(path)
    tensors.update(changes.pop("tensors", {}))
    for k in changes.pop("drop", ()):
        del tensors[k]
    side.update(changes)
    pf.write(path, tensors, side)


def test_refusals_name_the_file_and_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="did you mean builtin:td3-target"):
        load_policy("td3-target")
    with pytest.raises(ValueError, match="unknown builtin policy 'nope'"):
        load_policy("builtin:nope")
    with pytest.raises(FileNotFoundError, match=r"policy file .*missing\.safetensors not found"):
        load_policy(str(tmp_path / "missing.safetensors"))
    with pytest.raises(PolicyFileError, match="is a directory, not a policy file"):
        load_policy(str(tmp_path))
    txt = tmp_path / "notes.safetensors"
    txt.write_text("just some text\n")
    with pytest.raises(PolicyFileError, match=r"notes\.safetensors is not a safetensors policy file"):
        load_policy(str(txt))
    p = _copy(tmp_path)
    pf.sidecar_path(p).unlink()
    with pytest.raises(FileNotFoundError, match=r"td3-target\.safetensors has no sidecar td3-target\.safetensors\.json"):
        load_policy(str(p))


@pytest.mark.parametrize("change,match", [
    ({"obs_dim": 27}, "actor layer 0 takes 12 inputs but the sidecar's obs_dim = 27"),
    ({"act_dim": 2}, "the actor gives 1 actions but the sidecar says act_dim = 2"),
    ({"obs_dim": "12"}, "'obs_dim' must be a positive whole number"),
    ({"algo": "sac"}, "sidecar says algo 'sac'"),
    ({"task": "swim"}, "unknown task 'swim'"),
    ({"tensors": {"actor.2.weight": np.zeros((128, 64), np.float32)}}, "actor layer 2 takes 64 inputs but the previous"),
    ({"tensors": {"actor.0.bias": np.zeros(128, np.float64)}}, r"actor\.0\.bias is float64, expected float32"),
    ({"tensors": {"actor.4.bias": np.array([np.nan], np.float32)}}, "holds NaN or inf"),
    ({"drop": ["actor.4.bias"]}, "actor layer 4 lacks its bias"),
])
def test_a_wrong_file_is_refused_with_its_reason(tmp_path, change, match):
    p = _copy(tmp_path)
    _rewrite(p, **change)
    with pytest.raises(PolicyFileError, match=match) as e:
        load_policy(str(p))
    assert str(p) in str(e.value)


def test_wrong_task_in_a_file(tmp_path):
    p = _copy(tmp_path)
    with pytest.raises(ValueError, match="trained for task 'target', not 'obstacle'"):
        load_policy(str(p), task="obstacle")


def test_broken_sidecar_json(tmp_path):
    p = _copy(tmp_path)
    pf.sidecar_path(p).write_text("{broken")
    with pytest.raises(PolicyFileError, match="not valid JSON"):
        load_policy(str(p))


def _old_pt(tmp_path, name="td3-target"):
    """A policy as training wrote it before safetensors: a torch state dict + .pt.json sidecar."""
    from robofish_ros.learning import io
    from robofish_ros.learning.td3 import TD3
    agent = TD3.load(POLICY_DIR / f"{name}.safetensors")
    state = {k: v.state_dict() for k, v in agent.seed_nets(0).items() if not k.endswith("_t")}
    src = tmp_path / f"{name}.pt"
    io.save_torch(src, state, json.loads((POLICY_DIR / f"{name}.safetensors.json").read_text()))
    return src


def test_a_torch_file_gets_the_conversion_command(tmp_path):
    src = _old_pt(tmp_path)
    with pytest.raises(PolicyFileError, match=r"torch \(pickle\) policy file.*robofish convert-policy .*td3-target\.pt "
                                              r".*td3-target\.safetensors"):
        load_policy(str(src))


def test_convert_policy_round_trip(tmp_path, capsys):
    from robofish_ros.cli import main
    from robofish_ros.learning.policies import load
    src = _old_pt(tmp_path)
    # old files stay readable in the learning layer (torch.load(weights_only=True))
    old = load(str(src))
    assert main(["convert-policy", str(src), "--json"]) == 0
    r = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    dst = tmp_path / "td3-target.safetensors"
    assert r["policy"] == str(dst) and r["tensors"] == 18 and r["algo"] == "td3"
    new = load_policy(str(dst))
    o = np.random.default_rng(2).standard_normal((9, 12)).astype(np.float32)
    assert np.array_equal(new.act(o, {}), old.act(o, {}))
    side = json.loads(pf.sidecar_path(dst).read_text())
    assert side["converted_from"] == "td3-target.pt" and side["command"].startswith("robofish train")
    # a second conversion of a safetensors file, and a missing file, are refused by name
    assert main(["convert-policy", str(dst)]) == 2
    assert "already a safetensors policy file" in capsys.readouterr().err
    assert main(["convert-policy", str(tmp_path / "none.pt")]) == 2
    assert "none.pt not found" in capsys.readouterr().err


def test_learning_round_trip_keeps_critics(tmp_path):
    """An agent saved by learning and loaded back (fine-tuning) has the same critics; control reads its actor."""
    import torch

    from robofish_ros.learning.policies import from_agent
    from robofish_ros.learning.td3 import TD3
    agent = TD3(12, 1, seed=4, meta={"task": "target"})
    p = agent.save(tmp_path / "a.safetensors")
    back = TD3.load(p, task="target")
    for k in ("q1", "q2", "actor"):
        for x, y in zip(getattr(agent, k).parameters(), getattr(back, k).parameters()):
            assert torch.equal(x, y)
    o = np.random.default_rng(3).standard_normal((4, 12)).astype(np.float32)
    assert np.array_equal(load_policy(str(p)).act(o, {}), from_agent(agent).act(o, {}))


@pytest.mark.parametrize("squash", [True, False])
def test_net_policy_is_the_mlp_row_by_row(squash):
    """Against a float64 MLP written out here: ReLU between layers, tanh only when squashed, the
    output clipped to [-1, 1]; a row gets bit-identical actions alone, in any batch, in any order."""
    rng = np.random.default_rng(7)
    sizes = [(16, 5), (16, 16), (3, 16)]
    layers = [(rng.standard_normal(s) * 0.8, rng.standard_normal(s[0]) * 0.5) for s in sizes]
    pol = NetPolicy(layers, squash)
    obs = (rng.standard_normal((40, 5)) * 2).astype(np.float32)
    h = obs.astype(np.float64)
    for k, (W, b) in enumerate(layers):
        W32, b32 = np.float32(W).astype(np.float64), np.float32(b).astype(np.float64)
        h = h @ W32.T + b32
        h = np.maximum(h, 0.0) if k < len(layers) - 1 else h
    want = np.clip(np.tanh(h) if squash else h, -1.0, 1.0)
    got = pol.act(obs, {})
    assert got.shape == (40, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, want, atol=2e-5)
    assert squash or (np.abs(h) > 1.0).any()  # the clip is exercised
    assert not squash or not np.allclose(got, np.clip(h, -1, 1), atol=1e-3)  # tanh is applied
    perm = rng.permutation(40)
    assert np.array_equal(pol.act(obs[perm], {})[np.argsort(perm)], got)
    assert np.array_equal(np.stack([pol.forward_one(o) for o in obs]), got)


def test_net_policy_defaults_and_refusals():
    layers = [(np.ones((4, 3)), np.zeros(4)), (np.ones((2, 4)), np.zeros(2))]
    pol = NetPolicy(layers, True)
    assert (pol.name, pol.task, pol.direct, pol.meta, pol.obs_dim, pol.act_dim) == ("net", None, False, {}, 3, 2)
    meta = {"seed": 4}
    assert NetPolicy(layers, False, name="x", direct=True, meta=meta).meta == meta
    with pytest.raises(ValueError, match="^NetPolicy needs at least one layer$"):
        NetPolicy([], True)


def test_net_policy_refuses_layers_that_do_not_chain():
    with pytest.raises(ValueError, match="^NetPolicy layer 1: weight \\(4, 6\\) and bias \\(4,\\) do not chain$"):
        NetPolicy([(np.zeros((5, 3)), np.zeros(5)), (np.zeros((4, 6)), np.zeros(4))], True)
    with pytest.raises(ValueError, match="layer 0"):
        NetPolicy([(np.zeros((5, 3)), np.zeros(4))], True)
