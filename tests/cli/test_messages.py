"""What a user sees for input argparse or the file system gets in the way of: negative
numbers in scientific notation read as values (their flag's own rule answers them), a
failed scheduler preflight leaves no --out behind, repeated list flags give no repeated
rows."""

import json
from pathlib import Path

import pytest

import posture_gym.cli as cli
from posture_gym import _checks
from posture_gym.cli.parser import negative_numbers_as_values


@pytest.fixture
def parser_reading_negative_numbers(monkeypatch):
    """``main`` with the parser as build_parser makes it once it calls
    :func:`negative_numbers_as_values` (the one line cli/__init__.py is to gain)."""
    built = cli.build_parser
    monkeypatch.setattr(cli, "build_parser", lambda *a: negative_numbers_as_values(built(*a)))


def code_and_error(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exit_info:
        code = exit_info.code
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize(
    ("argv", "value"),
    [
        (["reproduce", "--push-force", "-1e3"], ("push_force", -1000.0)),
        (["reproduce", "--push-force", "-2.5E+1"], ("push_force", -25.0)),
        (["reproduce", "--push-force", "-.5e1"], ("push_force", -5.0)),
        (["reproduce", "--push-force", "-5"], ("push_force", -5.0)),
        (["demo", "--force", "-1e2"], ("force", -100.0)),
    ],
)
def test_a_negative_number_in_scientific_notation_is_a_value(argv, value):
    args = negative_numbers_as_values(cli.build_parser()).parse_args(argv)
    assert getattr(args, value[0]) == value[1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["reproduce", "--push-force", "-1e7"], "push force must be at most 1e+06 in size, got -10000000.0"),
        (["reproduce", "--push-force", "-inf"], "--push-force must be finite, got -inf"),
        (["reproduce", "--seed", "-1e3"], "--seed must be an integer, got '-1e3'"),
        (["demo", "--duration", "-1e-3"], "--duration must be positive and finite, got -1e-3"),
        (["sweep", "--budget", "-1e3"], "--budget must be an integer, got '-1e3'"),
        (["train-rl", "--steps", "-1E3"], "--steps must be an integer, got '-1E3'"),
    ],
)
def test_a_negative_number_gets_its_flags_own_message(
    parser_reading_negative_numbers, tmp_path, capsys, argv, message
):
    code, err = code_and_error([*argv, "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and err.count("\n") == 0 and message in err, err
    assert "expected one argument" not in err
    assert not (tmp_path / "out").exists()


DOCS_RUN = Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "run.json"


def test_a_loop_or_simulator_given_twice_gives_its_rows_once(tmp_path, capsys):
    out = tmp_path / "rob"
    argv = ["robustness", str(DOCS_RUN), "--scenarios", "paper", "--out", str(out), "--dpi", "30"]
    assert cli.main([*argv, "--loops", "closed", "closed", "--simulators", "model", "model"]) == 0
    rows = json.loads((out / "robustness.json").read_text())["rows"]
    keys = [(r["experiment"], r["controller"], r["loop"], r["simulator"]) for r in rows]
    assert len(keys) == len(set(keys)) == 8  # the paper's and the feasible experiment's 4 picks


def test_one_file_or_experiment_given_twice_is_taken_once(tmp_path, monkeypatch, capsys):
    """The commands hand each agent file (however spelt) and experiment on once."""
    import posture_gym.cli.compare_controllers as compare
    import posture_gym.cli.validate as validate

    seen = []

    def stop(*args, **kwargs):
        seen.append(args)
        raise ValueError("stopped before any work")

    monkeypatch.setattr(compare, "compare_controllers", stop)
    monkeypatch.setattr(validate, "validate_run", stop)
    agent = tmp_path / "ppo.zip"
    twice = [str(agent), str(tmp_path / "." / "ppo.zip"), str(tmp_path / "sac.zip")]
    assert cli.main(["compare-controllers", "--models", *twice, "--out", str(tmp_path / "c")]) == 2
    assert seen[-1][0] == [str(agent), str(tmp_path / "sac.zip")]
    argv = ["validate", str(DOCS_RUN), "--experiment", "paper", "--experiment", "feasible"]
    assert cli.main([*argv, "--experiment", "paper", "--out", str(tmp_path / "v")]) == 2
    assert seen[-1][2] == ["paper", "feasible"]
    assert _checks.distinct(twice, key=_checks.same_file) == (twice[0], twice[2])


def test_controller_names_become_safe_and_distinct_gif_names(tmp_path, capsys):
    record = json.loads(DOCS_RUN.read_text())
    pick = record["selections"]["Case 1 (belief)"]
    record["selections"] = {"a/b": pick, "A B": pick, "Case 1 (belief)": pick}
    del record["experiments"], record["one_iteration_reading"]
    path = tmp_path / "run.json"
    path.write_text(json.dumps(record))
    out = tmp_path / "v"
    argv = ["validate", str(path), "--out", str(out), "--envelope-iterations", "0", "--dpi", "30"]
    assert cli.main(argv) == 0, capsys.readouterr().err
    gifs = sorted(p.name for p in out.glob("*.gif"))
    assert len(gifs) == 3 and "twin_paper_case_1_belief.gif" in gifs  # a plain name as before
    assert all(g.startswith("twin_paper_a_b-") for g in gifs if g != "twin_paper_case_1_belief.gif")
    assert not list(out.glob("twin_paper_a/*"))


def test_gif_names_are_files_of_their_own_in_the_output_folder():
    from posture_gym.experiments.validate import gif_names

    names = gif_names({"paper": (None, ["../up", "x" * 300, ".hidden", "é"]), "a:b": (None, ["c"])})
    assert len(set(names)) == 5 and all(len(n) < 130 for n in names)
    assert all(n.startswith("twin_") and n.endswith(".gif") and "/" not in n for n in names)
    assert (
        names[0] == "twin_paper_.._up.gif" and names[3] == "twin_paper__.gif" and names[4] == "twin_ab_c.gif"
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--generations", "0", "--pop-size", "10", "--no-readings"],
        ["sweep", "GRID", "--budget", "20", "--pop-size", "10"],
        [
            "compare-optimizers",
            "--algorithms",
            "nsga2",
            "--seeds",
            "1",
            "--budgets",
            "20",
            "--pop-size",
            "10",
        ],
    ],
    ids=lambda argv: argv[0],
)
def test_an_unreachable_scheduler_leaves_no_output_folder(tmp_path, capsys, argv):
    grid = tmp_path / "grid.toml"
    grid.write_text("seeds = [1]\n")
    out = tmp_path / "new" / "out"
    argv = [str(grid) if a == "GRID" else a for a in argv]
    code, err = code_and_error(
        [*argv, "--out", str(out), "--quiet", "--scheduler", "tcp://127.0.0.1:1"], capsys
    )
    assert (
        code == 2 and err.count("\n") == 0 and "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in err
    )
    assert not (tmp_path / "new").exists()


def test_a_table_prints_on_a_terminal_that_cannot_show_its_characters(tmp_path, monkeypatch):
    """A table is UTF-8 (degrees, lambda); a latin-1 or ASCII terminal gets '?' for what it
    cannot show, not a UnicodeEncodeError after the run's work is done."""
    import io
    import sys

    from posture_gym.cli.arguments import print_file

    table = tmp_path / "table3.md"
    table.write_text("| f1 (°) | λ = -0.5 |\n", encoding="utf-8")
    for encoding, shown in (("ascii", "| f1 (?) | ? = -0.5 |"), ("latin-1", "| f1 (°) | ? = -0.5 |")):
        raw = io.BytesIO()
        monkeypatch.setattr("sys.stdout", io.TextIOWrapper(raw, encoding=encoding))
        print_file(table)
        sys.stdout.flush()
        assert raw.getvalue().decode(encoding).rstrip("\n") == shown
