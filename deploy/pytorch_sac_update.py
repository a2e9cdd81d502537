#!/usr/bin/env python3
"""The PyTorch reference for `learner bench-update`: one SAC gradient step, timed.

`deploy/bench-update.sh` runs it beside the learner in the same run, so the two are
compared as a ratio on the same machine and load. The step is the one a reader of
CleanRL's sac_continuous_action.py expects, with the shapes `learner bench-update` uses
(the paper's Table 1 networks on Pick-and-Lift):

    batch 256, state 55, action 7
    pi(s)      : 55 -> 64 -> 64 -> (mean, log_std), log_std clamped to [-20, 2]
    Q_j(s, a)  : 62 -> 64 -> 1, j = 1, 2, with Polyak targets (tau 0.005)
    y          = r + gamma (1 - d) (min_j Qbar_j(s', a') - alpha log pi(a' | s')),  a' ~ pi(s')
    L_Q        = sum_j mean (Q_j(s, a) - y)^2
    L_pi       = mean (alpha log pi(a~ | s) - min_j Q_j(s, a~)),                    a~ ~ pi(s)
    L_alpha    = -mean log_alpha (log pi(a~ | s) - |A|)         (target entropy -|A|)
    Adam, learning rate 3e-4, for all three.

With --compile the step runs under torch.compile (inductor, CPU), as LeanRL's compiled
CleanRL SAC does (its update functions, backward and optimizer steps included, compiled
whole); the warm-up steps compile it, and their time is reported apart as compile_s.

Usage: pytorch_sac_update.py [--steps 1000] [--warmup 100] [--threads 1] [--compile] [--json]
Needs the full torch==2.13.0 wheel (the same libtorch the learner links); --compile also
needs a C++ compiler (inductor generates and builds its kernels).
"""
import argparse
import copy
import json
import math
import time

import torch
from torch import nn

STATE, ACTION, BATCH, HIDDEN = 55, 7, 256, 64
GAMMA, TAU, LR = 0.99, 0.005, 3e-4


def mlp(inputs, outputs, hidden):
    layers, width = [], inputs
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, outputs))


class Actor(nn.Module):
    """A tanh-squashed Gaussian policy."""

    def __init__(self):
        super().__init__()
        self.net = mlp(STATE, 2 * ACTION, [HIDDEN, HIDDEN])

    def sample(self, s):
        mean, log_std = self.net(s).chunk(2, dim=1)
        log_std = log_std.clamp(-20.0, 2.0)
        noise = torch.randn_like(mean)
        u = mean + log_std.exp() * noise
        gaussian = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(1, keepdim=True)
        # log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)), the stable form.
        squash = (2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))).sum(1, keepdim=True)
        return u.tanh(), gaussian - squash


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed gradient steps")
    ap.add_argument("--warmup", type=int, default=100, help="untimed gradient steps first")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--compile", action="store_true", help="torch.compile the step (inductor)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    actor = Actor()
    q1, q2 = mlp(STATE + ACTION, 1, [HIDDEN]), mlp(STATE + ACTION, 1, [HIDDEN])
    q1_target, q2_target = copy.deepcopy(q1), copy.deepcopy(q2)
    log_alpha = torch.zeros(1, requires_grad=True)
    q_optimizer = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=LR)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=LR)
    alpha_optimizer = torch.optim.Adam([log_alpha], lr=LR)

    # One random batch, as `learner bench-update` uses.
    s, s2 = torch.randn(BATCH, STATE), torch.randn(BATCH, STATE)
    a = torch.rand(BATCH, ACTION) * 2.0 - 1.0
    r, d = torch.randn(BATCH, 1), torch.zeros(BATCH, 1)

    def gradient_step():
        alpha = log_alpha.exp().detach()
        with torch.no_grad():
            a2, log_pi2 = actor.sample(s2)
            x2 = torch.cat([s2, a2], 1)
            y = r + GAMMA * (1.0 - d) * (torch.min(q1_target(x2), q2_target(x2)) - alpha * log_pi2)
        x = torch.cat([s, a], 1)
        q_loss = (q1(x) - y).pow(2).mean() + (q2(x) - y).pow(2).mean()
        q_optimizer.zero_grad()
        q_loss.backward()
        q_optimizer.step()

        a_new, log_pi = actor.sample(s)
        x_new = torch.cat([s, a_new], 1)
        actor_loss = (alpha * log_pi - torch.min(q1(x_new), q2(x_new))).mean()
        actor_optimizer.zero_grad()
        actor_loss.backward()
        actor_optimizer.step()

        alpha_loss = -(log_alpha * (log_pi.detach() - ACTION)).mean()
        alpha_optimizer.zero_grad()
        alpha_loss.backward()
        alpha_optimizer.step()

        with torch.no_grad():
            for net, target in ((q1, q1_target), (q2, q2_target)):
                for p, p_target in zip(net.parameters(), target.parameters()):
                    p_target.mul_(1.0 - TAU).add_(p, alpha=TAU)

    if args.compile:
        gradient_step = torch.compile(gradient_step)
    start = time.perf_counter()
    for _ in range(args.warmup):
        gradient_step()
    warmup_s = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(args.steps):
        gradient_step()
    seconds = time.perf_counter() - start
    us, per_s = seconds / args.steps * 1e6, args.steps / seconds
    if args.json:
        impl = "pytorch-compiled" if args.compile else "pytorch-eager"
        out = {"impl": impl, "torch": torch.__version__, "threads": args.threads,
               "batch": BATCH, "obs": STATE, "act": ACTION, "us_per_step": us, "steps_per_s": per_s}
        if args.compile:
            # The warm-up's time less what its steps would take compiled: the compilation.
            out["compile_s"] = warmup_s - args.warmup * us / 1e6
        print(json.dumps(out))
    else:
        print(f"pytorch sac update: {us:.1f} us/step, {per_s:.0f} steps/s")


if __name__ == "__main__":
    main()
