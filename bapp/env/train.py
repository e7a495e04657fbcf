"""``bapp-train``: train a policy for ``planner=learned`` with sb3-contrib's MaskablePPO.

    bapp-train experiment=fig3 train.lethality=[0.7,0.9] train.steps=200000 train.out=outputs/train/fig3

The command line is bapp-run's (the same Hydra config tree, composed and refused the same way)
plus the ``train.*`` keys (conf/config.yaml). The policy acts on :class:`PolicyFeatures` of
``bapp/HazardMapping-v0``; the training trials are those of root seed ``train.seed``, which
must differ from ``seed`` (the trials the verdicts read). In ``train.out``: checkpoint.zip
(resumed from when there, ``train.resume``), progress.csv or TensorBoard events, policy.npz
(the exported policy ``planner.policy`` reads, numpy only), train.json (the command, seeds,
steps, wall time, commit, versions) and learning_curve.png. Needs ``pip install 'bapp[rl]'``.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path

from bapp.run.errors import first_line

PROG = "bapp-train"
USAGE = f"""usage: {PROG} [KEY=VALUE ...]

Train a MaskablePPO policy on bapp's environment for planner=learned (docs/env.md).
Overrides are bapp-run's (experiment=fig3, lethality=0.9, ...) plus train.* keys:
  train.steps, train.seed, train.envs, train.lethality, train.out, train.resume, train.log,
  train.checkpoint_every, train.learning_rate, train.n_steps, train.batch_size, train.gamma,
  train.ent_coef, train.progress (see `bapp-run --cfg job`).
"""


def _fail(line: str) -> int:
    print(f"{PROG}: error: {line}", file=sys.stderr)
    return 2


def make_env(overrides, seed: int):
    """One training environment: the features the learned planner sees, a Monitor for the
    episode returns, trials of root seed ``seed`` in order."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    from bapp.env import ENV_ID
    from bapp.env.wrappers import PolicyFeatures

    env = PolicyFeatures(gym.make(ENV_ID, overrides=list(overrides)))
    env.reset(seed=seed)  # the first reset sets the root seed; the later ones walk its trials
    return Monitor(env)


class _Env:
    def __init__(self, overrides, seed):
        self.overrides, self.seed = list(overrides), seed

    def __call__(self):
        return make_env(self.overrides, self.seed)


def export(model, path, meta: dict) -> Path:
    """Write the policy of a MaskablePPO model (an MLP with tanh) as a numpy policy file."""
    import torch.nn as nn

    from bapp.env.policy import save_policy

    layers = []
    for mod in list(model.policy.mlp_extractor.policy_net) + [model.policy.action_net]:
        if isinstance(mod, nn.Linear):
            layers.append((mod.weight.detach().cpu().numpy().T, mod.bias.detach().cpu().numpy()))
        elif not isinstance(mod, nn.Tanh):
            raise ValueError(f"cannot export a policy layer {type(mod).__name__}; allowed: Linear and Tanh")
    return save_policy(path, layers, meta)


def learning_curve(csv: Path, png: Path) -> bool:
    """Plot the mean episode return against the steps from progress.csv."""
    import pandas as pd

    if not csv.is_file():
        return False
    df = pd.read_csv(csv)
    if "rollout/ep_rew_mean" not in df or "time/total_timesteps" not in df:
        return False
    df = df.dropna(subset=["rollout/ep_rew_mean"])
    if df.empty:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(df["time/total_timesteps"], df["rollout/ep_rew_mean"], color="#9467bd")
    ax.set_xlabel("environment steps (robot moves)")
    ax.set_ylabel("mean episode return\n(entropy drop, training trials)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--help" in argv or "-h" in argv:
        print(USAGE)
        return 0
    from bapp.run import sweep

    try:
        plan = sweep.compose_jobs(argv, check_dirs=False)
    except sweep.Refused as exc:
        return _fail(str(exc))
    if len(plan.jobs) != 1:
        return _fail(f"{shlex.join(argv)}: composes to {len(plan.jobs)} jobs; bapp-train trains on one config")
    job = plan.jobs[0]
    tc = job.train
    if tc.seed == job.seed:
        return _fail(f"train.seed={tc.seed}: the same root seed as seed={job.seed}, whose trials the verdicts "
                     "read; allowed: another seed (held-out training trials)")
    try:
        from sb3_contrib import MaskablePPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.logger import configure
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError as exc:
        return _fail(f"needs the rl extra ({first_line(str(exc))}); allowed: pip install 'bapp[rl]'")
    if tc.log == "tensorboard":
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            return _fail("train.log=tensorboard: the tensorboard package is not installed; allowed: csv, or "
                         "pip install tensorboard")
    import torch

    torch.set_num_threads(1)  # one thread: the small MLP gains nothing from more, and they fight the envs'
    out = Path(tc.out).expanduser()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _fail(f"train.out={tc.out!r}: cannot create it ({type(exc).__name__}: {exc})")
    base = [a for a in sweep.canonical(argv) if not a.startswith("train.")]
    lams = tc.lethality or [job.mission.lethality]
    fns = [_Env(base + [f"lethality={lams[i % len(lams)]}"], tc.seed + i) for i in range(tc.envs)]
    vec = DummyVecEnv(fns)
    ckpt = out / "checkpoint.zip"
    resumed = tc.resume and ckpt.is_file()
    if resumed:
        model = MaskablePPO.load(ckpt, env=vec, device="cpu")
    else:
        model = MaskablePPO("MlpPolicy", vec, learning_rate=tc.learning_rate, n_steps=tc.n_steps,
                            batch_size=tc.batch_size, gamma=tc.gamma, ent_coef=tc.ent_coef, seed=tc.seed,
                            device="cpu", verbose=0)
    model.set_logger(configure(str(out), [tc.log]))
    done = int(model.num_timesteps)
    todo = max(tc.steps - done, 0)

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar, self.next_ckpt = None, (done // tc.checkpoint_every + 1) * tc.checkpoint_every

        def _on_training_start(self):
            if tc.progress:
                from tqdm import tqdm

                self.bar = tqdm(total=tc.steps, initial=done, unit="step", desc=PROG, file=sys.stderr)

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.n = self.num_timesteps
                self.bar.refresh() if self.n_calls % 50 == 0 else None
            if self.num_timesteps >= self.next_ckpt:
                self.model.save(ckpt)
                self.next_ckpt += tc.checkpoint_every
            return True

        def _on_training_end(self):
            if self.bar is not None:
                self.bar.n = self.num_timesteps
                self.bar.close()

    from bapp.run.provenance import git_state

    commit, dirty = git_state()  # the code this run trains with (read now: the tree may change while it runs)
    start = time.time()
    try:
        if todo:
            model.learn(total_timesteps=todo, callback=Progress(), reset_num_timesteps=False, progress_bar=False)
    except KeyboardInterrupt:
        model.save(ckpt)
        print(f"{PROG}: interrupted at {model.num_timesteps} steps; checkpoint saved; resume with: "
              f"{shlex.join([PROG, *argv])}", file=sys.stderr)
        return 130
    wall = time.time() - start
    model.save(ckpt)
    import sb3_contrib
    import stable_baselines3

    from bapp import MODEL_VERSION

    record = {"command": shlex.join([PROG, *argv]), "train_seed": tc.seed, "verdict_seed": job.seed,
              "lethalities": lams, "steps": int(model.num_timesteps), "steps_this_run": int(model.num_timesteps) - done,
              "resumed_from": done if resumed else None, "wall_seconds_this_run": round(wall, 1),
              "commit": commit, "dirty": dirty, "model_version": MODEL_VERSION, "config": job.resolved,
              "versions": {"torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
                           "sb3_contrib": sb3_contrib.__version__}}
    prev = out / "train.json"
    if resumed and prev.is_file():
        try:
            old = json.loads(prev.read_text())
            record["wall_seconds_total"] = round(old.get("wall_seconds_total", old.get("wall_seconds_this_run", 0))
                                                 + wall, 1)
        except (OSError, ValueError):
            pass
    record.setdefault("wall_seconds_total", round(wall, 1))
    from bapp.env._walk import moves

    n_actions = len(moves(job.mission.grid.allow_stay))
    export(model, out / "policy.npz", {"n_actions": n_actions, "allow_stay": job.mission.grid.allow_stay,
                                       "training": {k: record[k] for k in ("command", "train_seed", "steps",
                                                                           "wall_seconds_total", "commit")}})
    (out / "train.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    curve = learning_curve(out / "progress.csv", out / "learning_curve.png")
    print(f"{PROG}: {model.num_timesteps} steps ({wall:.0f} s this run); policy in {out / 'policy.npz'}; "
          f"use it with: bapp-run planner=learned planner.policy={out / 'policy.npz'}"
          + (f"; learning curve in {out / 'learning_curve.png'}" if curve else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
