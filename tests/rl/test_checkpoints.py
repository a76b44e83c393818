"""``train-rl`` keeps what it trained: atomic checkpoints, a kill or an interrupt loses at
most a checkpoint period, ``--resume`` reaches the same total steps, and a second run
into the same folder is refused without ``--force``."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch
from stable_baselines3.common.callbacks import BaseCallback

from posture_gym import rl
from posture_gym.cli import main
from posture_gym.experiments.train_rl import record_path
from posture_gym.model import FourLinkModel

FAST = ["--dpi", "30"]


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny networks on a busy machine: one thread is several times faster than two."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def train_rl(out: Path, *flags: str) -> int:
    return main(["train-rl", "--out", str(out), *FAST, *flags])


def record(out: Path, algorithm: str = "ppo") -> dict:
    return json.loads((out / f"{algorithm}.checkpoint.json").read_text())


def monitor_rows(out: Path, algorithm: str = "ppo") -> list[str]:
    lines = (out / f"{algorithm}.monitor.csv").read_text().splitlines()
    assert lines[0].startswith("#") and lines[1] == "r,l,t"
    assert not any(line.startswith("#") or line == "r,l,t" for line in lines[2:])  # one header only
    return lines[2:]


def start(out: Path, *flags: str) -> subprocess.Popen:
    command = [sys.executable, "-m", "posture_gym.cli", "train-rl", "--out", str(out), *FAST, *flags]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_checkpoint(proc: subprocess.Popen, out: Path, below: int, timeout: float = 60.0) -> dict:
    """The training record once a checkpoint short of ``below`` steps exists (the run is
    still going)."""
    path = out / "ppo.checkpoint.json"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.is_file():
            saved = json.loads(path.read_text())  # written atomically: never a part of one
            if 0 < saved["num_timesteps"] < below:
                return saved
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.005)
    proc.kill()
    proc.communicate()
    raise AssertionError("no checkpoint in time")


STEPS, ROLLOUT = 2048, 256  # one robot, 256 steps a rollout: 8 rollouts
RUN = ["--steps", str(STEPS), "--n-envs", "1", "--checkpoint-every", str(ROLLOUT)]
RESUME = ["--resume", "--n-envs", "1", "--checkpoint-every", str(ROLLOUT)]


def test_a_sigkilled_run_resumes_to_the_same_total_steps(tmp_path, capsys):
    out = tmp_path / "run"
    proc = start(out, *RUN)
    saved = wait_for_checkpoint(proc, out, below=STEPS)
    proc.kill()  # SIGKILL: no handler runs
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "ppo.zip").exists()
    saved = record(out)  # the latest, had another been written since
    checkpoint = out / saved["agent"]
    assert rl.load_agent(checkpoint).num_timesteps == saved["num_timesteps"]
    assert saved["num_timesteps"] % ROLLOUT == 0
    before = monitor_rows(out)
    assert len(before) >= saved["monitor_rows"]

    assert train_rl(out, *RUN) == 2  # no silent restart over it
    assert "--resume" in capsys.readouterr().err
    assert train_rl(out, *RESUME) == 0
    printed = capsys.readouterr().out
    assert f"at {saved['num_timesteps']} of {STEPS} steps" in printed
    assert f"trained PPO, {STEPS} steps:" in printed
    agent = rl.load_agent(out / "ppo.zip")
    assert agent.num_timesteps == STEPS
    assert record(out)["num_timesteps"] == STEPS and not checkpoint.exists()  # the old one is replaced
    after = monitor_rows(out)
    assert after[: saved["monitor_rows"]] == before[: saved["monitor_rows"]]  # the curve continues
    assert len(after) > saved["monitor_rows"]
    lengths = np.array([int(row.split(",")[1]) for row in after])
    assert STEPS - 2 * 500 < lengths.sum() <= STEPS  # the whole run, but unfinished episodes
    seconds = [float(row.split(",")[2]) for row in after]
    assert seconds == sorted(seconds)  # the time column goes on from the killed run's


def test_sigterm_saves_the_agent_at_its_last_whole_rollout_and_resume_finishes(tmp_path, capsys):
    out = tmp_path / "run"
    proc = start(out, *RUN)
    wait_for_checkpoint(proc, out, below=STEPS)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before SIGTERM arrived")
    assert proc.returncode == 128 + signal.SIGTERM, err
    saved = record(out)
    assert saved["num_timesteps"] % ROLLOUT == 0
    assert f"interrupted at {saved['num_timesteps']} steps" in err and saved["agent"] in err
    assert "--resume" in err and "Traceback" not in err
    assert train_rl(out, *RESUME) == 0
    assert rl.load_agent(out / "ppo.zip").num_timesteps == STEPS


class InterruptAt(BaseCallback):
    """Ctrl-C in the middle of a rollout once the agent has run ``steps``."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.steps:
            raise KeyboardInterrupt
        return True


def test_an_interrupted_ppo_is_kept_at_its_last_whole_rollout_and_resumes_to_the_total(tmp_path):
    env = rl.make_training_env(2, seed=0, monitor_file=tmp_path / "ppo.monitor.csv")
    model = rl.new_agent("ppo", 16, env, seed=0)  # 8 steps on each of 2 robots: 16 a rollout
    assert rl.steps_per_update(model) == 16
    saved = []

    def save(agent, episodes):
        agent.save(tmp_path / "kept.zip")
        saved.append((agent.num_timesteps, episodes))

    with pytest.raises(rl.TrainingInterrupted) as stopped:
        rl.learn_to(model, 256, save, every=32, callback=InterruptAt(100))
    assert isinstance(stopped.value, KeyboardInterrupt) and stopped.value.signum == signal.SIGINT
    assert [s for s, _ in saved] == [32, 64, 96, 96]  # periodic, then the interrupt's
    assert stopped.value.steps == 96  # the partly collected rollout is run again
    env.close()
    env = rl.make_training_env(2, seed=0, monitor_file=tmp_path / "ppo.monitor.csv", append=True)
    resumed = rl.resume_agent(tmp_path / "kept.zip", env, seed=0)
    assert resumed.num_timesteps == 96
    rl.learn_to(resumed, 256)
    assert resumed.num_timesteps == 256
    env.close()


def test_an_interrupted_sac_resumes_with_its_replay_buffer(tmp_path):
    env = rl.make_training_env(2, seed=0)
    model = rl.new_agent("sac", 40, env, seed=0)

    def save(agent, episodes):
        agent.save(tmp_path / "sac.zip")
        agent.save_replay_buffer(tmp_path / "sac.pkl")

    with pytest.raises(rl.TrainingInterrupted):
        rl.learn_to(model, 40, save, callback=InterruptAt(24))
    env.close()
    env = rl.make_training_env(2, seed=0)
    resumed = rl.resume_agent(tmp_path / "sac.zip", env, seed=0, replay_buffer=tmp_path / "sac.pkl")
    done = resumed.num_timesteps
    assert done == 22 and resumed.replay_buffer.size() == 11  # 2 robots a step; step 24 runs again
    rl.learn_to(resumed, 40)
    assert resumed.num_timesteps == 40 and resumed.replay_buffer.size() == 20
    env.close()


def test_sac_training_checkpoints_its_replay_buffer_and_resumes_from_it(tmp_path, capsys):
    out = tmp_path / "sac"
    assert train_rl(out, "--algorithm", "sac", "--steps", "8", "--n-envs", "2") == 0
    saved = record(out, "sac")
    assert saved["num_timesteps"] == 8 and (out / saved["replay_buffer"]).is_file()
    assert train_rl(out, "--algorithm", "sac", "--steps", "12", "--n-envs", "2", "--resume") == 0
    assert "trained SAC, 12 steps:" in capsys.readouterr().out
    agent = rl.load_agent(out / "sac.zip")
    assert agent.num_timesteps == 12
    assert sorted(p.name for p in out.glob("sac.checkpoint-*")) == [
        "sac.checkpoint-12.replay.pkl",
        "sac.checkpoint-12.zip",
    ]


def test_a_second_run_into_the_same_folder_is_refused_without_force(tmp_path, capsys):
    out = tmp_path / "run"
    assert train_rl(out, "--steps", "16", "--n-envs", "2") == 0
    first = (out / "ppo.zip").read_bytes()
    capsys.readouterr()
    assert train_rl(out, "--steps", "16", "--n-envs", "2", "--seed", "1") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(out / "ppo.zip") in err
    assert "--resume continues it, --force starts afresh" in err
    assert (out / "ppo.zip").read_bytes() == first
    assert train_rl(out, "--steps", "32", "--n-envs", "2", "--seed", "1", "--force") == 0
    assert (out / "ppo.zip").read_bytes() != first
    assert rl.load_agent(out / "ppo.zip").num_timesteps == 32 and record(out)["seed"] == 1
    assert [p.name for p in out.glob("ppo.checkpoint-*")] == ["ppo.checkpoint-32.zip"]
    assert train_rl(out, "--steps", "16", "--resume", "--force") == 2
    assert "ask for one of them" in capsys.readouterr().err


def test_resume_refuses_nothing_to_resume_and_other_settings(tmp_path, capsys):
    out = tmp_path / "run"
    assert train_rl(out, "--resume") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing to resume" in err and not out.exists()
    assert train_rl(out, "--steps", "32", "--n-envs", "2", "--seed", "3") == 0
    capsys.readouterr()
    for flags, named in (
        (["--seed", "4", "--n-envs", "2"], "seed 3, not 4: pass --seed 3"),
        (["--seed", "3", "--n-envs", "16"], "n_envs 2, not 16: pass --n-envs 2"),
        (["--seed", "3", "--n-envs", "2", "--scenarios", "robust"], "pass no --scenarios"),
        (["--seed", "3", "--n-envs", "2", "--push-mode", "actuated"], "pass --push-mode unactuated"),
        (["--seed", "3", "--n-envs", "2", "--steps", "16"], "32 steps already, more than --steps 16"),
        (["--seed", "3", "--n-envs", "2", "--algorithm", "sac"], "there is a ppo one: --algorithm ppo"),
    ):
        assert train_rl(out, "--resume", *flags) == 2, flags
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and named in err, err
    assert train_rl(out, "--resume", "--seed", "3", "--n-envs", "2") == 0  # done already: rewrites it
    assert rl.load_agent(out / "ppo.zip").num_timesteps == 32
    assert train_rl(out, "--resume", "--seed", "3") == 0  # the robots, like the steps, the checkpoint's
    assert "on 2 robots" in capsys.readouterr().out


def test_the_steps_that_ran_are_reported_and_why_sb3_rounded_up(tmp_path, capsys):
    assert train_rl(tmp_path / "a", "--steps", "1", "--n-envs", "2") == 0
    printed = capsys.readouterr().out
    assert (
        "trained PPO, 16 steps (1 asked: PPO runs whole rollouts of 16 steps, 8 on each of 2 robots)"
        in printed
    )
    assert rl.load_agent(tmp_path / "a" / "ppo.zip").num_timesteps == 16
    assert train_rl(tmp_path / "b", "--algorithm", "sac", "--steps", "5", "--n-envs", "2") == 0
    assert "trained SAC, 6 steps (5 asked: SAC steps all 2 robots at once)" in capsys.readouterr().out
    # a budget that is not a whole rollout is one rollout rounded up, not two (188 x 16, not 2 x 187 x 16)
    assert train_rl(tmp_path / "c", "--steps", "3000") == 0
    assert "trained PPO, 3008 steps (3000 asked" in capsys.readouterr().out


def test_the_robots_trained_on_are_said_when_a_scenario_set_rounds_them_up(tmp_path, capsys):
    assert train_rl(tmp_path, "--steps", "1", "--n-envs", "3", "--scenarios", "robust") == 0
    printed = capsys.readouterr().out
    assert (
        "training PPO on 10 robots (3 asked: a whole number for each of the 10 scenarios of 'robust')"
        in printed
    )
    assert rl.load_agent(tmp_path / "ppo.zip").n_envs == 10


def test_the_steps_help_reads_as_words_not_a_dict(capsys):
    with pytest.raises(SystemExit):
        main(["train-rl", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "default: 1000000 for ppo, 400000 for sac" in text and "{'ppo'" not in text
    assert "--checkpoint-every STEPS" in text and "--resume" in text and "--force" in text


def test_an_agent_trains_in_the_actuated_reading_and_its_record_says_so(tmp_path, capsys):
    out = tmp_path / "acting"
    assert train_rl(out, "--steps", "32", "--n-envs", "2", "--push-mode", "actuated") == 0
    assert json.loads(record_path(out, "ppo").read_text())["push_mode"] == "actuated"
    assert "on 2 robots, acting during the push" in capsys.readouterr().out
    env = rl.make_training_env(2, 0, push_mode="actuated")
    obs = env.reset()
    np.testing.assert_array_equal(obs, np.tile(FourLinkModel().upright_state, (2, 1)))  # before the push
    env.close()


def test_the_steps_that_will_run_are_said_up_front_and_an_absurd_overshoot_is_refused(tmp_path, capsys):
    assert [
        rl.planned_steps("ppo", 1, 2),
        rl.planned_steps("sac", 5, 2),
        rl.planned_steps("ppo", 3000, 16),
    ] == [
        16,
        6,
        3008,
    ]  # what test_the_steps_that_ran_are_reported... sees SB3 run
    out = tmp_path / "many"
    assert train_rl(out, "--steps", "64", "--n-envs", "100000") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "100000 robots run at least 800000 steps for --steps 64" in err
    assert not (out / "ppo.zip").exists()
    assert train_rl(out, "--steps", str(10**11)) == 2
    assert "steps must be an integer >= 1 and <= 1e+10" in capsys.readouterr().err
