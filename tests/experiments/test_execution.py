"""The experiments API refuses bad input with a ValueError before it writes or deletes anything."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from posture_gym._version import __version__
from posture_gym.cli import main
from posture_gym.experiments import (
    ComparisonConfig,
    Execution,
    ReproduceConfig,
    SweepSpec,
    reproduce,
    score_robustness,
    validate_run,
)
from posture_gym.experiments.outputs import versions
from posture_gym.experiments.readings import reading_scores, readings_sweep

RUN = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: Execution(resume=True, force=True), "ask for one of them"),
        (lambda: Execution(workers=0), "workers must be an integer >= 1"),
        (lambda: Execution(resume="yes"), "resume must be True or False"),
        (lambda: Execution(out=None), "out must be a folder's path"),
        (lambda: ReproduceConfig(dpi=0), "dpi must be an integer >= 20"),
        (lambda: ReproduceConfig(animations="False"), "animations must be True or False"),
        (lambda: ReproduceConfig(robust=5), "needs a scenario set name"),
        (lambda: ReproduceConfig(pop_size=25), "multiple of 10"),
        (lambda: ReproduceConfig(push_force=10**400), "push_force must be a finite number"),
        (lambda: ReproduceConfig(robust="windy"), "unknown scenario set 'windy'"),
        (lambda: ReproduceConfig(algorithm="moead"), "MOEA/D handles no constraints"),
        (lambda: SweepSpec(algorithms=("moead",), readings=("feasible",)), "MOEA/D handles no constraints"),
        (lambda: ComparisonConfig(algorithms=("nsga2", "simplex")), "algorithm must be one of"),
        (lambda: SweepSpec(algorithms=("bogus",)), "'algorithms' has 'bogus'"),
        (lambda: SweepSpec(seeds=(-1,)), "'seeds' must be an integer >= 0"),
        (lambda: SweepSpec(pushes=({"force": (10.0, 30.0)},)), "'force' must be one number"),
    ],
)
def test_configs_refuse_bad_values(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_one_name_is_a_list_of_one_not_of_its_characters():
    assert ComparisonConfig(algorithms="nsga2", budgets=100, seeds=1).algorithms == ("nsga2",)
    assert SweepSpec(pushes=({"force": 20},)).pushes == SweepSpec().pushes


def test_a_grid_given_twice_runs_once_and_its_spec_says_so():
    spec = SweepSpec(seeds=(1, 1), algorithms=("nsga2", "mqea", "nsga2"), readings=("feasible",) * 2)
    assert (spec.seeds, spec.algorithms, spec.readings) == ((1,), ("nsga2", "mqea"), ("feasible",))
    assert spec.to_dict()["algorithms"] == ["nsga2", "mqea"]


def test_refusals_come_before_any_file_is_written(tmp_path):
    with pytest.raises(ValueError, match="dpi"):
        validate_run(RUN, tmp_path / "v", dpi=0)
    with pytest.raises(ValueError, match="dpi"):
        score_robustness(RUN, out=tmp_path / "r", dpi=5)
    with pytest.raises(ValueError, match="ReproduceConfig and an Execution"):
        reproduce({"seed": 1}, Execution(out=tmp_path / "p"))
    assert not any(tmp_path.iterdir())


def test_force_keeps_the_checkpoints_when_the_new_run_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.pkl").write_bytes(b"an earlier run")
    argv = ["reproduce", "--out", str(out), "--force", "--push-force", "1e300", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "push force must be at most" in err
    assert (out / "checkpoint.pkl").read_bytes() == b"an earlier run"
    assert main(["reproduce", "--out", str(out), "--resume", "--force", "--quiet"]) == 2
    assert "ask for one of them" in capsys.readouterr().err


def test_a_record_names_the_code_that_ran():
    assert versions()["posture-gym"] == __version__


def test_a_forced_fresh_start_removes_every_earlier_checkpoint(tmp_path):
    from posture_gym.experiments.reproduction import prepare

    out = tmp_path / "run"
    out.mkdir()
    for name in ("checkpoint.pkl", "checkpoint_feasible.pkl", "checkpoint_robust.pkl"):
        (out / name).write_bytes(b"an earlier run")
    config = ReproduceConfig(generations=0, pop_size=10, readings=False)
    with pytest.raises(ValueError, match="--force starts afresh"):
        prepare(config, Execution(out=out))
    experiments = prepare(config, Execution(out=out, force=True))  # no robust experiment this time
    assert sorted(p.name for p in experiments.stale) == sorted(p.name for p in out.glob("checkpoint*.pkl"))
    assert len(experiments.stale) == 3  # removed once the cluster is up (the next test)
    assert ReproduceConfig(algorithm="moead", feasible=False).algorithm == "moead"


@pytest.mark.parametrize("command", ["reproduce", "sweep", "compare-optimizers"])
def test_an_unreachable_cluster_under_force_deletes_nothing(command, tmp_path, capsys):
    out = tmp_path / command
    folder = {"reproduce": out, "sweep": out / "tasks", "compare-optimizers": out / "runs"}[command]
    folder.mkdir(parents=True)
    earlier = {
        "reproduce": ["checkpoint.pkl", "checkpoint_feasible.pkl"],
        "sweep": [],  # below: the file of the grid's one run
        "compare-optimizers": ["nsga2-seed0-pop10-evals20.pkl"],
    }[command]
    argv = {
        "reproduce": ["reproduce", "--generations", "0", "--pop-size", "10", "--no-readings"],
        "sweep": ["sweep", "--seeds", "1", "--budget", "20", "--pop-size", "10"],
        "compare-optimizers": ["compare-optimizers", "--algorithms", "nsga2", "--seeds", "1",
                               "--budgets", "20", "--pop-size", "10"],
    }[command]  # fmt: skip
    if command == "sweep":  # the file the grid's one run keeps
        from posture_gym.experiments.sweeps import SweepSpec, task_file

        task = next(iter(SweepSpec(seeds=(1,), budget=20, pop_size=10).tasks().values()))
        earlier = [task_file(task)]
    for name in earlier:
        (folder / name).write_bytes(b"an earlier run")
    code = main([*argv, "--out", str(out), "--force", "--quiet", "--scheduler", "tcp://127.0.0.1:1"])
    assert code == 2 and "cannot reach the Dask scheduler" in capsys.readouterr().err
    assert all((folder / name).read_bytes() == b"an earlier run" for name in earlier)


def test_reproduce_in_this_process_equals_its_run_on_a_local_cluster(tmp_path):
    """Without a cluster asked for, the experiments run here one after the other; with
    ``workers`` on a local Dask cluster side by side, chunked: the same record."""
    config = ReproduceConfig(
        pop_size=10, generations=1, readings=False, validate=False, animations=False, dpi=30
    )
    here = reproduce(config, Execution(out=tmp_path / "here", quiet=True))
    there = reproduce(config, Execution(out=tmp_path / "there", quiet=True, workers=1))
    assert not Execution().uses_cluster and Execution(workers=1).uses_cluster
    records = [json.loads(run.record.read_text()) for run in (here, there)]
    assert records[0]["experiments"]["feasible"]["selections"]
    assert records[0] == records[1]


def test_the_readings_beside_the_optimization_are_the_readings_sweep():
    """In this process the readings run as steps beside the optimization, on a cluster as
    one task: the same rows."""
    assert [score() for score in reading_scores(3, samples=4)] == readings_sweep(3, samples=4)
