#!/usr/bin/env python3
# PyTorch counterpart of BM_PpoUpdate in benchmarks/bench_rl.cpp: one PPO
# update of 2048 samples, 10 epochs of minibatch 64, policy and value MLPs
# 4 -> 256 -> 256 -> out (ReLU, orthogonal init, tanh-bounded mean,
# state-independent log-std), the clipped surrogate with per-minibatch
# advantage normalisation, entropy bonus, value loss, one Adam (eps 1e-5)
# over everything, global gradient clipping at 0.5, and the approx-KL and
# clip-fraction diagnostics: the arithmetic the C++ update does.
#
# PyTorch gets its best shot: the update runs in every variant that does the
# same arithmetic (Adam's for-loop or foreach implementation; log-density by
# hand or through torch.distributions.Normal) and the fastest median is
# reported with its variant. Prints Google Benchmark style JSON with the C++
# benchmark's name so the two outputs pair by name.
# Run with the Debian interpreter that has torch: /usr/bin/python3.
import argparse
import json
import math
import os
import statistics
import sys
import time

import torch

OBS, ACT, HIDDEN = 4, 2, 256
SAMPLES, EPOCHS, MINIBATCH = 2048, 10, 64
CLIP, ENT_COEF, VF_COEF, MAX_GRAD_NORM = 0.2, 0.0, 0.5, 0.5
HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


def make_mlp(out, head_gain):
    net = torch.nn.Sequential(torch.nn.Linear(OBS, HIDDEN), torch.nn.ReLU(), torch.nn.Linear(HIDDEN, HIDDEN),
                              torch.nn.ReLU(), torch.nn.Linear(HIDDEN, out))
    for layer, gain in zip((net[0], net[2], net[4]), (math.sqrt(2), math.sqrt(2), head_gain)):
        torch.nn.init.orthogonal_(layer.weight, gain)
        torch.nn.init.zeros_(layer.bias)
    return net


class Agent(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.actor = make_mlp(ACT, 0.01)
        self.critic = make_mlp(1, 1.0)
        self.log_std = torch.nn.Parameter(torch.zeros(ACT))


def make_update(foreach, use_distributions, data):
    obs, act, old_logp, adv, ret = data
    agent = Agent()
    params = list(agent.parameters())
    opt = torch.optim.Adam(params, lr=3e-4, eps=1e-5, foreach=foreach)

    def log_prob(mean, a):
        if use_distributions:
            return torch.distributions.Normal(mean, agent.log_std.exp()).log_prob(a).sum(1)
        z = (a - mean) * torch.exp(-agent.log_std)
        return (-0.5 * z * z - agent.log_std - HALF_LOG_2PI).sum(1)

    def update():
        stats = []
        for _ in range(EPOCHS):
            perm = torch.randperm(SAMPLES)
            for start in range(0, SAMPLES, MINIBATCH):
                idx = perm[start:start + MINIBATCH]
                mb_obs, mb_act, mb_old, mb_ret = obs[idx], act[idx], old_logp[idx], ret[idx]
                mb_adv = adv[idx]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                mean = torch.tanh(agent.actor(mb_obs))
                log_ratio = log_prob(mean, mb_act) - mb_old
                ratio = log_ratio.exp()
                pg_loss = torch.max(-mb_adv * ratio, -mb_adv * torch.clamp(ratio, 1 - CLIP, 1 + CLIP)).mean()
                entropy = (0.5 + HALF_LOG_2PI + agent.log_std).sum()
                v_loss = ((agent.critic(mb_obs).squeeze(-1) - mb_ret) ** 2).mean()
                loss = pg_loss - ENT_COEF * entropy + VF_COEF * v_loss
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, MAX_GRAD_NORM)
                opt.step()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clip_frac = ((ratio - 1).abs() > CLIP).float().mean()
                stats.append((approx_kl, clip_frac))
        return stats

    return update


def median_ms(fn, min_time, min_reps):
    """Median wall and CPU milliseconds of fn(), and the repetitions."""
    fn()  # warm-up: first calls allocate and pick kernels
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < min_reps or time.perf_counter() - start < min_time:
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return statistics.median(wall), statistics.median(cpu), len(wall)


def main():
    parser = argparse.ArgumentParser(description="PyTorch side of BM_PpoUpdate")
    parser.add_argument("--min-time", type=float, default=5.0, help="seconds per variant (default 5)")
    parser.add_argument("--min-reps", type=int, default=5, help="repetitions per variant at least (default 5)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts (default 1 2)")
    args = parser.parse_args()

    torch.manual_seed(0)
    with torch.no_grad():
        obs = torch.randn(SAMPLES, OBS)
        act = torch.randn(SAMPLES, ACT)
        probe = Agent()
        z = (act - torch.tanh(probe.actor(obs)))
        old_logp = (-0.5 * z * z - HALF_LOG_2PI).sum(1) + 0.01 * torch.randn(SAMPLES)
        adv = torch.randn(SAMPLES)
        ret = torch.randn(SAMPLES)
    data = (obs, act, old_logp, adv, ret)

    results = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        best = None
        for foreach in (False, True):
            for use_distributions in (False, True):
                label = f"adam foreach={foreach}, log-prob {'Normal' if use_distributions else 'by hand'}"
                ms, cpu_ms, reps = median_ms(make_update(foreach, use_distributions, data), args.min_time,
                                             args.min_reps)
                print(f"threads {threads} [{label}]: {ms:.1f} ms wall, {cpu_ms:.1f} ms CPU (median of {reps})",
                      file=sys.stderr)
                if best is None or ms < best[0]:
                    best = (ms, cpu_ms, reps, label)
        results.append({"name": f"BM_PpoUpdate/threads:{threads}/real_time", "real_time": best[0],
                        "cpu_time": best[1], "time_unit": "ms", "iterations": best[2], "aggregate_name": "median",
                        "variant": best[3]})

    context = {"library": "torch " + torch.__version__,
               "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
               "openblas_l2_size": os.environ.get("OPENBLAS_L2_SIZE", ""),
               "malloc_mmap_threshold": os.environ.get("MALLOC_MMAP_THRESHOLD_", ""),
               "samples": SAMPLES, "epochs": EPOCHS, "minibatch": MINIBATCH, "widths": [OBS, HIDDEN, HIDDEN]}
    json.dump({"context": context, "benchmarks": results}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
