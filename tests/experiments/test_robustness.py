"""posture-gym robustness: a run's selected controllers on a scenario set (the docs' run)."""

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from posture_gym.cli import main
from posture_gym.experiments.robustness import trials_of
from posture_gym.tuning.runs import RunRecord
from posture_gym.tuning.scenarios import ScenarioSet

RUN = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"


def test_robustness_of_the_docs_run_matches_the_scenario_problem(tmp_path):
    rl = pytest.importorskip("posture_gym.rl.training")
    agent = rl.train("ppo", 256, tmp_path, seed=0, n_envs=4)
    out = tmp_path / "rob"
    argv = [
        "robustness",
        str(RUN),
        "--scenarios",
        "robust",
        "--loops",
        "closed",
        "--out",
        str(out),
        "--dpi",
        "30",
        "--models",
        str(agent),
    ]
    assert main(argv) == 0
    record = json.loads((out / "robustness.json").read_text())
    rows = record["rows"]
    assert {r["experiment"] for r in rows} == {"rl", "paper", "feasible"}  # not the one-iteration reading
    assert len(rows) == 9 and all(r["scenarios"] == 10 for r in rows)
    (ppo,) = [r for r in rows if r["experiment"] == "rl"]
    assert ppo["controller"] == "PPO" and len(ppo["fell_on"]) == 10 - ppo["stood"]
    # the same controllers through PostureProblem(scenarios=...) directly
    run = RunRecord.load(RUN)
    weights = run.weights("feasible")
    problem = run.problem("feasible", scenarios="robust")
    fell = problem.evaluate_batch(np.stack(list(weights.values())))["fell"]
    by_name = {r["controller"]: r for r in rows if r["experiment"] == "feasible"}
    for name, f in zip(weights, fell, strict=True):
        assert by_name[name]["stood"] == round((1 - f) * 10)
        assert len(by_name[name]["fell_on"]) == 10 - by_name[name]["stood"]
    assert "| feasible | Case 1 (belief) | model | closed |" in (out / "robustness.md").read_text()
    with Image.open(out / "robustness.png") as im:
        assert np.asarray(im.convert("L")).min() < 128


def test_noisy_scenarios_repeat_over_trials_and_others_do_not():
    noisy = ScenarioSet.parse([{"sensor_noise": 0.01, "seed": 4}, {}])
    expanded = trials_of(noisy, 3)
    assert len(expanded) == 4 and [s.seed for s in expanded.scenarios[:3]] == [4, 5, 6]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["robustness", "missing.json"], "no run record at missing.json"),
        (["robustness", str(RUN), "--scenarios", "windy"], "unknown scenario set 'windy'"),
        (
            ["robustness", str(RUN), "--scenarios", "robust", "--simulators", "mujoco"],
            "only the model simulates",
        ),
        (["robustness", str(RUN), "--trials", "0"], "--trials must be an integer >= 1"),
    ],
)
def test_bad_robustness_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    try:
        code = main([*argv, "--out", str(tmp_path / "o")])
    except SystemExit as exit_info:  # argparse's own refusals
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.count("\n") == 0


def test_both_push_readings_and_mpc_controllers_are_scored_side_by_side():
    from posture_gym.control.mpc import MPCPolicy
    from posture_gym.experiments.robustness import mpc_controllers, score_agents, score_run

    run = RunRecord.load(RUN)
    one = ScenarioSet.parse([{"push": {"force": 30.0, "duration": 0.5}}])
    rows = score_run(run, one, ["closed"], ["model"], ["unactuated", "actuated"])
    by = {(r["experiment"], r["controller"], r["push_mode"]): r for r in rows}
    limp, acting = (
        by[("feasible", "Case 1 (belief)", "unactuated")],
        by[("feasible", "Case 1 (belief)", "actuated")],
    )
    assert limp["f2"] != acting["f2"]  # two readings, two episodes
    controllers = mpc_controllers(run, ["default", "feasible"])
    assert isinstance(controllers[("mpc", "MPCPolicy()")], MPCPolicy)
    assert {exp for exp, _ in controllers} == {"mpc", "feasible (MPC)"} and len(controllers) == 5
    default = {("mpc", "MPCPolicy()"): controllers[("mpc", "MPCPolicy()")]}
    mpc_rows = score_agents(default, run, one, ["model"], ["actuated"])
    assert [(r["experiment"], r["push_mode"], r["stood"]) for r in mpc_rows] == [("mpc", "actuated", 1)]
    with pytest.raises(ValueError, match="no experiment 'robustest' to replan with"):
        mpc_controllers(run, ["robustest"])
