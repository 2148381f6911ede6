"""`tfdqn.export_torch`: a PyTorch network becomes a blob that loads and
flies, through `tfdqn export`'s quantiser and gate, with honest metadata.

The network is a real one: a shipped blob's moves on its own flights,
learnt by a torch MLP here (a few seconds on one core)."""

import numpy as np
import pytest
import torch
from safetensors.numpy import save_file

import tfdqn
from scenario_files import ROOT

BLOB = ROOT / "policies" / "paper-n3.tfdqn"


def mlp(widths, seed=0):
    torch.manual_seed(seed)
    layers = []
    for k, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
        layers.append(torch.nn.Linear(a, b))
        if k < len(widths) - 2:
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


@pytest.fixture(scope="module")
def distilled():
    """A torch network trained to pick the shipped blob's moves (its best
    move among the shield's) on states from the blob's own flights: a
    classifier, whose logits the runtime's argmax reads as Q-values."""
    torch.set_num_threads(1)
    teacher = tfdqn.Policy(BLOB)
    env = tfdqn.make("paper-n3")
    states, moves = [], []
    for episode in range(6):
        obs, info = env.reset(seed=tfdqn.training_episode_seed(3, episode))
        done = False
        while not done:
            states.append(obs)
            moves.append(teacher.act(obs, info["action_mask"]))
            obs, _, terminated, truncated, info = env.step(teacher.decide(env))
            done = terminated or truncated
    x = torch.tensor(np.array(states))
    y = torch.tensor(moves)
    net = mlp([41, 64, 64, 6])
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(1500):
        idx = torch.randint(0, len(x), (256,), generator=g)
        loss = torch.nn.functional.cross_entropy(net(x[idx]), y[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net


def test_a_distilled_torch_network_exports_loads_and_flies(distilled, tmp_path):
    out = tmp_path / "distilled.tfdqn"
    report = tfdqn.export_torch(distilled, "paper-n3", out, steps=12_345, recipe="distilled from paper-n3")
    assert report["report"]["passed"] and report["report"]["agreement"] >= 0.98
    assert out.is_file() and (tmp_path / "distilled.tfdqn.export.json").is_file()
    policy = tfdqn.Policy(out)
    meta = policy.metadata
    assert meta["training_steps"] == 12_345
    assert meta["tool_version"].endswith("(recipe: distilled from paper-n3)")
    assert meta["gate"]["states"] == report["report"]["states"]
    # It flies like its teacher: within a tenth of the teacher's visible steps.
    student = tfdqn.evaluate(policy, "paper-n3", episodes=10, seed=1)
    teacher = tfdqn.evaluate(tfdqn.Policy(BLOB), "paper-n3", episodes=10, seed=1)
    assert student["avg_visible_steps"] >= 0.9 * teacher["avg_visible_steps"]
    assert student["collision_episodes"] == 0
    # The int8 network scores as the torch one does, up to the exporter's
    # constant shift per state (it centres the Q-values).
    env = tfdqn.make("paper-n3")
    obs, _ = env.reset(seed=77)
    with torch.no_grad():
        q_torch = distilled(torch.tensor(obs)).numpy()
    q_int8 = policy.q_values(obs)
    np.testing.assert_allclose(q_int8 - q_int8.mean(), q_torch - q_torch.mean(), atol=0.05 * np.ptp(q_torch) + 1e-6)


def test_a_state_dict_a_mapping_of_arrays_and_a_safetensors_file_give_the_same_blob(distilled, tmp_path):
    outs = {}
    arrays = {k: v.detach().numpy() for k, v in distilled.state_dict().items()}
    save_file(arrays, str(tmp_path / "net.safetensors"))
    for name, source in [
        ("module", distilled),
        ("state_dict", distilled.state_dict()),
        ("arrays", arrays),
        ("safetensors", tmp_path / "net.safetensors"),
    ]:
        out = tmp_path / f"{name}.tfdqn"
        tfdqn.export_torch(source, "paper-n3", out, steps=1, calibration_states=300)
        outs[name] = out.read_bytes()
    assert len(set(outs.values())) == 1


def test_unstated_metadata_stays_unstated(distilled, tmp_path):
    out = tmp_path / "plain.tfdqn"
    report = tfdqn.export_torch(distilled, "paper-n3", out, calibration_states=300)
    meta = tfdqn.Policy(out).metadata
    assert meta["training_steps"] == 0 and "recipe" not in meta["tool_version"]
    assert report["env_steps"] is None and report["recipe"] is None


def test_a_network_below_the_gate_writes_nothing(tmp_path):
    # Untrained (torch's initialisation from seed 0): its Q-values differ by
    # less than int8 resolves on about 6 % of the states.
    out = tmp_path / "random.tfdqn"
    with pytest.raises(ValueError, match="below 98 %: no blob written .*allow_low_agreement=True"):
        tfdqn.export_torch(mlp([41, 64, 64, 6], seed=0), "paper-n3", out)
    assert list(tmp_path.iterdir()) == []
    report = tfdqn.export_torch(mlp([41, 64, 64, 6], seed=0), "paper-n3", out, allow_low_agreement=True)
    assert not report["report"]["passed"] and out.is_file()


@pytest.mark.parametrize(
    "network, message",
    [
        (torch.nn.Sequential(torch.nn.Linear(41, 8), torch.nn.Tanh(), torch.nn.Linear(8, 6)), "is a Tanh"),
        (torch.nn.Sequential(torch.nn.Linear(41, 8), torch.nn.LayerNorm(8), torch.nn.Linear(8, 6)), "is a LayerNorm"),
        (mlp([40, 8, 6]), "reads 40 features; an observation contract has 41 .* or 60"),
        (mlp([41, 8, 7]), "scores 7 actions but paper-n3 offers 6"),
        (mlp([41, 6]), "1 linear layers: the runtime flies 2 to 4"),
        (mlp([41, 8, 8, 8, 8, 6]), "5 linear layers"),
        (mlp([41, 200, 6]), "200 outputs, more than the runtime's 128"),
        (torch.nn.Sequential(torch.nn.Linear(41, 8, bias=False), torch.nn.ReLU(), torch.nn.Linear(8, 6)), "no bias"),
        ({"a.weight": np.ones((8, 41)), "b.weight": np.ones((6, 8))}, "has no a.bias"),
        ({"0.weight": np.ones((8, 41)), "0.bias": np.ones(8), "2.weight": np.ones((6, 9)), "2.bias": np.ones(6)},
         "layer 1 reads 9 inputs but layer 0 gives 8"),
        ({"0.weight": np.full((8, 41), np.inf), "0.bias": np.ones(8), "2.weight": np.ones((6, 8)), "2.bias": np.ones(6)},
         "not finite"),
        ({"0.running_mean": np.ones(8)}, "only Linear weights and biases"),
        ("weights.bin", "must be .safetensors"),
    ],
)
def test_unsupported_networks_are_refused_by_name(tmp_path, network, message):
    with pytest.raises((ValueError, TypeError), match=message):
        tfdqn.export_torch(network, "paper-n3", tmp_path / "x.tfdqn")
    assert not (tmp_path / "x.tfdqn").exists()


def test_bad_arguments(distilled, tmp_path):
    with pytest.raises(ValueError, match="must end in .tfdqn"):
        tfdqn.export_torch(distilled, "paper-n3", tmp_path / "x.bin")
    with pytest.raises(ValueError, match="recipe"):
        tfdqn.export_torch(distilled, "paper-n3", tmp_path / "x.tfdqn", recipe="x" * 100)
    with pytest.raises(ValueError, match="no-such-scenario"):
        tfdqn.export_torch(distilled, "no-such-scenario", tmp_path / "x.tfdqn")
    with pytest.raises(TypeError, match="network must be"):
        tfdqn.export_torch(42, "paper-n3", tmp_path / "x.tfdqn")
    assert list(tmp_path.iterdir()) == []
