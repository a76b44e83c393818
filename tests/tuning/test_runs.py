"""Run records rebuild each experiment's robot, problem and controllers."""

import numpy as np
import pytest

from posture_gym.cli import main
from posture_gym.control.feasibility import FeasibilityPenalty
from posture_gym.tuning import load_policy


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
