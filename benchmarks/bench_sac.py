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

``--variants`` times the candidates of a faster update (issue 27), interleaved, per 256 replayed
samples (one default update), against Adam's per-parameter loop (what trained the committed
runs): its fused kernel (the default, ``SACConfig.fused_adam``) and, on it, the twin critics as
one stacked network, the networks under bf16 autocast (their outputs back in fp32, so the
Dirichlet and the losses stay fp32), one update of a batch 4x ``--batch`` in place of four (the
same samples per step). Speed only: whether the
allocator loses with one is a training comparison (docs/allocator.md#speed).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from allocator.networks import LEAKY_RELU_SLOPE
from allocator.sac import SACAgent, SACConfig, set_torch_threads

WARMUP_UPDATES = 20
BUFFER_FILL = 10_000


def make_agent(
    policy: str, obs_dim: int, k: int, hidden: tuple[int, ...], batch: int, **config: Any
) -> SACAgent:
    config = SACConfig(policy=policy, hidden_sizes=hidden, batch_size=batch, **config)
    agent = SACAgent(obs_dim, k, config, seed=0)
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


class _BF16(torch.nn.Module):
    """A network run under bf16 autocast, its output back in fp32."""

    def __init__(self, net: torch.nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return self.net(x).float()


class _StackedTwinQ(torch.nn.Module):
    """The two critics of a ``TwinQ`` as one stack of weights, both evaluated by one batched
    matmul per layer (the same initial weights)."""

    def __init__(self, twin: torch.nn.Module) -> None:
        super().__init__()
        layers = [(a, b) for a, b in zip(twin.q1, twin.q2, strict=True)
                  if isinstance(a, torch.nn.Linear)]  # fmt: skip
        self.weights = torch.nn.ParameterList(
            torch.stack([a.weight.detach().T, b.weight.detach().T]) for a, b in layers
        )
        self.biases = torch.nn.ParameterList(
            torch.stack([a.bias.detach(), b.bias.detach()])[:, None, :] for a, b in layers
        )

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = torch.cat([obs, action], dim=-1)
        h = x.expand(2, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = F.leaky_relu(h, LEAKY_RELU_SLOPE)
        return h[0].squeeze(-1), h[1].squeeze(-1)


def variant_agents(policy: str, obs_dim: int, k: int, hidden: tuple[int, ...], batch: int):
    """{name: (agent, updates per default update)} of ``--variants``, the reference first."""
    bf16 = make_agent(policy, obs_dim, k, hidden, batch)
    bf16.actor.net = _BF16(bf16.actor.net)
    for twin in (bf16.critic, bf16.critic_target):
        twin.q1, twin.q2 = _BF16(twin.q1), _BF16(twin.q2)
    stacked = make_agent(policy, obs_dim, k, hidden, batch)
    stacked.critic_target = _StackedTwinQ(stacked.critic).requires_grad_(False)
    stacked.critic = _StackedTwinQ(stacked.critic)
    stacked.critic_opt = torch.optim.Adam(stacked.critic.parameters(), lr=stacked.config.lr,
                                          fused=True)  # fmt: skip
    stacked._critic_params = list(stacked.critic.parameters())
    stacked._target_params = list(stacked.critic_target.parameters())
    return {
        "loop Adam (until now)": (
            make_agent(policy, obs_dim, k, hidden, batch, fused_adam=False),
            1,
        ),
        "fused Adam (default)": (make_agent(policy, obs_dim, k, hidden, batch), 1),
        "stacked twin critics": (stacked, 1),
        "bf16 networks": (bf16, 1),
        f"batch {4 * batch}, 1/4 updates": (make_agent(policy, obs_dim, k, hidden, 4 * batch), 4),
    }


def time_variants(args: argparse.Namespace, hidden: tuple[int, ...]) -> None:
    for policy in args.policies:
        agents = variant_agents(policy, args.obs_dim, args.k, hidden, args.batch)
        rates: dict[str, list[float]] = {name: [] for name in agents}
        for _ in range(args.repeats):  # interleaved: load drift hits every variant alike
            for name, (agent, per) in agents.items():
                rates[name].append(per * time_blocks(agent.update, max(1, args.updates // per), 1))
        base = statistics.median(next(iter(rates.values())))
        print(f"{policy}: {'variant':<24}{'updates/s of 256':>19}{'x loop Adam':>13}")
        for name, values in rates.items():
            r = statistics.median(values)
            print(f"{'':<{len(policy) + 2}}{name:<24}{r:>19.1f}{r / base:>13.2f}")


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
    parser.add_argument("--variants", action="store_true",
                        help="time the faster-update candidates against ours instead")  # fmt: skip
    args = parser.parse_args()
    set_torch_threads(args.threads)
    hidden = tuple(args.hidden)
    print(
        f"obs_dim={args.obs_dim} K={args.k} hidden={list(hidden)} batch={args.batch} "
        f"threads={torch.get_num_threads()} torch={torch.__version__}; "
        f"median of {args.repeats} x {args.updates} updates"
    )
    if args.variants:
        time_variants(args, hidden)
        return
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
