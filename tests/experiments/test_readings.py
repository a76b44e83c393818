"""Readings of the paper as data (TOML, run.json, refusals) and their search (stages,
resume after a kill, the report)."""

import json

import numpy as np
import pytest

from posture_gym.cli import main
from posture_gym.experiments import reading_search
from posture_gym.experiments.execution import Execution
from posture_gym.experiments.reading import BUILT_IN, SPACE, Reading
from posture_gym.experiments.reading_report import write_search
from posture_gym.experiments.reading_search import SearchSpec, search
from posture_gym.experiments.readings import picks_distance, table_iii_distance
from posture_gym.experiments.reproduction import ReproduceConfig
from posture_gym.tuning.problem import PostureProblem
from tests.conftest import SMALL

TINY = {"readings": 3, "samples": 4, "finalists": 1, "budget": 10, "pop_size": 10, "built_in": False}


@pytest.mark.parametrize("name", list(BUILT_IN))
def test_every_built_in_reading_round_trips_through_toml_and_its_dict(name):
    reading = BUILT_IN[name]
    assert Reading.from_toml(reading.to_toml()) == reading
    assert Reading.from_dict(json.loads(json.dumps(reading.to_dict()))) == reading


def test_a_sampled_reading_with_every_choice_changed_round_trips():
    text = Reading()
    changed = {key: next(v for v in values if v != getattr(text, key)) for key, values in SPACE.items()}
    del changed["push_mode"]  # an Euler replay (replay='plan') is of the unactuated push only
    reading = Reading(name="all changed", **changed)
    assert set(reading.choices()) == set(SPACE) - {"push_mode"}  # each differs from the text's value
    with pytest.raises(ValueError, match="unactuated"):
        Reading(replay="plan", push_mode="actuated")
    assert Reading.from_toml(reading.to_toml()) == reading


def test_the_text_reading_builds_the_default_problem():
    assert BUILT_IN["paper"].problem().settings == PostureProblem().settings


def test_f3_from_the_push_adds_an_unactuated_push_s_duration_only():
    late = Reading(f3_from="push").problem_kwargs()["objectives"]["f3_offset"]
    actuated = Reading(f3_from="push", push_mode="actuated").problem_kwargs()["objectives"]["f3_offset"]
    assert late == 0.5 and actuated == 0.0


def test_a_reading_file_loads_by_path_and_takes_the_file_name(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text("push_duration = 0.1\ncom_fraction = 0.5\n")
    reading = Reading.load(path)
    assert reading.name == "short" and reading.choices() == {"push_duration": 0.1, "com_fraction": 0.5}
    assert Reading.load("one-iteration") is BUILT_IN["one-iteration"]


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"bogus": 1}, "'bogus'"),
        ({"init": "nope"}, "init"),
        ({"iterations": 0}, "iterations"),
        ({"f2": "max"}, "f2"),
        ({"weight_upper": [1, 2]}, "weight_upper"),
        ({"dt": float("nan")}, "dt"),
        ({"line_search": "yes"}, "line_search"),
    ],
)
def test_an_unknown_choice_or_value_is_refused_naming_it(data, named):
    with pytest.raises(ValueError, match=named) as info:
        Reading.from_dict(data, "my.toml")
    assert "\n" not in str(info.value) and "my.toml" in str(info.value)


def test_the_cli_refuses_a_bad_reading_file_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('init = "hold"\nlinesearch = false\n')
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--reading", str(bad), *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'linesearch'" in err
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--reading", "nonesuch", *SMALL]) == 2
    assert "nonesuch" in capsys.readouterr().err


def test_a_reading_beside_the_flags_it_replaces_is_refused():
    with pytest.raises(ValueError, match="--max-iter"):
        ReproduceConfig(reading="one-iteration", max_iter=2)


def test_reproduce_with_a_reading_file_records_it_in_run_json(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\niterations = 1\nf2 = "rms"\nf3_velocity = 5.0\n')
    out = tmp_path / "run"
    assert (
        main(
            ["reproduce", "--out", str(out), "--reading", str(path), "--no-feasible", "--no-validate", *SMALL]
        )
        == 0
    )
    record = json.loads((out / "run.json").read_text())
    assert Reading.from_dict(record["reading"]) == Reading.load(path)
    settings = record["settings"]
    assert settings["max_iter"] == 1 and settings["objectives"]["f2"] == "rms"
    rebuilt = PostureProblem.from_settings(settings)
    assert rebuilt.definition.f3_velocity == 5.0


def test_distances_are_zero_at_the_paper_and_a_factor_of_two_is_0_3():
    paper = {case: dict(zip(("f1", "f2", "f3"), v, strict=True)) for case, v in _table().items()}
    assert picks_distance(paper)["distance"] == 0.0
    doubled = {case: {k: 2 * v for k, v in row.items()} for case, row in paper.items()}
    assert picks_distance(doubled)["distance"] == pytest.approx(np.log10(2))
    assert table_iii_distance([0.0, 1e6, 1e6]) > 2  # a dead f1 counts as 0.01 degrees


def _table():
    from posture_gym.experiments.paper import PAPER_TABLE_III

    return PAPER_TABLE_III


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ({"space": {"bogus": [1]}}, "'bogus'"),
        ({"space": {"init": ["nope"]}}, "init"),
        ({"space": {"init": []}}, "init"),
        ({"method": "sobol"}, "method"),
        ({"finalists": -1}, "finalists"),
        ({"min_standing": 2}, "min_standing"),
        ({"extra": 1}, "'extra'"),
    ],
)
def test_a_bad_search_is_refused_naming_what(data, named):
    with pytest.raises(ValueError, match=named):
        SearchSpec.from_mapping(data, "search.toml")


def test_the_candidates_are_fixed_by_the_seed_and_each_reading_is_scored_once():
    spec = SearchSpec(readings=20, seed=3)
    again = SearchSpec(readings=20, seed=3).candidates()
    assert [r.to_dict() for r in spec.candidates()] == [r.to_dict() for r in again]
    keys = [reading_search.reading_key(r) for r in spec.candidates()]
    assert len(keys) == len(set(keys))
    grid = SearchSpec(
        method="grid", space={"iterations": [1, 3], "f2": ["sum", "rms"]}, built_in=False, rest="fixed"
    )
    assert len(grid.candidates()) == 4


def test_a_killed_search_resumes_without_rescoring_and_writes_the_same_readings_json(tmp_path, monkeypatch):
    spec = SearchSpec(**TINY)
    whole = search(spec, Execution(out=tmp_path / "whole", quiet=True), client=None)
    write_search(tmp_path / "whole", whole)

    real, calls = reading_search.score_reading, []

    def killed_after_two(reading, draws):
        if len(calls) == 2:
            raise KeyboardInterrupt  # the search is killed while scoring its third reading
        calls.append(reading.name)
        return real(reading, draws)

    monkeypatch.setattr(reading_search, "score_reading", killed_after_two)
    with pytest.raises(KeyboardInterrupt):
        search(spec, Execution(out=tmp_path / "killed", quiet=True), client=None)
    assert len(list((tmp_path / "killed" / "tasks").glob("stage1-*.pkl"))) == 2

    def counted(reading, draws):
        calls.append(reading.name)
        return real(reading, draws)

    monkeypatch.setattr(reading_search, "score_reading", counted)
    with pytest.raises(ValueError, match="resume"):  # a fresh start refuses to overwrite them
        search(spec, Execution(out=tmp_path / "killed", quiet=True), client=None)
    resumed = search(spec, Execution(out=tmp_path / "killed", resume=True, quiet=True), client=None)
    assert len(calls) == len(spec.candidates())  # two before the kill, the rest after it
    write_search(tmp_path / "killed", resumed)
    assert (tmp_path / "killed" / "readings.json").read_text() == (
        tmp_path / "whole" / "readings.json"
    ).read_text()
    assert resumed.stage2 and resumed.closest["key"] == whole.closest["key"]


def test_a_search_reports_each_choice_and_the_finalists(tmp_path):
    result = search(
        SearchSpec(**{**TINY, "built_in": True}), Execution(out=tmp_path, quiet=True), client=None
    )
    written = write_search(tmp_path, result)
    text = (tmp_path / "readings.md").read_text()
    assert "| one-iteration |" in text and "Closest:" in text and "Table III" in text
    assert {p.name for p in written} == {"readings.md", "readings.json", "readings.png", "index.html"}
    data = json.loads((tmp_path / "readings.json").read_text())
    assert len(data["stage1"]) == len(result.readings) and len(data["stage2"]) == 1
    best = data["stage2"][0]
    assert set(best["selections"]) == set(_table()) and len(best["checks"]) == 7
    assert best["distance"] == picks_distance(best["selections"])["distance"]


def test_a_search_file_either_samples_or_fixes_the_choices_it_leaves_out():
    grid = {"method": "grid", "rest": "fixed", "built_in": False, "space": {"iterations": [1, 2]}}
    fixed = SearchSpec.from_mapping(grid)
    assert [r.choices() for r in fixed.candidates()] == [
        {"iterations": 1},
        {"iterations": 2},
    ]
    sampled = SearchSpec.from_mapping({"readings": 5, "space": {"iterations": [1, 2]}})
    assert set(sampled.space) == set(SPACE) and sampled.space["iterations"] == (1, 2)
    with pytest.raises(ValueError, match="rest"):
        SearchSpec.from_mapping({"rest": "frozen"})


def test_reproduce_under_the_closest_reading_validates_its_picks_in_the_twin(tmp_path):
    """The closest reading (its LQR start, RK4 ILQR, 20 ms step) through every stage of a
    reproduction: the feasible experiment, the twin's validation and its envelopes."""
    out = tmp_path / "closest"
    assert (
        main(["reproduce", "--out", str(out), "--reading", "closest", "--envelope-iterations", "1", *SMALL])
        == 0
    )
    record = json.loads((out / "run.json").read_text())
    assert record["reading"]["name"] == "closest" and record["settings"]["init"] == "lqr"
    assert set(record["validation"]) == {"paper", "feasible"}


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"push_force": 10**400}, "push_force"),
        ({"dt": -0.01}, "dt"),
        ({"dt": 0.03}, "whole number"),
        ({"com_fraction": 2}, "com_fraction"),
        ({"f3_tolerance": 0}, "f3_tolerance"),
        ({"push_link": 5}, "push_link"),
        ({"horizon": 1e300}, "horizon"),
        ({"f3_velocity": -5}, "f3_velocity"),
    ],
)
def test_a_reading_no_problem_can_be_built_from_is_refused_at_once(fields, named):
    with pytest.raises(ValueError, match=named) as info:
        Reading(**fields)
    assert len(str(info.value)) < 120  # a 400-digit number is not repeated


def test_strings_and_numpy_numbers_round_trip_through_toml_and_json():
    reading = Reading(
        description='two\nlines, a "quote" and a bell \x07', iterations=np.int64(2), dt=np.float64(0.02)
    )
    assert Reading.from_toml(reading.to_toml()) == reading
    assert type(reading.iterations) is int
    json.dumps(reading.to_dict())  # plain Python numbers


def test_a_search_refuses_up_front_what_it_would_fail_on_later():
    with pytest.raises(ValueError, match="multiple of 10"):
        SearchSpec(pop_size=15, budget=30)
    with pytest.raises(ValueError, match="no readings"):
        SearchSpec(readings=0, built_in=False)
    partial = SearchSpec(space={"f2": ("sum", "integral")})  # in Python as in a file: the rest sampled
    assert set(partial.space) == set(SPACE)
    assert SearchSpec.from_mapping(partial.to_dict()).candidates() == partial.candidates()


def test_resume_without_kept_readings_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no kept readings"):
        search(SearchSpec(**TINY), Execution(out=tmp_path, resume=True, quiet=True), client=None)


def test_a_reading_flag_beside_reading_is_refused_even_at_its_default(tmp_path, capsys):
    argv = ["reproduce", "--out", str(tmp_path), "--reading", "one-iteration", "--max-iter", "3", *SMALL]
    assert main(argv) == 2
    assert "--max-iter" in capsys.readouterr().err


def test_a_diverging_lqr_start_is_one_controller_not_the_whole_population():
    reading = Reading(init="lqr", com_fraction=0.5, push_duration=0.1)
    problem = reading.problem(record_history=False)
    from posture_gym.experiments.readings import weight_draws

    draws = weight_draws(1, 40)  # draw 23's LQR cannot hold this robot's start
    W = problem.xl + draws[:, :12] * (problem.xu - problem.xl)
    obj, _, _ = problem.simulate(W)
    assert np.isfinite(obj.F).all() and (~obj.fell).sum() >= 30
