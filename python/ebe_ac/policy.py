"""The policies of a `learner export` file with numpy alone (no torch): each is the MLP
the learner trained (ReLU between layers, optional input normalization); `act(x)` is the
deterministic action tanh(mean), as evaluation and deployment run it."""
import json

import numpy as np


def read_safetensors(path):
    """(metadata, {name: float32 array}) of a safetensors file of f32 tensors."""
    with open(path, "rb") as f:
        data = f.read()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + n])
    meta = header.pop("__metadata__", {})
    tensors = {}
    for name, info in header.items():
        if info["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {info['dtype']}, expected F32")
        start, end = info["data_offsets"]
        raw = data[8 + n + start:8 + n + end]
        tensors[name] = np.frombuffer(raw, np.float32).reshape(info["shape"])
    return meta, tensors


class Policy:
    """Policy `name` of an export file."""

    def __init__(self, meta, tensors, name):
        self.name = name
        self.action = int(meta["action_size"])
        self.gaussian = meta.get("head", "squashed_gaussian") == "squashed_gaussian"
        layers = sorted({int(k.split(".")[1]) for k in tensors
                         if k.startswith(name + ".") and k.split(".")[1].isdigit()})
        self.layers = [(tensors[f"{name}.{i}.weight"], tensors[f"{name}.{i}.bias"]) for i in layers]
        self.normalized = meta[f"{name}.normalized"] == "true"
        if self.normalized:
            self.mean = tensors[f"{name}.obs_mean"]
            self.inv_std = tensors[f"{name}.obs_inv_std"]
            self.clip = float(meta["normalization"].rsplit(",", 1)[1].strip(" )"))

    def act(self, x):
        """tanh(mean) for inputs `x` ([input] or [rows, input])."""
        h = np.asarray(x, np.float32)
        if self.normalized:
            h = np.clip((h - self.mean) * self.inv_std, -self.clip, self.clip)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w.T + b
            if i + 1 < len(self.layers):
                h = np.maximum(h, 0.0)
        return np.tanh(h[..., :self.action])


def load_policy(path):
    """{name: Policy} of an export file, the deployed policy first (EBE-AC: pi_s, pi_z),
    and its metadata."""
    meta, tensors = read_safetensors(path)
    return {name: Policy(meta, tensors, name) for name in meta["policies"].split(",")}, meta
