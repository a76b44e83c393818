"""A run record that is malformed, too large for a float, newer than this posture-gym or
spelt with an unknown setting is refused in one line naming the file and the experiment;
the records written by 0.1 (data/run_0_1.json: docs/reproduction/run.json as 0.1 wrote it)
and 0.2 still load."""

import copy
import json
from pathlib import Path

import pytest

from posture_gym import _checks
from posture_gym._version import __version__
from posture_gym.cli import main
from posture_gym.tuning.problem import PostureProblem
from posture_gym.tuning.runs import SETTING_KEYS, RunRecord

DOCS_RUN = Path(__file__).resolve().parent / "data" / "run_0_1.json"  # the default run, by 0.1
PICK = "Case 1 (belief)"


@pytest.fixture(scope="module")
def record():
    return json.loads(DOCS_RUN.read_text())


def refusal(tmp_path, record, change):
    """The one-line message loading ``record`` changed by ``change`` ends with."""
    data = copy.deepcopy(record)
    change(data)
    path = tmp_path / "run.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError) as info:
        run = RunRecord.load(path)
        for experiment in run.experiments():
            run.weights(experiment)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: "), message
    return message[len(f"{path}: ") :]


def test_the_records_of_0_1_and_of_this_version_load(record):
    assert record["versions"]["posture-gym"].startswith("0.1")
    run = RunRecord.load(DOCS_RUN)
    assert set(run.experiments()) == {"paper", "feasible", "one_iteration"}
    assert all(len(run.weights(e)) == 4 for e in run.experiments())
    mine = copy.deepcopy(record)
    mine["versions"]["posture-gym"] = __version__
    assert RunRecord.load(mine).weights("paper")
    del mine["versions"]  # a hand-made record without versions
    assert RunRecord.load(mine).weights("paper")


def test_the_setting_keys_are_those_a_problem_records():
    assert set(PostureProblem(horizon=10).settings) == set(SETTING_KEYS)


def test_a_weight_past_floats_range_is_a_one_line_refusal(tmp_path, record):
    def huge(data):
        data["selections"][PICK]["weights"][3] = 10**400

    message = refusal(tmp_path, record, huge)
    assert message == (
        f"experiment 'paper', controller '{PICK}': weight 3 must be a finite number, "
        "got a number too large for a float (401 digits)"
    )
    message = refusal(tmp_path, record, lambda d: d["settings"].update(weight_upper=[-(10**400)] * 12))
    assert message.endswith("setting 'weight_upper' holds a number too large for a float (401 digits)")


def test_a_record_of_a_newer_posture_gym_is_refused(tmp_path, record):
    message = refusal(tmp_path, record, lambda d: d["versions"].update({"posture-gym": "99.0.0"}))
    assert message.startswith(f"written by posture-gym 99.0.0, newer than this one ({__version__})")
    message = refusal(tmp_path, record, lambda d: d["versions"].update({"posture-gym": ["0.2"]}))
    assert "records posture-gym ['0.2'], which is no version" in message


@pytest.mark.parametrize(
    ("where", "key", "hint"),
    [("paper", "horizn", " (did you mean 'horizon'?)"), ("feasible", "zzz", "; known: box, controller, dt")],
)
def test_an_unknown_setting_is_named_with_its_close_match(tmp_path, record, where, key, hint):
    def add(data):
        settings = data["settings"] if where == "paper" else data["experiments"][where]["settings"]
        settings[key] = 3

    assert refusal(tmp_path, record, add).startswith(f"experiment {where!r}: unknown setting {key!r}{hint}")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["experiments"]["feasible"]["settings"].update(init="bogus"),
         "experiment 'feasible': init must be one of"),
        (lambda d: d["experiments"]["feasible"]["settings"].update(tol=-1),
         "experiment 'feasible': tol must be a finite number >= 0"),
        (lambda d: d["settings"].update(tolerance_deg=[5]),
         "experiment 'paper': setting 'tolerance_deg' must be a number"),
        (lambda d: d.update(selections=[1, 2]),
         "experiment 'paper': 'selections' must map controller names to their picks, got [1, 2]"),
        (lambda d: d["experiments"]["feasible"].update(selections=[1]),
         "experiment 'feasible': 'selections' must map controller names to their picks"),
        (lambda d: d["experiments"].update(feasible=[1]),
         "experiment 'feasible' must be a dict with 'settings' and 'selections'"),
        (lambda d: d["selections"].update({PICK: [1.0] * 12}),
         f"experiment 'paper', controller '{PICK}': a pick must be a dict with 'weights', got [1.0"),
    ],
)  # fmt: skip
def test_record_errors_name_the_file_and_the_experiment(tmp_path, record, change, message):
    assert refusal(tmp_path, record, change).startswith(message)


def test_a_record_with_a_byte_order_mark_loads(tmp_path):
    path = tmp_path / "run.json"
    path.write_bytes(b"\xef\xbb\xbf" + DOCS_RUN.read_bytes())
    assert RunRecord.load(path).weights("paper")


@pytest.mark.parametrize("text", ["[" * 100_000, "[" + "1" * 5000 + "]"], ids=["deep", "long-int"])
def test_json_python_cannot_read_is_not_a_record(tmp_path, text):
    path = tmp_path / "run.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"^{path} is not a posture-gym run record \\(not JSON: "):
        RunRecord.load(path)


def test_the_article_of_a_noun_in_a_message():
    assert _checks.article("integer") == "an integer" and _checks.article("number") == "a number"


def test_the_refusals_read_an_integer_not_a_integer(tmp_path, capsys, record):
    data = copy.deepcopy(record)
    data["settings"]["horizon"] = 1.5
    path = tmp_path / "run.json"
    path.write_text(json.dumps(data))
    assert main(["validate", str(path), "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: experiment 'paper': setting 'horizon' must be" in err and " a integer" not in err


def test_a_bad_recorded_mpc_horizon_is_a_record_error(tmp_path, record):
    def mpc(data):
        data["settings"].update(controller="mpc", mpc={"horizon": float("nan")})

    message = refusal(tmp_path, record, mpc)
    assert message == "experiment 'paper': horizon must be a finite number > 0, got nan"
