"""PPO in one file, CleanRL-style, over unirider's native Gymnasium VectorEnv: torch and numpy,
no Stable-Baselines3.

    python examples/ppo_vector.py --seed 0                       # ride, 256 riders, 0.8M steps
    python examples/ppo_vector.py --seed 0 --total-steps 300000 --test-episodes 200

Writes a run folder (``--out``, default ``runs/ppo-vector-ride-s<seed>``) that
``python -m training.curves`` reads like a ``training.train`` run: ``evaluations.jsonl`` (the
validation stream's survival every ``--eval-freq`` steps, with wall and CPU seconds),
``config.json``, ``agent.pt`` (the final policy and its observation normaliser),
``test.json`` (the final policy on the first ``--test-episodes`` episodes of the *test*
stream, by ``unirider.evaluation``'s own evaluation: survival with its Wilson 95 % interval)
and ``manifest.json``. The folder is written whole or not at all.

The algorithm is CleanRL's ``ppo_continuous_action.py`` (clipped surrogate, GAE, per-minibatch
advantage normalisation, value loss, global gradient clipping, a linearly annealed learning
rate), with what this environment needs: a small initial exploration noise (σ = e^-1.5 of
τmax; σ = 1 throws the rider off), running normalisation of observations and of rewards (by
the running standard deviation of the discounted return), and the VectorEnv's next-step
autoreset: the step after a rider's episode ended only resets it (reward 0, action ignored),
so it is masked out of the loss; its observation is the ended episode's last, whose value
bootstraps a time-limit truncation.
"""

from __future__ import annotations

import argparse
import io
import json
import resource
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import unirider
from torch import nn
from torch.distributions import Normal
from unirider.evaluation.cli import evaluate
from unirider.evaluation.metrics import episode_metrics, summarize
from unirider.evaluation.outputs import staged_run, write_bytes, write_json
from unirider.evaluation.policies import Policy
from unirider.evaluation.rollouts import run_episodes
from unirider.evaluation.streams import TEST_SEED, VALIDATION_SEED


@dataclass
class Args:
    seed: int = 0
    task: str = "ride"
    total_steps: int = 800_000
    num_envs: int = 256
    num_steps: int = 16  # per rider per rollout: a rollout is num_envs · num_steps steps
    num_minibatches: int = 4
    update_epochs: int = 5
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_coef: float = 0.2
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.5
    hidden: int = 64
    num_threads: int = 2  # the batch's
    torch_threads: int = 1
    eval_freq: int = 50_000
    eval_episodes: int = 32
    test_episodes: int = 0
    out: str | None = None
    overwrite: bool = False


def cpu_seconds() -> float:
    """CPU time of this process (every thread) and its waited-for children."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class RunningMeanStd:
    """Mean and variance of a stream of batches (Chan et al.'s parallel update)."""

    def __init__(self, shape: tuple[int, ...] = ()) -> None:
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, x: np.ndarray) -> None:
        if len(x) == 0:
            return
        mean, var, n = x.mean(axis=0), x.var(axis=0), len(x)
        delta, total = mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total


def normalized(obs: np.ndarray, rms: RunningMeanStd) -> np.ndarray:
    return np.clip((obs - rms.mean) / np.sqrt(rms.var + 1e-8), -10.0, 10.0).astype(np.float32)


def layer(n_in: int, n_out: int, gain: float) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.orthogonal_(lin.weight, gain)
    nn.init.zeros_(lin.bias)
    return lin


class Agent(nn.Module):
    """Separate tanh MLPs for the value and the Gaussian policy's mean; a state-free log σ."""

    def __init__(self, n_obs: int, n_act: int, hidden: int, log_std_init: float) -> None:
        super().__init__()
        g = np.sqrt(2.0)
        self.critic = nn.Sequential(
            layer(n_obs, hidden, g), nn.Tanh(), layer(hidden, hidden, g), nn.Tanh(), layer(hidden, 1, 1.0)
        )
        self.actor = nn.Sequential(
            layer(n_obs, hidden, g), nn.Tanh(), layer(hidden, hidden, g), nn.Tanh(), layer(hidden, n_act, 0.01)
        )
        self.log_std = nn.Parameter(torch.full((1, n_act), float(log_std_init)))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor(x)
        dist = Normal(mean, self.log_std.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(x)


def as_policy(agent: Agent, obs_rms: RunningMeanStd, name: str) -> Policy:
    """The deterministic policy (the Gaussian's mean, clipped) as ``unirider.evaluation`` steps it."""

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            mean = agent.actor(torch.from_numpy(normalized(obs, obs_rms)))
        return np.clip(mean.numpy().astype(np.float64), -1.0, 1.0)

    return Policy(name, None, act)


def validation(agent: Agent, obs_rms: RunningMeanStd, args: Args) -> dict[str, float]:
    eps = run_episodes(
        as_policy(agent, obs_rms, "ppo-vector"), args.task, args.eval_episodes, VALIDATION_SEED, 0, args.num_threads, {}
    )
    s = summarize([episode_metrics(unirider.Model(), e) for e in eps], with_ci=False)
    return {k: s[k] for k in ("survival_rate", "mean_length_s", "mean_return")}


def gae(rewards, values, next_value, terminated, truncated, resetting, args: Args) -> np.ndarray:
    """Generalised advantage estimates of a (T, N) rollout. A step that only reset its rider
    gets none (it is masked out of the loss) and the step before it ended an episode: nothing
    flows back across it; a truncated step bootstraps from the value of its last observation
    (the next row's, valued when the reset step was taken), a terminated one from nothing."""
    T = len(rewards)
    advantages = np.zeros_like(rewards)
    last = np.zeros(rewards.shape[1], np.float32)
    for t in reversed(range(T)):
        v_next = next_value if t == T - 1 else values[t + 1]
        delta = rewards[t] + args.gamma * v_next * ~terminated[t] - values[t]
        carry = ~(terminated[t] | truncated[t])
        last = np.where(resetting[t], 0.0, delta + args.gamma * args.gae_lambda * carry * last)
        advantages[t] = last
    return advantages


def update_policy(
    agent, optimizer, obs, actions, logp_old, advantages, returns, valid, minibatch: int, args: Args
) -> dict:
    """``update_epochs`` passes of clipped-surrogate SGD over the rollout's valid steps."""
    keep = torch.from_numpy(valid.reshape(-1))
    b_obs = torch.from_numpy(obs.reshape(-1, obs.shape[-1]))[keep]
    b_act = actions.reshape(-1, actions.shape[-1])[keep]
    b_logp = logp_old.reshape(-1)[keep]
    b_adv = torch.from_numpy(advantages.reshape(-1))[keep]
    b_ret = torch.from_numpy(returns.reshape(-1).astype(np.float32))[keep]
    n = len(b_obs)
    clip_fractions = []
    for _ in range(args.update_epochs):
        order = torch.randperm(n)
        for start in range(0, n, minibatch):
            mb = order[start : start + minibatch]
            _, logp, entropy, value = agent.act(b_obs[mb], b_act[mb])
            ratio = (logp - b_logp[mb]).exp()
            adv = b_adv[mb]
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            pg_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
            v_loss = 0.5 * ((value - b_ret[mb]) ** 2).mean()
            loss = pg_loss + args.vf_coef * v_loss
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
            optimizer.step()
            clip_fractions.append(((ratio - 1.0).abs() > args.clip_coef).float().mean().item())
    return {
        "pg_loss": pg_loss.item(),
        "v_loss": v_loss.item(),
        "clip_fraction": float(np.mean(clip_fractions)),
        "std": agent.log_std.exp().mean().item(),
    }


def train(args: Args, work: Path) -> dict:
    """Trains; writes ``evaluations.jsonl`` into ``work`` as it goes; returns the final agent."""
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.torch_threads)
    envs = gym.make_vec(
        "unirider/IwaseAstrom-v1", num_envs=args.num_envs, vectorization_mode="vector_entry_point",
        num_threads=args.num_threads, task=args.task,
    )  # fmt: skip
    n_obs, n_act = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    agent = Agent(n_obs, n_act, args.hidden, args.log_std_init)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    N, T = args.num_envs, args.num_steps
    minibatch = max(N * T // args.num_minibatches, 1)

    obs_buf = np.zeros((T, N, n_obs), np.float32)
    act_buf = torch.zeros((T, N, n_act))
    logp_buf, val_buf = torch.zeros((T, N)), torch.zeros((T, N))
    rew_buf = np.zeros((T, N), np.float32)
    term_buf, trunc_buf, reset_buf = (np.zeros((T, N), bool) for _ in range(3))
    obs_rms, ret_rms = RunningMeanStd((n_obs,)), RunningMeanStd()
    discounted = np.zeros(N)  # each rider's running discounted return, for the reward scale

    # Rider i of the training stream, seeded as SB3's VecEnv seeds it: (seed + i, i).
    raw_obs, _ = envs.reset(seed=[args.seed + i for i in range(N)])
    resetting = np.zeros(N, bool)  # this step only resets the rider: its last one ended an episode
    evaluations: list[dict] = []
    next_eval, steps = args.eval_freq, 0
    t0, c0 = time.perf_counter(), cpu_seconds()
    with open(work / "evaluations.jsonl", "w") as log:
        while steps < args.total_steps:  # steps: transitions of the riders' episodes (not reset steps)
            if args.anneal_lr:
                optimizer.param_groups[0]["lr"] = args.learning_rate * (1.0 - steps / args.total_steps)
            for t in range(T):
                obs_rms.update(raw_obs[~resetting].astype(np.float64))
                obs_buf[t] = normalized(raw_obs, obs_rms)
                with torch.no_grad():
                    action, logp, _, value = agent.act(torch.from_numpy(obs_buf[t]))
                act_buf[t], logp_buf[t], val_buf[t] = action, logp, value
                raw_obs, reward, terminated, truncated, _ = envs.step(
                    np.clip(action.numpy().astype(np.float64), -1.0, 1.0)
                )
                live = ~resetting
                discounted = np.where(live, discounted * args.gamma + reward, 0.0)
                ret_rms.update(discounted[live])
                rew_buf[t] = np.where(live, np.clip(reward / np.sqrt(ret_rms.var + 1e-8), -10.0, 10.0), 0.0)
                term_buf[t], trunc_buf[t], reset_buf[t] = terminated & live, truncated & live & ~terminated, resetting
                steps += int(live.sum())
                resetting = terminated | truncated
            with torch.no_grad():
                next_value = agent.value(torch.from_numpy(normalized(raw_obs, obs_rms))).numpy()
            values = val_buf.numpy()
            advantages = gae(rew_buf, values, next_value, term_buf, trunc_buf, reset_buf, args)
            stats = update_policy(
                agent,
                optimizer,
                obs_buf,
                act_buf,
                logp_buf,
                advantages,
                advantages + values,
                ~reset_buf,
                minibatch,
                args,
            )
            if args.eval_freq > 0 and (steps >= next_eval or steps >= args.total_steps):
                next_eval += args.eval_freq
                row = {"timesteps": steps, "wall_s": time.perf_counter() - t0, "cpu_s": cpu_seconds() - c0}
                row.update(validation(agent, obs_rms, args))
                row.update(stats)
                log.write(json.dumps(row) + "\n")
                log.flush()
                evaluations.append(row)
                print(f"{steps:>9} steps {row['wall_s']:6.0f} s wall {row['cpu_s']:6.0f} s CPU: "
                      f"validation survival {row['survival_rate']:.2f}", flush=True)  # fmt: skip
    envs.close()
    return {
        "steps": steps,
        "wall_s": time.perf_counter() - t0,
        "cpu_s": cpu_seconds() - c0,
        "agent": agent,
        "obs_rms": obs_rms,
    }


def save(agent: Agent, obs_rms: RunningMeanStd, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save({"state_dict": agent.state_dict(), "obs_mean": obs_rms.mean, "obs_var": obs_rms.var}, buffer)
    write_bytes(path, buffer.getvalue())


def parse_args(argv=None) -> Args:
    d = Args()
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for name, value in asdict(d).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, bool):
            ap.add_argument(flag, action=argparse.BooleanOptionalAction, default=value)
        else:
            ap.add_argument(flag, type=type(value) if value is not None else str, default=value)
    args = Args(**vars(ap.parse_args(argv)))
    for name in (
        "total_steps",
        "num_envs",
        "num_steps",
        "num_minibatches",
        "update_epochs",
        "num_threads",
        "torch_threads",
    ):
        if getattr(args, name) < 1:
            ap.error(f"argument --{name.replace('_', '-')}: must be >= 1, got {getattr(args, name)}")
    if args.eval_freq > 0 and args.eval_episodes < 1:
        ap.error(f"argument --eval-episodes: must be >= 1 when evaluating, got {args.eval_episodes}")
    if args.out is None:
        args.out = f"runs/ppo-vector-{args.task}-s{args.seed}"
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    with staged_run(Path(args.out), args.overwrite) as work:
        record = {"name": Path(args.out).name, **asdict(args), "algo": "ppo-vector", "validation_seed": VALIDATION_SEED}
        write_json(work / "config.json", record)
        result = train(args, work)
        save(result["agent"], result["obs_rms"], work / "agent.pt")
        record.update(timesteps_done=result["steps"], wall_s=result["wall_s"], cpu_s=result["cpu_s"])
        if args.test_episodes > 0:
            policy = as_policy(result["agent"], result["obs_rms"], Path(args.out).name)
            summary = evaluate([policy], task=args.task, episodes=args.test_episodes, seed=TEST_SEED,
                               num_threads=args.num_threads, out=None, progress=False, quiet=True)  # fmt: skip
            summary = summary[policy.name]
            keys = ("survival_rate", "survival_ci95", "mean_length_s", "mean_length_s_ci95")
            record["test"] = {k: summary.get(k) for k in keys} | {"episodes": args.test_episodes}
            write_json(work / "test.json", record["test"])
        write_json(work / "config.json", record)
    test = record.get("test")
    line = f"{record['timesteps_done']} steps in {record['wall_s']:.0f} s wall, {record['cpu_s']:.0f} s CPU"
    if test:
        lo, hi = test["survival_ci95"]
        survival = f"{100 * test['survival_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"
        line += f"; test survival {survival} of {test['episodes']} episodes"
    print(f"saved {args.out}: {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
