"""SAC update throughput next to the bare PyTorch ceiling of the same networks and batch.

``ours``: ``SACAgent.update()`` (replay sampling, twin-Q critic step, actor step, temperature
step, target-entropy schedule, Polyak averaging, metrics).
``ceiling``: the unavoidable compute of one update written straight-line on preallocated tensors:
target computation (actor on next obs + target critic, no grad), critic forward/backward + Adam,
actor forward/backward through the critic + Adam. No replay, no temperature, no schedule, no
Polyak, no metrics. ``ratio = ours / ceiling`` in updates per second (target >= 0.8).

Usage::

    python benchmarks/bench_sac.py [--obs-dim 42] [--k 4] [--hidden 256 256] [--batch 256]
        [--updates 100] [--repeats 7] [--threads 1]

Reports medians over ``--repeats`` timed blocks of ``--updates`` updates each.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from torch.nn import functional as F

from allocator.sac import SACAgent, SACConfig, set_torch_threads

WARMUP_UPDATES = 20
BUFFER_FILL = 10_000


def make_agent(policy: str, obs_dim: int, k: int, hidden: tuple[int, ...], batch: int) -> SACAgent:
    agent = SACAgent(
        obs_dim, k, SACConfig(policy=policy, hidden_sizes=hidden, batch_size=batch), seed=0
    )
    rng = np.random.default_rng(0)
    obs = rng.random((BUFFER_FILL, obs_dim), dtype=np.float32)
    agent.buffer.add(
        obs,
        agent.random_actions(BUFFER_FILL),
        rng.random(BUFFER_FILL),
        obs,
        rng.random(BUFFER_FILL) < 0.01,
        np.zeros(BUFFER_FILL),
    )
    return agent


def bare_step_fn(agent: SACAgent, batch: int):
    """A closure doing the ceiling's compute with the agent's networks and optimisers."""
    gen = torch.Generator().manual_seed(1)
    b = agent.buffer.sample(batch)
    obs, act, rew, nxt = b.obs, b.action, b.reward, b.next_obs
    not_done = 1.0 - b.terminated
    actor, critic, target = agent.actor, agent.critic, agent.critic_target
    actor_params = list(actor.parameters())
    alpha, gamma = 0.01, 0.99

    def step() -> None:
        with torch.no_grad():
            a2, lp2 = actor(nxt).rsample_with_log_prob(gen)
            y = rew + gamma * not_done * (torch.minimum(*target(nxt, a2)) - alpha * lp2)
        q1, q2 = critic(obs, act)
        loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        agent.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        agent.critic_opt.step()
        a, lp = actor(obs).rsample_with_log_prob(gen)
        actor_loss = (alpha * lp - torch.minimum(*critic(obs, a))).mean()
        for p, g in zip(actor_params, torch.autograd.grad(actor_loss, actor_params), strict=True):
            p.grad = g
        agent.actor_opt.step()

    return step


def time_blocks(fn, updates: int, repeats: int) -> float:
    """Median updates per second over ``repeats`` blocks of ``updates`` calls."""
    for _ in range(WARMUP_UPDATES):
        fn()
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(updates):
            fn()
        rates.append(updates / (time.perf_counter() - start))
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--obs-dim", type=int, default=42, help="4 UAVs: 10 * 4 + 2")
    parser.add_argument("--k", type=int, default=4)
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--policies", nargs="+", default=["dirichlet", "gaussian-softmax", "logistic-normal"]
    )
    args = parser.parse_args()
    set_torch_threads(args.threads)
    hidden = tuple(args.hidden)
    print(
        f"obs_dim={args.obs_dim} K={args.k} hidden={list(hidden)} batch={args.batch} "
        f"threads={torch.get_num_threads()} torch={torch.__version__}; "
        f"median of {args.repeats} x {args.updates} updates"
    )
    print(f"{'policy':<18}{'ours [upd/s]':>14}{'ceiling [upd/s]':>17}{'ms/upd':>9}{'ratio':>8}")
    for policy in args.policies:
        # Interleave the two measurements so that machine-load drift hits both alike.
        ours_agent = make_agent(policy, args.obs_dim, args.k, hidden, args.batch)
        bare = bare_step_fn(
            make_agent(policy, args.obs_dim, args.k, hidden, args.batch), args.batch
        )
        ours_rates, bare_rates = [], []
        for _ in range(args.repeats):
            ours_rates.append(time_blocks(ours_agent.update, args.updates, 1))
            bare_rates.append(time_blocks(bare, args.updates, 1))
        ours, ceiling = statistics.median(ours_rates), statistics.median(bare_rates)
        print(f"{policy:<18}{ours:>14.1f}{ceiling:>17.1f}{1000 / ours:>9.2f}{ours / ceiling:>8.2f}")


if __name__ == "__main__":
    main()
