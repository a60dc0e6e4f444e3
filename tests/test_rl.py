"""``selfnav rl``: a PPO or DQN policy trains, saves, and drives through ``evaluate``."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from selfnav.cli import main
from selfnav.controllers.registry import load_controller
from selfnav.controllers.rl import RLController


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_rl_baseline_trains_and_is_a_controller(tmp_path, algo):
    out = tmp_path / algo
    assert main(["rl", "--algo", algo, "--steps", "600", "--out", str(out)]) == 0
    meta = json.loads((out / "rl.json").read_text())
    assert meta["algo"] == algo and meta["steps"] == 600
    assert isinstance(load_controller(str(out)), RLController)
    ev = tmp_path / "ev"
    args = ["evaluate", str(out), "--seeds", "1", "--decisions", "50", "--quiet", "--out", str(ev)]
    assert main([*args, "--workers", "1"]) == 0
    assert json.loads((ev / "metrics.json").read_text())["total_decisions"] == 50


def test_bad_algo_is_refused(tmp_path):
    from selfnav.envs.rl import train_rl

    with pytest.raises(ValueError, match="algo"):
        train_rl("a2c", 10, tmp_path)


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_training_writes_no_sb3_log_folder(tmp_path, monkeypatch, algo):
    # Also the fast counterpart of the slow end-to-end test above.
    import tempfile

    from selfnav.envs.rl import train_rl

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    meta = train_rl(algo, 120, tmp_path / algo)
    assert (
        meta["steps_per_second"] > 0
        and meta["cpu_seconds"] > 0
        and (tmp_path / algo / "policy.zip").is_file()
    )
    assert not list(scratch.glob("SB3-*"))  # SB3's default logger would make SB3-<date> here
