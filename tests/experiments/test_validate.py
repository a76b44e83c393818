"""posture-gym validate and the feasible experiment of reproduce: the picks on a real foot."""

import json

import numpy as np
import pytest

from posture_gym.cli import main
from posture_gym.control.feasibility import FeasibilityPenalty
from posture_gym.tuning import load_policy
from posture_gym.tuning.envelope import capture_impulse, push_envelope, survives
from posture_gym.tuning.problem import PostureProblem
from posture_gym.tuning.runs import RunRecord

SMALL = [
    "--generations",
    "0",
    "--pop-size",
    "10",
    "--no-readings",
    "--no-animations",
    "--dpi",
    "30",
    "--quiet",
]


@pytest.fixture(scope="module")
def mid_link_run(tmp_path_factory):
    """A reduced reproduction on another robot (mid-link masses), feasible experiment and
    validation included."""
    out = tmp_path_factory.mktemp("midlink")
    argv = ["reproduce", "--out", str(out), "--com-fraction", "0.5", "--envelope-iterations", "1", *SMALL]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """A reduced reproduction on the paper's robot, feasible experiment and validation included."""
    out = tmp_path_factory.mktemp("default")
    assert main(["reproduce", "--out", str(out), "--envelope-iterations", "1", *SMALL]) == 0
    return out


def test_on_the_papers_robot_feasible_picks_stand_in_the_twin_and_paper_faithful_ones_do_not(default_run):
    record = json.loads((default_run / "run.json").read_text())
    paper = [r["twin"]["outcome"] for r in record["validation"]["paper"]["rows"].values()]
    feasible = [r["twin"]["outcome"] for r in record["validation"]["feasible"]["rows"].values()]
    assert "stands" not in paper
    assert feasible == ["stands"] * 4
    table = (default_run / "table3_feasible.md").read_text()
    assert table.count("| stands |") == 4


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


def test_a_policy_rebuilt_from_a_run_has_its_robot_cost_terms_and_solver(mid_link_run):
    policy = load_policy(mid_link_run / "run.json", "Case 1 (belief)", experiment="feasible")
    assert np.allclose(policy.model.com_fractions, 0.5) and policy.dt == 0.01
    assert policy.max_iter == 20 and policy.tol == pytest.approx(1e-6)
    assert any(isinstance(t, FeasibilityPenalty) for t in policy.ilqr.cost_terms)
    paper = load_policy(mid_link_run / "run.json", "Case 1 (belief)")
    assert paper.max_iter == 3 and not paper.ilqr.cost_terms
    with pytest.raises(ValueError, match="no experiment 'robust'"):
        load_policy(mid_link_run / "run.json", "Case 1 (belief)", experiment="robust")
    with pytest.raises(ValueError, match="no controller"):
        load_policy(mid_link_run / "run.json", "Case 9")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no run record"),
        ("{not json", "not JSON"),
        ('{"settings": {}}', "needs 'settings' and 'selections'"),
        ('{"settings": {"push": {}}, "selections": {"a": {"weights": [1]}}}', "do not record the robot"),
        ('{"settings": {"model": {"class": "Humanoid3D"}}, "selections": {"a": {"weights": [1]}}}',
         "cannot rebuild the robot"),
        ('{"settings": {"push": {}}, "selections": {"a": {}}, "experiments": []}', "'experiments' must map"),
    ],
)  # fmt: skip
def test_validate_refuses_a_bad_record_in_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "run.json"
    if content is not None:
        path.write_text(content)
    assert main(["validate", str(path), "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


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


def test_the_envelope_is_the_largest_push_survived():
    problem = PostureProblem(record_history=False)
    W = np.array([[2000] * 4 + [2] * 4 + [2e-6] * 4, [500] * 4 + [5] * 4 + [1e-5] * 4])
    env = push_envelope(problem, W, "force", "model", high=160.0, iterations=3)
    step = 160.0 / 2**3
    assert np.all(env % step == 0) and np.all(env < 160)
    assert survives(problem, W, "force", env, "model").all()
    assert not survives(problem, W, "force", env + step, "model").any()
    assert capture_impulse(problem) == pytest.approx(
        problem.model.total_mass * 0.2 * np.sqrt(9.81 / problem.model.com(problem.model.upright_q)[1])
    )
    with pytest.raises(ValueError, match="kind"):
        push_envelope(problem, W, "kick")
