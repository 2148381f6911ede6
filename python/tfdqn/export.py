"""A Q-network trained in Python (PyTorch, Stable-Baselines3) as a
flash-ready ``.tfdqn`` blob, through ``tfdqn export``'s quantiser and gate."""

import json
import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from tfdqn import _core

# The modules a supported network is made of: linear layers with ReLU
# between them (what the runtime's integer kernels compute), and modules
# that compute nothing.
_PASSIVE = {"Sequential", "ReLU", "Flatten", "Identity", "Dropout", "ModuleList", "ModuleDict"}


def export_torch(
    network,
    scenario: str,
    out_path,
    *,
    steps: int | None = None,
    recipe: str | None = None,
    calibration_states: int | None = None,
    allow_low_agreement: bool = False,
) -> dict[str, Any]:
    """Writes ``network`` as a blob at ``out_path`` (``.tfdqn``), and the
    agreement report beside it as ``<out_path>.export.json``; returns the
    report.

    ``network``: a PyTorch ``nn.Module`` (for SB3's DQN, ``model.q_net``; for
    an actor, a ``Sequential`` of its layers), its ``state_dict()``, a
    mapping of names to numpy arrays, or the path of a ``.safetensors``
    file. Supported: 2 to 4 ``Linear`` layers with ``ReLU`` between them and
    nothing after the last; it reads the observation of contract v1 (41
    features) or v2 (60) and scores the scenario's moves. The layers are
    taken in the module's order (a file's in the natural order of their
    names). Any other module raises ``ValueError`` naming it.

    The export is ``tfdqn export``'s: calibration states from the network's
    own shielded flights on ``scenario``, the same int8 quantiser, the same
    98 % agreement gate (below it nothing is written and ``ValueError``
    says why, unless ``allow_low_agreement``), the scenario's training
    envelope. The blob records only what you state: ``steps`` (training
    steps, 0 when not given) and ``recipe`` (kept in its writer's name).
    """
    layers = _linear_layers(network)
    text = _core.export_layers(
        layers,
        str(scenario),
        os.fspath(out_path),
        None if steps is None else _non_negative(steps, "steps"),
        recipe,
        None if calibration_states is None else _non_negative(calibration_states, "calibration_states"),
        bool(allow_low_agreement),
    )
    return json.loads(text)


def _non_negative(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    return int(value)


def _linear_layers(network) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(weight, bias)`` of each linear layer, float32, weight ``out x in``."""
    if isinstance(network, (str, os.PathLike)):
        return _pairs(_load_safetensors(os.fspath(network)), natural=True)
    if hasattr(network, "modules") and hasattr(network, "state_dict"):
        _check_modules(network)
        return _pairs(network.state_dict(), natural=False)
    if isinstance(network, Mapping):
        return _pairs(network, natural=False)
    raise TypeError(
        f"network must be a torch nn.Module, a state_dict, a mapping of arrays or a .safetensors path, "
        f"not {type(network).__name__}"
    )


def _check_modules(module) -> None:
    for name, m in module.named_modules():
        kind = type(m).__name__
        if kind == "Linear":
            if getattr(m, "bias", None) is None:
                raise ValueError(f"layer {name or kind} has no bias: give each Linear layer bias=True")
            continue
        if kind in _PASSIVE or (list(m.children()) and not list(m.parameters(recurse=False))):
            continue
        raise ValueError(
            f"module {name or '(root)'} is a {kind}: the runtime flies Linear layers with ReLU between them"
        )


def _load_safetensors(path: str) -> dict[str, np.ndarray]:
    if not path.endswith(".safetensors"):
        raise ValueError(f"{path}: a weight file must be .safetensors")
    try:
        from safetensors.numpy import load_file
    except ImportError as e:
        raise ImportError("reading .safetensors needs the `safetensors` package (pip install safetensors)") from e
    return load_file(path)


def _natural_key(name: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _as_array(value, name: str) -> np.ndarray:
    if hasattr(value, "detach"):
        value = value.detach().cpu().float().numpy()
    a = np.asarray(value)
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name} holds {a.dtype} values, not numbers")
    return np.ascontiguousarray(a, dtype=np.float32)


def _pairs(params: Mapping, natural: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    names = list(params.keys())
    if natural:
        names.sort(key=_natural_key)
    layers = []
    for name in names:
        if not name.endswith(".weight") and name != "weight":
            if not name.endswith(".bias") and name != "bias":
                raise ValueError(f"parameter {name}: a supported network holds only Linear weights and biases")
            continue
        prefix = name[: -len("weight")]
        weight = _as_array(params[name], name)
        if weight.ndim != 2:
            raise ValueError(f"parameter {name} has shape {weight.shape}: a Linear weight is out x in")
        bias_name = prefix + "bias"
        if bias_name not in params:
            raise ValueError(f"parameter {name} has no {bias_name}: give each Linear layer a bias")
        bias = _as_array(params[bias_name], bias_name)
        if bias.shape != (weight.shape[0],):
            raise ValueError(f"{bias_name} has shape {bias.shape}, but {name} has {weight.shape[0]} outputs")
        layers.append((weight, bias))
    for k in range(1, len(layers)):
        if layers[k][0].shape[1] != layers[k - 1][0].shape[0]:
            raise ValueError(
                f"linear layer {k} reads {layers[k][0].shape[1]} inputs but layer {k - 1} gives "
                f"{layers[k - 1][0].shape[0]}: pass one Q-network (for SB3's DQN, model.q_net, not model.policy)"
            )
    return layers
