"""posture-gym reproduce on a reduced run: outputs, pictures, determinism, resume, bad input."""

import hashlib
import json
import pickle

import numpy as np
import pytest
from PIL import Image

from posture_gym.cli import main
from posture_gym.experiments.analysis import imbalance
from posture_gym.experiments.paper import CASES

REDUCED = ["--generations", "2", "--pop-size", "20", "--no-readings", "--dpi", "30", "--quiet"]
REDUCED += ["--no-feasible", "--no-validate"]  # those have their own tests (test_validate.py)
FIGURES = {"fig2_front.png": (390, 108), "fig3_snapshots.png": (360, 228), "trajectories.png": (378, 264)}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(out), *REDUCED]) == 0
    return out


def test_writes_every_output(run):
    for name in ("table3.md", "table4.md", "run.json", *FIGURES):
        assert (run / name).stat().st_size > 0
    gifs = sorted(run.glob("anim_*.gif"))
    assert len(gifs) == 4
    with Image.open(gifs[0]) as gif:
        assert gif.n_frames > 10


@pytest.mark.parametrize(("name", "size"), FIGURES.items())
def test_figures_are_non_empty_images_of_the_expected_size(run, name, size):
    with Image.open(run / name) as im:
        img = np.asarray(im.convert("RGB"))
    assert (img.shape[1], img.shape[0]) == size
    dark = (img < 128).all(axis=-1).mean()
    assert 0.005 < dark < 0.6  # something was drawn, and not a black box


def test_tables_set_ours_beside_the_papers(run):
    table3 = (run / "table3.md").read_text()
    for label, _, _ in CASES:
        assert label in table3
    assert "3.32" in table3 and "398.03" in table3  # the paper's numbers
    assert "2335.58" in (run / "table4.md").read_text()


def test_run_record_holds_settings_points_front_and_selections(run):
    record = json.loads((run / "run.json").read_text())
    assert record["seed"] == 1 and record["evaluations"] == 60
    assert record["settings"]["max_iter"] == 3
    assert len(record["evaluated"]["F"]) == 60 and len(record["evaluated"]["X"][0]) == 12
    front = np.array(record["front"]["F"])
    assert front.shape[1] == 3 and len(record["selections"]) == 4
    assert {"numpy", "pymoo", "gymnasium"} <= set(record["versions"])
    for sel in record["selections"].values():
        assert len(sel["weights"]) == 12 and {"f1", "f2", "f3", "fell", "zmp_excursion"} <= set(sel)


def test_psssa_picks_show_the_papers_qualitative_pattern(run):
    """Plausibility is the extreme in the most-preferred objective; belief is more balanced."""
    record = json.loads((run / "run.json").read_text())
    front = np.array(record["front"]["F"])
    standing = ~np.array(record["front"]["fell"], dtype=bool)
    pool = front[standing]
    sel = record["selections"]
    pick = {label: np.array([sel[label][k] for k in ("f1", "f2", "f3")]) for label in sel}
    for case, most in (("Case 1", 0), ("Case 2", 2)):
        plaus, belief = pick[f"{case} (plausibility)"], pick[f"{case} (belief)"]
        assert plaus[most] <= belief[most] + 1e-12
        row = lambda f: int(np.argmin(np.abs(pool - f).sum(1)))  # noqa: E731
        assert imbalance(pool, row(belief)) <= imbalance(pool, row(plaus)) + 1e-12
    print("rank correlations:", record["rank_correlations"])
    assert set(record["rank_correlations"]) == {"f1-f2", "f1-f3", "f2-f3"}


def test_same_seed_same_output(run, tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), *REDUCED, "--no-animations"]) == 0
    for name in ("run.json", "table3.md", "table4.md", *FIGURES):
        assert (tmp_path / name).read_bytes() == (run / name).read_bytes(), name


def test_resume_from_a_checkpoint_gives_the_uninterrupted_result(run, tmp_path):
    # stop after the first generation: a checkpoint with generations=0 ...
    assert (
        main(["reproduce", "--out", str(tmp_path), *REDUCED[2:], "--generations", "0", "--no-animations"])
        == 0
    )
    saved = pickle.loads((tmp_path / "checkpoint.pkl").read_bytes())
    assert saved["state"].evaluator.n_eval == 20
    # ... then extend it to the full budget
    assert main(["reproduce", "--out", str(tmp_path), *REDUCED, "--no-animations", "--resume"]) == 0
    a = json.loads((tmp_path / "run.json").read_text())
    b = json.loads((run / "run.json").read_text())
    assert a["front"] == b["front"] and a["selections"] == b["selections"]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "does not load"),
        (b"garbage", "does not load"),
        (pickle.dumps({"signature": {}, "algorithm": None}), "not a checkpoint of this posture-gym version"),
        (
            pickle.dumps({"format": 1, "signature": None, "state": 3}),
            "not a checkpoint of this posture-gym version",
        ),
        (
            pickle.dumps({"format": 1, "version": "0.0.1", "signature": {}, "state": 3}),
            "was made by posture-gym 0.0.1",
        ),
    ],
)
def test_a_bad_checkpoint_is_refused_in_one_line_and_left_in_place(tmp_path, capsys, content, message):
    (tmp_path / "checkpoint.pkl").write_bytes(content)
    assert main(["reproduce", "--out", str(tmp_path), *REDUCED[2:], "--resume", "--no-animations"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "checkpoint.pkl" in err and err.count("\n") == 0
    assert (tmp_path / "checkpoint.pkl").read_bytes() == content


def test_resume_with_fewer_generations_than_the_checkpoint_holds_is_refused(run, tmp_path, capsys):
    import shutil

    shutil.copy(run / "checkpoint.pkl", tmp_path / "checkpoint.pkl")
    argv = ["reproduce", "--out", str(tmp_path), *REDUCED, "--no-animations", "--resume"]
    assert main([*argv, "--generations", "1"]) == 2
    err = capsys.readouterr().err
    assert "holds 60 evaluations, more than the 40 asked for" in err and err.count("\n") == 1


def test_resume_without_a_checkpoint_is_refused_before_anything_starts(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["reproduce", "--out", str(out), "--resume"]) == 2  # readings on: must not start them
    assert "no checkpoint" in capsys.readouterr().err
    assert not out.exists()


def test_abbreviated_flags_are_not_accepted(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", "--out", str(tmp_path), "--algo", "nsga2"])
    assert exit_info.value.code == 2 and "unrecognized arguments: --algo" in capsys.readouterr().err


def test_a_checkpoint_of_other_settings_is_refused_naming_them(tmp_path, capsys):
    args = ["reproduce", "--out", str(tmp_path), *REDUCED[2:], "--generations", "0", "--no-animations"]
    assert main(args) == 0
    assert main([*args, "--resume", "--seed", "7"]) == 2
    assert "other settings (seed)" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algorithm", "pso"], "invalid choice"),
        (["--generations", "-1"], "--generations must be an integer >= 0"),
        (["--pop-size", "25"], "multiple of 10"),
        (["--seed", "x"], "--seed must be an integer"),
        (["--push-force", "nan"], "--push-force must be finite"),
        (["--scheduler", "8786"], "scheduler (--scheduler) must look like tcp://HOST:PORT"),
        (["--generations", "99999999999"], "generations must be an integer >= 0 and <= 100000"),
    ],
)
def test_bad_command_lines_exit_2_with_one_line(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        code = main(["reproduce", "--out", str(tmp_path), "--quiet", *argv])
        raise SystemExit(code)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err and "Traceback" not in err


def test_an_empty_output_path_is_refused(capsys):
    assert main(["reproduce", "--out", " ", "--quiet"]) == 2
    assert "--out is empty: name the output folder" in capsys.readouterr().err


def test_output_path_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("")
    assert main(["reproduce", "--out", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "is a file" in err


@pytest.mark.parametrize("algorithm", ["nsga2", "nsga3", "moead", "random"])
def test_every_offered_algorithm_checkpoints_and_resumes(tmp_path, algorithm):
    args = ["reproduce", "--out", str(tmp_path), *REDUCED[2:], "--algorithm", algorithm, "--no-animations"]
    assert main([*args, "--generations", "0"]) == 0
    state = pickle.loads((tmp_path / "checkpoint.pkl").read_bytes())["state"]
    assert state.evaluator.n_eval > 0
    assert main([*args, "--generations", "1", "--resume"]) == 0


def test_rank_correlations_equal_scipys_spearman():
    from scipy.stats import spearmanr

    from posture_gym.experiments.analysis import rank_correlations

    rng = np.random.default_rng(3)
    front = np.round(rng.normal(size=(40, 3)), 1)  # with ties
    front[:, 1] += 0.5 * front[:, 0]
    ours = rank_correlations(front)
    for (a, b), key in zip(((0, 1), (0, 2), (1, 2)), ("f1-f2", "f1-f3", "f2-f3"), strict=True):
        assert ours[key] == pytest.approx(spearmanr(front[:, a], front[:, b]).statistic, abs=1e-12)


def test_a_fresh_start_does_not_overwrite_a_checkpoint_without_force(run, tmp_path, capsys):
    import shutil

    shutil.copy(run / "checkpoint.pkl", tmp_path / "checkpoint.pkl")
    argv = ["reproduce", "--out", str(tmp_path), *REDUCED, "--no-animations"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "checkpoint.pkl exists from an earlier run" in err and err.count("\n") == 1
    assert (tmp_path / "checkpoint.pkl").read_bytes() == (run / "checkpoint.pkl").read_bytes()
    assert main([*argv, "--force"]) == 0
    assert (tmp_path / "table3.md").read_bytes() == (run / "table3.md").read_bytes()


def test_a_rerun_into_a_finished_runs_folder_replaces_it_and_an_unfinished_one_is_kept(run, tmp_path, capsys):
    """A finished run's checkpoints are recorded (digest, settings): the same command again
    starts afresh without --force and gives the same outputs; other settings, or a
    checkpoint that changed since (another, unfinished run's), are refused and left in place."""
    import shutil

    folder = tmp_path / "out"
    shutil.copytree(run, folder)
    listed = json.loads((folder / "checkpoints.json").read_text())["finished"]
    assert set(listed) == {"checkpoint.pkl"}
    argv = ["reproduce", "--out", str(folder), *REDUCED]
    assert main(argv) == 0
    for name in ("run.json", "table3.md"):
        assert (folder / name).read_bytes() == (run / name).read_bytes(), name
    relisted = json.loads((folder / "checkpoints.json").read_text())["finished"]["checkpoint.pkl"]
    assert relisted["digest"] == hashlib.sha256((folder / "checkpoint.pkl").read_bytes()).hexdigest()
    before = (folder / "checkpoint.pkl").read_bytes()
    capsys.readouterr()
    assert main([*argv, "--seed", "2"]) == 2  # other settings: that finished run would be lost
    assert "checkpoint.pkl exists from an earlier run" in capsys.readouterr().err
    unfinished = before + b" "  # no longer the finished one
    (folder / "checkpoint.pkl").write_bytes(unfinished)
    assert main(argv) == 2
    assert "checkpoint.pkl exists from an earlier run" in capsys.readouterr().err
    assert (folder / "checkpoint.pkl").read_bytes() == unfinished


@pytest.mark.parametrize("record", ["[" * 100000, "not json", '{"finished": [1]}', "fifo"])
def test_a_malformed_finished_record_replaces_nothing(run, tmp_path, capsys, record):
    import os
    import shutil

    folder = tmp_path / "out"
    shutil.copytree(run, folder)
    (folder / "checkpoints.json").unlink()
    if record == "fifo":
        os.mkfifo(folder / "checkpoints.json")  # reading it would wait for ever
    else:
        (folder / "checkpoints.json").write_text(record)
    assert main(["reproduce", "--out", str(folder), *REDUCED]) == 2
    err = capsys.readouterr().err
    assert "checkpoint.pkl exists from an earlier run" in err and err.count("\n") == 1


def test_a_bad_setting_is_refused_before_any_cluster_or_run_starts(tmp_path, capsys):
    import time

    started = time.monotonic()
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--com-fraction", "5", "--quiet"]) == 2
    assert time.monotonic() - started < 3  # no cluster was started (that takes seconds)
    assert "com_fraction" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # three processes and three clusters: about 15 s warm, 25 s cold
def test_sigkill_then_resume_gives_byte_identical_outputs(tmp_path):
    """Both experiments on the local Dask cluster; the run is SIGKILLed once its
    checkpoints hold a few generations, then resumed (``-m slow``)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    argv = ["--pop-size", "10", "--generations", "5", "--no-readings", "--dpi", "30", "--quiet"]
    argv += ["--no-validate", "--no-animations", "--workers", "2"]
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert main(["reproduce", *argv, "--out", str(whole)]) == 0
    command = [sys.executable, "-m", "posture_gym.cli", "reproduce", *argv]
    proc = subprocess.Popen([*command, "--out", str(killed)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            state = pickle.loads((killed / "checkpoint_feasible.pkl").read_bytes())["state"]
            if state.evaluator.n_eval >= 20 and (killed / "checkpoint.pkl").exists():
                break
        except (OSError, EOFError, pickle.UnpicklingError):
            pass
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (killed / "run.json").exists()
    subprocess.run([*command, "--out", str(killed), "--resume"], check=True, capture_output=True)
    for name in ("table3.md", "table4.md", "table3_feasible.md", "table4_feasible.md"):
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name
    a, b = (json.loads((d / "run.json").read_text()) for d in (killed, whole))
    assert a.pop("command")[-1] == "--resume"
    b.pop("command")
    assert a == b


def test_the_robust_experiment_tunes_on_its_scenario_set_and_is_recorded(tmp_path, capsys):
    out = tmp_path / "robust"
    argv = ["reproduce", "--out", str(out), "--generations", "0", "--pop-size", "10", "--no-readings"]
    argv += ["--dpi", "30", "--quiet", "--no-feasible", "--no-validate", "--no-animations"]
    assert main([*argv, "--robust", "windy"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--robust" in err and "unknown scenario set 'windy'" in err and err.count("\n") == 0
    assert not (out / "checkpoint_robust.pkl").exists()
    assert main([*argv, "--robust", "robust"]) == 0
    record = json.loads((out / "run.json").read_text())
    robust = record["experiments"]["robust"]
    assert len(robust["settings"]["scenarios"]["scenarios"]) == 10 and robust["evaluations"] == 10
    assert "robust experiment (tuned on scenario set 'robust'" in (out / "table3_robust.md").read_text()
    from posture_gym.tuning.runs import RunRecord

    problem = RunRecord.load(out / "run.json").problem("robust")
    assert len(problem.scenarios) == 10 and problem.feasibility is not None
    unconstrained = tmp_path / "unconstrained"
    argv_u = [*argv[:2], str(unconstrained), *argv[3:], "--robust", "robust", "--robust-unconstrained"]
    assert main(argv_u) == 0
    assert RunRecord.load(unconstrained / "run.json").problem("robust").feasibility is None
    capsys.readouterr()
    # the robust checkpoint of the constrained run does not resume as an unconstrained one
    assert main([*argv, "--robust", "robust", "--robust-unconstrained", "--resume"]) == 2
    assert "checkpoint_robust.pkl was made with other settings (unconstrained)" in capsys.readouterr().err
    assert "shown on its first scenario, 20 N x 0.5 s" in (out / "table3_robust.md").read_text()
    capsys.readouterr()
    assert main([*argv, "--robust-unconstrained"]) == 2  # without --robust
    assert "name its scenario set (--robust SET)" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 2  # would drop the finished robust experiment
    assert "checkpoint_robust.pkl holds a robust experiment" in capsys.readouterr().err


def test_the_mpc_experiment_is_opt_in_recorded_and_refused_on_a_resume_without_it(tmp_path, capsys):
    from posture_gym.tuning.runs import RunRecord, load_mpc_policy

    out = tmp_path / "mpc"
    argv = ["reproduce", "--out", str(out), "--generations", "0", "--pop-size", "4", "--algorithm", "nsga2"]
    argv += ["--no-readings"]
    argv += ["--dpi", "30", "--quiet", "--no-feasible", "--no-validate", "--no-animations"]
    assert main([*argv, "--mpc"]) == 0
    record = RunRecord.load(out / "run.json")
    problem = record.problem("mpc")
    assert problem.controller == "mpc" and problem.feasibility is not None
    observer = {"gain": 0.5, "limit": 500.0, "min_fit": 0.9, "window": 5}  # MPCPolicy()'s
    expected = {"horizon": 0.5, "iterations": 2, "period": 1, "start_iterations": None, "terminal": "lqr"}
    assert problem.mpc == {**expected, "observer": observer}
    assert "MPC experiment" in (out / "table3_mpc.md").read_text()
    pick = next(iter(record.weights("mpc")))
    rebuilt = load_mpc_policy(out / "run.json", pick, "mpc")
    assert rebuilt.horizon_steps == 50 and rebuilt.observer.to_dict() == observer
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 2  # would drop the finished MPC experiment
    assert "checkpoint_mpc.pkl holds an MPC experiment; pass --mpc" in capsys.readouterr().err
