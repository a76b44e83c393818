"""posture-gym validate and the feasible experiment of reproduce: the picks on a real foot."""

import json

import numpy as np
import pytest

from posture_gym.cli import main
from posture_gym.tuning.runs import RunRecord
from tests.conftest import SMALL


def test_on_the_papers_robot_feasible_picks_stand_in_the_twin_and_paper_faithful_ones_do_not(default_run):
    record = json.loads((default_run / "run.json").read_text())
    paper = [r["twin"]["outcome"] for r in record["validation"]["paper"]["rows"].values()]
    feasible = [r["twin"]["outcome"] for r in record["validation"]["feasible"]["rows"].values()]
    assert "stands" not in paper
    assert feasible == ["stands"] * 4
    table = (default_run / "table3_feasible.md").read_text()
    assert table.count("| stands |") == 4


@pytest.mark.slow  # a minute or more on these cores: the default run stays under its budget
def test_resuming_a_finished_run_changes_nothing(default_run, tmp_path):
    """A kill after an optimisation finished leaves a complete checkpoint; resuming must not
    run another generation (it did: a fresh termination criterion starts at 0 %)."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(default_run, copy)
    (copy / "run.json").unlink()
    argv = ["reproduce", "--out", str(copy), "--envelope-iterations", "1", *SMALL, "--resume"]
    assert main(argv) == 0
    a, b = (json.loads((d / "run.json").read_text()) for d in (copy, default_run))
    for key in ("evaluations", "experiments", "validation", "selections", "front"):
        assert a[key] == b[key], key


def test_reproduce_runs_the_feasible_experiment_and_validates_both(mid_link_run):
    for name in ("table3_feasible.md", "table4_feasible.md", "validation.md", "fig4_twin_snapshots.png",
                 "twin_cop_margin.png", "checkpoint_feasible.pkl"):  # fmt: skip
        assert (mid_link_run / name).stat().st_size > 0
    assert "MuJoCo twin" in (mid_link_run / "table3.md").read_text()
    record = json.loads((mid_link_run / "run.json").read_text())
    assert set(record["experiments"]) == {"paper", "feasible"}
    feasible = record["experiments"]["feasible"]
    assert feasible["settings"]["feasibility"] is not None and feasible["evaluations"] == 10
    assert feasible["settings"]["weight_upper"][-1] == pytest.approx(1e-2)
    for exp in ("paper", "feasible"):
        rows = record["validation"][exp]["rows"]
        assert set(rows) == set(record["experiments"][exp]["selections"])
        for row in rows.values():
            assert row["twin"]["outcome"] != "diverged"
            assert {"force_model", "force_mujoco", "impulse_model", "impulse_mujoco"} <= set(row["envelope"])


def test_validate_rebuilds_the_runs_robot_not_the_default(mid_link_run, tmp_path, capsys):
    run = RunRecord.load(mid_link_run / "run.json")
    assert np.allclose(run.problem("feasible").model.com_fractions, 0.5)
    argv = ["validate", str(mid_link_run / "run.json"), "--out", str(tmp_path)]
    assert main([*argv, "--envelope-iterations", "0", "--no-animations", "--dpi", "30"]) == 0
    assert "validated in" in capsys.readouterr().out
    result = json.loads((tmp_path / "validation.json").read_text())
    record = json.loads((mid_link_run / "run.json").read_text())
    for exp in ("paper", "feasible"):
        for name, sel in record["experiments"][exp]["selections"].items():
            model = result[exp]["rows"][name]["model"]
            # the objectives measured on the robot of the run (the default robot gives others)
            assert [model[k] for k in ("f1", "f2", "f3")] == pytest.approx(
                [sel[k] for k in ("f1", "f2", "f3")]
            )


@pytest.mark.slow  # a minute or more on these cores: the default run stays under its budget
def test_compare_controllers_in_the_twin(default_run, tmp_path, monkeypatch):
    """The paper-faithful picks fall in full physics on the paper's push, the feasible ones
    stand; ``both`` puts the twin's falls beside the model's columns."""
    import posture_gym.experiments.controller_comparison as experiment
    from posture_gym.push import PushSpec

    monkeypatch.setattr(experiment, "HELD_OUT_PUSHES", (PushSpec.impulse(4.0),))  # one held-out push: fast
    argv = ["compare-controllers", "--models", "--ilqr-run", str(default_run / "run.json"), "--dpi", "30"]
    assert main([*argv, "--out", str(tmp_path / "both"), "--simulator", "both"]) == 0
    rows = {r["controller"]: r for r in json.loads((tmp_path / "both" / "controllers.json").read_text())}
    assert rows["ILQR Case 1 (belief)"]["mujoco"]["paper_fell"]
    assert not rows["ILQR Case 1 (belief)"]["paper"]["fell"]  # the pinned model hides it
    assert not rows["ILQR feasible Case 1 (belief)"]["mujoco"]["paper_fell"]
    assert "MuJoCo: held-out falls" in (tmp_path / "both" / "controllers.md").read_text()
    assert main([*argv, "--out", str(tmp_path / "twin"), "--simulator", "mujoco"]) == 0
    twin = {r["controller"]: r for r in json.loads((tmp_path / "twin" / "controllers.json").read_text())}
    assert twin["ILQR Case 1 (belief)"]["paper"]["fell"] and not twin["ILQR Case 1 (belief)"]["mujoco"]
    assert "in the MuJoCo twin" in (tmp_path / "twin" / "controllers.md").read_text()


@pytest.mark.parametrize(
    ("weights", "message"),
    [
        ([1.0] * 3, "12 weights expected"),
        ([True] * 12, "must be a list of numbers"),
        (["1"] * 12, "must be a list of numbers"),
        ([1e300] * 12, "outside the experiment's bounds"),
        ([-1.0] * 12, "outside the experiment's bounds"),
    ],
)
def test_validate_names_the_controller_whose_weights_are_bad(default_run, tmp_path, capsys, weights, message):
    record = json.loads((default_run / "run.json").read_text())
    record["selections"]["Case 2 (belief)"]["weights"] = weights
    path = tmp_path / "run.json"
    path.write_text(json.dumps(record))
    assert main(["validate", str(path), "--out", str(tmp_path / "v"), "--envelope-iterations", "0"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Case 2 (belief)" in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        ("simulator", "webots", "setting 'simulator' must be one of"),
        ("horizon", 1_000_000, "horizon must be an integer >= 1 and <= 100000"),
        ("dt", 1e-9, "dt must be at least"),
        ("dt", 0.0015, "whole multiple of MuJoCo's time step"),
        ("feasibility", [1, 2], "setting 'feasibility' must be"),
    ],
)
def test_validate_refuses_settings_it_cannot_run_before_working(
    default_run, tmp_path, capsys, setting, value, message
):
    record = json.loads((default_run / "run.json").read_text())
    record["settings"][setting] = value
    path = tmp_path / "run.json"
    path.write_text(json.dumps(record))
    argv = ["validate", str(path), "--out", str(tmp_path / "v"), "--envelope-iterations", "0"]
    assert main([*argv, "--experiment", "paper"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_mpc_picks_are_validated_in_the_twin_in_both_push_readings():
    from posture_gym.control.mpc import DEFAULT_WEIGHTS
    from posture_gym.experiments.validate import validate_experiment
    from posture_gym.tuning.problem import FEASIBLE_WEIGHT_UPPER, PostureProblem

    problem = PostureProblem(
        controller="mpc",
        feasibility=True,
        weight_upper=FEASIBLE_WEIGHT_UPPER,
        box="qp",  # as MPCPolicy() has it
        horizon=80,
        record_history=False,
    )
    result = validate_experiment(problem, {"default": np.array(DEFAULT_WEIGHTS)})
    row = result["rows"]["default"]
    assert row["twin"]["outcome"] == "stands" and row["twin_controller_in_push"]["outcome"] == "stands"
    assert result["trial"].x.shape == (1, 81, 8)


def test_envelopes_in_the_helper_process_equal_those_computed_here(monkeypatch, threads):
    """Two experiments' envelopes, one in the helper and one taken back (or both here with
    the helper turned off): the same rows bit for bit."""
    import json

    from posture_gym.experiments.validate import validate_experiments
    from posture_gym.tuning.problem import PostureProblem

    w = np.array([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])  # in the paper's bounds
    picks = {
        "paper": (PostureProblem(horizon=60, record_history=False), {"a": w}),
        "feasible": (PostureProblem(horizon=60, feasibility=True, record_history=False), {"b": w * 0.5}),
    }

    def rows() -> str:
        results = validate_experiments(picks, envelope_iterations=2)
        return json.dumps({exp: r["rows"] for exp, r in results.items()}, sort_keys=True)

    import posture_gym.experiments.validate as validate
    from posture_gym.experiments.helper_process import cores, submit

    if cores() < 2:
        pytest.skip("one core: no helper process")
    tasks = []
    monkeypatch.setattr(validate, "submit", lambda *a: tasks.append(submit(*a)) or tasks[-1])
    beside = rows()
    assert any(t.ran_in_helper for t in tasks) and len(tasks) == 4  # one per experiment and kind
    monkeypatch.setenv("POSTURE_GYM_HELPER_PROCESS", "0")
    here = rows()
    assert beside == here
    assert json.loads(here)["feasible"]["b"]["envelope"]["force_model"] >= 0
