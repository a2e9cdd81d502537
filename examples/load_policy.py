#!/usr/bin/env python3
"""Rebuild the policies of a `learner export` file in PyTorch, from the file alone.

    python3 examples/load_policy.py POLICIES.safetensors

Needs only `torch` (the safetensors format is read here: 8 bytes of header length, a
JSON header, the raw data). Each policy is an `nn.Sequential` of Linear and ReLU layers
whose last layer gives the Gaussian's mean and log-std (head `squashed_gaussian`: SAC,
DIAYN, EBE-AC) or the action before its tanh alone (head `deterministic`: TD3); the
action is tanh(mean) when acting deterministically. Runs every policy on the file's `check.inputs` and prints one
JSON line: the largest difference from the `check.mean_actions` that the exporter's own
(pure Rust) policy computed.
"""
import json
import sys

import torch
from torch import nn


def read_safetensors(path):
    """(metadata, {name: float32 tensor}) of a safetensors file of f32 tensors."""
    with open(path, "rb") as f:
        data = f.read()
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    tensors = {}
    for name, info in header.items():
        assert info["dtype"] == "F32", f"{name}: {info['dtype']}"
        start, end = info["data_offsets"]
        raw = bytearray(data[8 + n + start : 8 + n + end])
        tensors[name] = torch.frombuffer(raw, dtype=torch.float32).reshape(info["shape"])
    return meta, tensors


class Policy(nn.Module):
    """Policy `name` of an exported file: optional input normalization, the MLP, the
    clamped log-std, tanh squashing."""

    def __init__(self, meta, tensors, name):
        super().__init__()
        hidden = [int(h) for h in meta[f"{name}.hidden_sizes"].split(",") if h]
        self.action = int(meta["action_size"])
        self.gaussian = meta.get("head", "squashed_gaussian") == "squashed_gaussian"
        outputs = 2 * self.action if self.gaussian else self.action
        sizes = [int(meta[f"{name}.input_size"])] + hidden + [outputs]
        layers = []
        for i, (n_in, n_out) in enumerate(zip(sizes, sizes[1:])):
            layers.append(nn.Linear(n_in, n_out))
            if i + 2 < len(sizes):
                layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers)
        prefix = name + "."
        self.net.load_state_dict(
            {k[len(prefix):]: v for k, v in tensors.items()
             if k.startswith(prefix) and k[len(prefix)].isdigit()}
        )
        self.normalized = meta[f"{name}.normalized"] == "true"
        if self.normalized:
            self.register_buffer("obs_mean", tensors[prefix + "obs_mean"])
            self.register_buffer("obs_inv_std", tensors[prefix + "obs_inv_std"])
            self.clip = float(meta["normalization"].rsplit(",", 1)[1].strip(" )"))
        self.log_std_min, self.log_std_max = (float(v) for v in meta["log_std_clamp"].split(","))

    def forward(self, x):
        """Mean and clamped log-std of the pre-squash Gaussian (log-std None for a
        deterministic head)."""
        if self.normalized:
            x = ((x - self.obs_mean) * self.obs_inv_std).clamp(-self.clip, self.clip)
        if not self.gaussian:
            return self.net(x), None
        mean, log_std = self.net(x).split(self.action, dim=-1)
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def act(self, x, deterministic=True):
        """The deterministic action tanh(mean); sampled, a Gaussian's draw (a
        deterministic head's exploration noise is the trainer's business)."""
        mean, log_std = self(x)
        if deterministic or log_std is None:
            return torch.tanh(mean)
        return torch.tanh(mean + log_std.exp() * torch.randn_like(mean))


def main(path):
    meta, tensors = read_safetensors(path)
    worst, report = 0.0, {}
    for name in meta["policies"].split(","):
        policy = Policy(meta, tensors, name)
        with torch.no_grad():
            got = policy.act(tensors[f"{name}.check.inputs"])
        diff = (got - tensors[f"{name}.check.mean_actions"]).abs().max().item()
        report[name] = diff
        worst = max(worst, diff)
    print(json.dumps({"max_abs_diff": worst, "per_policy": report,
                      "method": meta["method"], "task": meta["task"]}))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: load_policy.py POLICIES.safetensors")
    main(sys.argv[1])
