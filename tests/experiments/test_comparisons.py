"""compare-optimizers, train-rl and compare-controllers from the command line (reduced sizes)."""

import json

import numpy as np
import pytest
from PIL import Image

from posture_gym.cli import main
from tests.conftest import SMALL


@pytest.mark.slow  # a minute or more on these cores: the default run stays under its budget
def test_compare_optimizers_writes_table_curves_and_fronts(tmp_path, capsys):
    argv = [
        "compare-optimizers",
        "--out",
        str(tmp_path),
        "--algorithms",
        "mqea",
        "mqea-isolation",
        "random",
        "--budgets",
        "20",
        "40",
        "--seeds",
        "2",
        "--pop-size",
        "10",
        "--workers",
        "2",
        "--quiet",
    ]
    assert main(argv) == 0
    table = (tmp_path / "optimizers.md").read_text()
    assert "| 20 | mqea |" in table and "| 40 | random |" in table and "| 40 | mqea-isolation |" in table
    record = json.loads((tmp_path / "optimizers.json").read_text())
    assert set(record["table"]) == {"20", "40"}
    hv = record["table"]["40"]["mqea"]["hv"]
    assert len(hv) == 2 and all(0 <= v <= 1.1**3 for v in hv)
    for name in ("hv_curves.png", "fronts.png"):
        with Image.open(tmp_path / name) as im:
            assert im.size[0] > 300 and np.asarray(im.convert("L")).min() < 128
    # an interrupted comparison resumes from the runs it kept, and gets the same table
    kept = sorted((tmp_path / "runs").glob("*.pkl"))
    assert len(kept) == 6
    kept[0].unlink()
    assert main([*argv, "--resume"]) == 0
    assert (tmp_path / "optimizers.md").read_text() == table
    # a fresh start does not overwrite them; a truncated one is refused by name, left in place
    capsys.readouterr()
    assert main(argv) == 2
    assert "--force starts afresh" in capsys.readouterr().err
    kept[1].write_bytes(kept[1].read_bytes()[:100])
    assert main([*argv, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and kept[1].name in err and "does not load" in err
    assert len(kept[1].read_bytes()) == 100
    # the way out keeps the five good runs (not --force, which would recompute all six)
    assert err.endswith("delete it and run again with --resume; the other 5 finished runs are kept")
    good = {p: p.stat().st_mtime_ns for p in kept if p != kept[1]}
    kept[1].unlink()
    assert main([*argv, "--resume"]) == 0
    assert {p: p.stat().st_mtime_ns for p in good} == good and kept[1].is_file()
    assert (tmp_path / "optimizers.md").read_text() == table


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["compare-optimizers", "--algorithms", "cmaes"], "invalid choice"),
        (["compare-optimizers", "--budgets", "30", "--pop-size", "50"], "smaller than one population"),
        (
            ["compare-optimizers", "--budgets", "25", "--pop-size", "10"],
            "a budget of 25 evaluations is not a whole number of generations of 10: use 20 or 30",
        ),
        (["compare-controllers", "--models", "nowhere/ppo.zip"], "no model file"),
        (["compare-controllers", "--models", "--ilqr-run", "nowhere/run.json"], "no reproduction record"),
        (["train-rl", "--algorithm", "a2c"], "invalid choice"),
        (["train-rl", "--steps", "0"], "--steps must be an integer >= 1"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    try:
        code = main([*argv[:1], "--out", str(tmp_path), *argv[1:]])
    except SystemExit as exit_info:
        code = exit_info.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err


@pytest.mark.slow  # a PPO training and every controller in the twin: one to two minutes
def test_train_rl_then_compare_controllers(tmp_path):
    pytest.importorskip("stable_baselines3")
    rl_dir, cmp_dir, run_dir = tmp_path / "rl", tmp_path / "cmp", tmp_path / "run"
    train = ["train-rl", "--algorithm", "ppo", "--steps", "2048", "--n-envs", "8", "--out", str(rl_dir)]
    assert main(train) == 0
    assert (rl_dir / "ppo_learning_curve.png").is_file()
    # the twin's replays: test_validate.py
    assert main(["reproduce", "--out", str(run_dir), *SMALL, "--no-validate"]) == 0
    assert (
        main(
            [
                "compare-controllers",
                "--models",
                str(rl_dir / "ppo.zip"),
                "--ilqr-run",
                str(run_dir / "run.json"),
                "--out",
                str(cmp_dir),
                "--dpi",
                "30",
                "--simulator",
                "model",  # the twin's columns: test_validate.py
            ]
        )
        == 0
    )
    rows = json.loads((cmp_dir / "controllers.json").read_text())
    assert [r["controller"] for r in rows][:2] == ["PPO", "ILQR Case 1 (belief)"]
    assert all(r["held_out_n"] == 10 for r in rows)
    assert "ILQR feasible Case 1 (belief)" in {r["controller"] for r in rows}
    assert "topple the robot during the push itself" in (cmp_dir / "controllers.md").read_text()


def test_compare_controllers_rebuilds_the_robot_of_the_run_record(tmp_path):
    """A run made with mid-link masses is compared on that robot, not on the default one."""
    from posture_gym.experiments.controller_comparison import ilqr_controllers
    from posture_gym.push import PAPER_PUSH
    from posture_gym.tuning import PostureProblem, score

    run_dir, cmp_dir = tmp_path / "run", tmp_path / "cmp"
    common = ["--generations", "0", "--pop-size", "10", "--no-readings", "--no-animations", "--dpi", "30"]
    common += ["--no-feasible", "--no-validate"]
    assert main(["reproduce", "--out", str(run_dir), "--com-fraction", "0.5", *common, "--quiet"]) == 0
    run = ilqr_controllers(run_dir / "run.json")
    controllers, robot = run.controllers, run.robot
    np.testing.assert_array_equal(robot.com_fractions, 0.5)
    assert run.dt == 0.01 and all(c.ilqr.dynamics.model is robot for c in controllers.values())
    assert (
        main(
            [
                "compare-controllers",
                "--models",
                "--ilqr-run",
                str(run_dir / "run.json"),
                "--out",
                str(cmp_dir),
                "--simulator",
                "model",
            ]
        )
        == 0
    )
    rows = {r["controller"]: r for r in json.loads((cmp_dir / "controllers.json").read_text())}
    name, controller = next(iter(controllers.items()))
    on_record_robot = score(controller, [PAPER_PUSH], model=robot)[0].row(0)
    assert rows[name]["paper"] == pytest.approx(on_record_robot)
    # the mid-link robot falls during the paper's push; the default robot does not
    assert PostureProblem(model=robot, record_history=False).fell_during_push
    assert rows[name]["paper"]["fell"]


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ("{", "not a posture-gym run record"),
        ('{"settings": {}}', "not a posture-gym run record"),
        ('{"settings": {"model": "FourLinkModel(...)"}, "selections": {"a": {}}}', "older posture-gym"),
        ('{"settings": {"model": {"masses": [1.0]}}, "selections": {"a": {}}}', "cannot rebuild the robot"),
        ('{"settings": {"model": {"masses": [1.0]}}, "selections": {}}', "no selected controllers"),
        ('{"settings": [1, 2], "selections": {}}', "experiment 'paper': 'settings' must be a dict"),
        (
            '{"settings": {"model": {"masses": {"a": 1}, "lengths": [1]}}, "selections": {"a": {}}}',
            "cannot rebuild",
        ),
        (
            '{"settings": {"model": {"masses": [1.0], "lengths": [1.0]}}, '
            '"selections": {"a": {"weights": [1]}}}',
            "settings lack push, horizon, dt",
        ),
    ],
)
def test_compare_controllers_refuses_bad_run_records(tmp_path, capsys, record, message):
    path = tmp_path / "run.json"
    path.write_text(record)
    assert main(["compare-controllers", "--models", "--ilqr-run", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
