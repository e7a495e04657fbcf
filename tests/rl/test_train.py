"""make test-rl: bapp-train trains for a few seconds, resumes, exports a numpy policy that
planner=learned reads, and bapp-run plans a trial with it (needs bapp[rl])."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.rl

pytest.importorskip("sb3_contrib")


def test_train_resume_export_load_and_run(tmp_path, capsys):
    from bapp.cli import main as bapp_run
    from bapp.env.policy import load_policy
    from bapp.env.train import main as bapp_train

    out = tmp_path / "train"
    common = ["rounds=5", "train.envs=2", "train.n_steps=64", "train.batch_size=64", "train.progress=false",
              f"train.out={out}", "train.checkpoint_every=64", "train.lethality=[0.7,0.9]"]
    assert bapp_train(common + ["train.steps=128"]) == 0
    first = json.loads((out / "train.json").read_text())
    assert first["steps"] >= 128 and first["resumed_from"] is None and first["train_seed"] != first["verdict_seed"]
    assert (out / "progress.csv").is_file() and (out / "checkpoint.zip").is_file()
    assert bapp_train(common + ["train.steps=256"]) == 0  # goes on from the checkpoint
    second = json.loads((out / "train.json").read_text())
    assert second["resumed_from"] == first["steps"] and second["steps"] >= 256
    pol = load_policy(out / "policy.npz", 8)
    assert pol.meta["training"]["steps"] == second["steps"]

    # the export is the trained network: its logits are the torch policy's
    from sb3_contrib import MaskablePPO
    import torch

    model = MaskablePPO.load(out / "checkpoint.zip", device="cpu")
    x = np.random.default_rng(0).random((5, pol.layers[0][0].shape[0])).astype(np.float32)
    with torch.no_grad():
        lat = model.policy.mlp_extractor.forward_actor(torch.as_tensor(x))
        want = model.policy.action_net(lat).numpy()
    np.testing.assert_allclose(pol.logits(x), want, rtol=1e-4, atol=1e-5)

    capsys.readouterr()
    code = bapp_run(["planner=learned", f"planner.policy={out / 'policy.npz'}", "trials=2", "rounds=4",
                     f"results_dir={tmp_path / 'res'}", "workers=1"])
    assert code == 0, capsys.readouterr().err
    from bapp import results

    df = results.load(tmp_path / "res", planner="learned")
    assert len(df) == 8 and set(df["trial"]) == {0, 1}


def test_training_on_the_verdicts_seed_is_refused(tmp_path, capsys):
    from bapp.env.train import main as bapp_train

    assert bapp_train(["seed=5", "train.seed=5", f"train.out={tmp_path}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bapp-train: error: train.seed=5") and len(err.splitlines()) == 1


def test_the_docs_training_example_runs(tmp_path, monkeypatch):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "env.md").read_text()
    start = text.index("### A training loop in twenty lines")
    (code,) = [b.partition("\n")[2] for b in text[start:].split("```")[1:2]]
    assert len(code.strip().splitlines()) <= 20
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace("20_000", "256"), "docs/env.md", "exec"), {})
    from bapp.env.policy import load_policy

    assert load_policy(tmp_path / "my_policy.npz", 8).n_actions == 8
