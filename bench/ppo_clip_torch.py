#!/usr/bin/python3
"""PPO-clip in PyTorch (CleanRL's ppo.py algorithm and defaults, the same 2 x 64 tanh networks)
on a NumPy CartPole-v1 (Gymnasium's equations and constants, Euler, 500-step limit), against
the toolkit's `rkhs` ppo-clip kind with the same budget, in one run: env steps per second of
training for both.

  /usr/bin/python3 bench/ppo_clip_torch.py --build build [--timesteps 51200] [--threads 2]

The environment is vectorized over the 4 copies in NumPy (cheap next to the networks), so the
Python side's time is the network work in torch plus its per-step overhead, as in CleanRL.
"""
import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np
import torch
import torch.nn as nn
from torch.distributions.categorical import Categorical


class CartPoles:
    """num CartPole-v1 copies (Gymnasium 1.x: Euler, theta 12 deg, x 2.4, 500 steps)."""
    g, mc, mp, l, f, tau = 9.8, 1.0, 0.1, 0.5, 10.0, 0.02

    def __init__(self, num, seed):
        self.rng = np.random.default_rng(seed)
        self.s = self.rng.uniform(-0.05, 0.05, (num, 4))
        self.t = np.zeros(num, dtype=int)

    def step(self, a):
        x, xd, th, thd = self.s.T
        force = np.where(a == 1, self.f, -self.f)
        c, s = np.cos(th), np.sin(th)
        mt, pml = self.mc + self.mp, self.mp * self.l
        temp = (force + pml * thd ** 2 * s) / mt
        tha = (self.g * s - c * temp) / (self.l * (4.0 / 3.0 - self.mp * c ** 2 / mt))
        xa = temp - pml * tha * c / mt
        self.s = np.stack([x + self.tau * xd, xd + self.tau * xa, th + self.tau * thd,
                           thd + self.tau * tha], axis=1)
        self.t += 1
        term = (np.abs(self.s[:, 0]) > 2.4) | (np.abs(self.s[:, 2]) > 12 * 2 * np.pi / 360)
        trunc = (self.t >= 500) & ~term
        done = term | trunc
        n = int(done.sum())
        if n:
            self.s[done] = self.rng.uniform(-0.05, 0.05, (n, 4))
            self.t[done] = 0
        return self.s.astype(np.float32), np.ones(len(a), np.float32), term, trunc


def layer(i, o, std=np.sqrt(2)):
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self):
        super().__init__()
        self.critic = nn.Sequential(layer(4, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor = nn.Sequential(layer(4, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 2, 0.01))

    def value(self, x):
        return self.critic(x)

    def act(self, x, action=None):
        dist = Categorical(logits=self.actor(x))
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action), dist.entropy(), self.critic(x)


def train_torch(total, seed):
    torch.manual_seed(seed)
    E, T, mb_count, epochs, gamma, lam, clip = 4, 128, 4, 4, 0.99, 0.95, 0.2
    envs = CartPoles(E, seed)
    agent = Agent()
    opt = torch.optim.Adam(agent.parameters(), lr=2.5e-4, eps=1e-5)
    obs_b = torch.zeros((T, E, 4)); act_b = torch.zeros((T, E)); logp_b = torch.zeros((T, E))
    rew_b = torch.zeros((T, E)); term_b = torch.zeros((T, E)); val_b = torch.zeros((T, E))
    obs = torch.tensor(envs.s, dtype=torch.float32)
    iterations = total // (E * T)
    t0 = time.perf_counter()
    for it in range(1, iterations + 1):
        for g in opt.param_groups:
            g["lr"] = (1.0 - (it - 1.0) / iterations) * 2.5e-4
        done = torch.zeros(E)
        for t in range(T):
            obs_b[t] = obs
            term_b[t] = done
            with torch.no_grad():
                a, lp, _, v = agent.act(obs)
            val_b[t] = v.flatten(); act_b[t] = a; logp_b[t] = lp
            o, r, te, tr = envs.step(a.numpy())
            rew_b[t] = torch.tensor(r)
            obs = torch.tensor(o)
            done = torch.tensor((te | tr).astype(np.float32))
        with torch.no_grad():  # CleanRL's GAE (truncation treated as done, as ppo.py does)
            nv = agent.value(obs).reshape(1, -1)
            adv = torch.zeros_like(rew_b); last = 0
            for t in reversed(range(T)):
                nonterm = 1.0 - (done if t == T - 1 else term_b[t + 1])
                nextv = nv if t == T - 1 else val_b[t + 1]
                delta = rew_b[t] + gamma * nextv * nonterm - val_b[t]
                adv[t] = last = delta + gamma * lam * nonterm * last
            ret = adv + val_b
        b_obs, b_act, b_logp = obs_b.reshape(-1, 4), act_b.reshape(-1), logp_b.reshape(-1)
        b_adv, b_ret, b_val = adv.reshape(-1), ret.reshape(-1), val_b.reshape(-1)
        idx = np.arange(E * T); mb = E * T // mb_count
        for _ in range(epochs):
            np.random.shuffle(idx)
            for s in range(0, E * T, mb):
                m = idx[s:s + mb]
                _, nlp, ent, nv2 = agent.act(b_obs[m], b_act.long()[m])
                ratio = (nlp - b_logp[m]).exp()
                a_n = (b_adv[m] - b_adv[m].mean()) / (b_adv[m].std() + 1e-8)
                pg = torch.max(-a_n * ratio, -a_n * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
                nv2 = nv2.view(-1)
                vc = b_val[m] + torch.clamp(nv2 - b_val[m], -clip, clip)
                vl = 0.5 * torch.max((nv2 - b_ret[m]) ** 2, (vc - b_ret[m]) ** 2).mean()
                loss = pg - 0.01 * ent.mean() + 0.5 * vl
                opt.zero_grad(); loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5); opt.step()
    return iterations * E * T, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--timesteps", type=int, default=51200)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; "
          f"load average at start {os.getloadavg()[0]:.2f}", flush=True)
    steps, sec = train_torch(args.timesteps, 0)
    py = steps / sec
    print(f"PyTorch PPO-clip (CleanRL ppo.py): {steps} env steps in {sec:.2f} s = {py:,.0f} steps/s",
          flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = os.path.join(tmp, "c.toml")
        with open(cfg, "w") as f:
            f.write('[experiment]\nkind = "ppo-clip"\nname = "speed"\n[env]\nname = "cartpole"\n'
                    f'[ppo_clip]\ntotal_timesteps = {args.timesteps}\n')
        subprocess.run([os.path.join(args.build, "rkhs"), "run", cfg, "--results", tmp,
                        "--threads", str(args.threads)], check=True, capture_output=True)
        with open(os.path.join(tmp, "speed", "seed-0", "summary.json")) as f:
            s = json.load(f)
    cpp = s["env_steps"] / s["train_seconds"]
    print(f"rkhs ppo-clip (analytic CartPole): {s['env_steps']} env steps in "
          f"{s['train_seconds']:.2f} s = {cpp:,.0f} steps/s", flush=True)
    print(f"ratio rkhs / torch = {cpp / py:.1f}x", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"torch_steps_per_s": py, "rkhs_steps_per_s": cpp, "ratio": cpp / py,
                       "torch": torch.__version__, "threads": args.threads}, f, indent=1)


if __name__ == "__main__":
    main()
