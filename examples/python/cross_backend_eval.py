#!/usr/bin/env python3
"""Train RKHS-PPO on one backend of an environment and evaluate the learned policy on every
backend (sampled and greedy actions), to separate what the learner finds from what the physics
allows.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/cross_backend_eval.py \
        experiments/configs/acrobot_target.toml --train-backend analytic \
        --set training.q_baseline='"state-value"' --set schedule.c=0.5 --seed 0

The config must describe one run: override its swept keys (the seed is set by --seed).
"""
import argparse

import numpy as np

import rkhs


def evaluate(policy, env_name, backend, episodes, seed, greedy):
    env = rkhs.make(env_name, backend=backend)
    rng = np.random.default_rng(seed)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total = 0.0
        while True:
            p = np.asarray(policy.probabilities(np.asarray(obs, dtype=float).reshape(1, -1)))[0]
            action = int(np.argmax(p)) if greedy else int(rng.choice(len(p), p=p))
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            if terminated or truncated:
                break
        returns.append(total)
    return float(np.mean(returns)), float(np.std(returns))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config")
    parser.add_argument("--train-backend", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], help="KEY=VALUE, as rkhs run")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--eval-seed", type=int, default=1000,
                        help="episode i starts from reset(seed = eval_seed + i)")
    args = parser.parse_args()
    overrides = [f'env.backend="{args.train_backend}"', f"seed={args.seed}"] + args.set
    ppo, env = rkhs.RkhsPpo.from_config(args.config, overrides)
    result = ppo.train(env)
    summary = result.summary
    print(f"trained on {args.train_backend}, seed {args.seed}: final training mean return "
          f"{summary['final_mean_return']:.1f}")
    env_name = env.name
    for backend in ("analytic", "box2d"):
        for greedy in (False, True):
            mean, std = evaluate(ppo.policy, env_name, backend, args.episodes, args.eval_seed,
                                 greedy)
            print(f"  on {backend:8s} {'greedy ' if greedy else 'sampled'}: {mean:8.1f} +- "
                  f"{std:5.1f} ({args.episodes} episodes)")


if __name__ == "__main__":
    main()
