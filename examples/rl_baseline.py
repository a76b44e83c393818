"""An RL baseline beside the ILQR controller, in a few lines (needs the rl extra).

pip install torch==2.13.0 && pip install "posture-gym[rl]"
python examples/rl_baseline.py
"""

from pathlib import Path

from posture_gym import rl
from posture_gym.control import ILQRPolicy
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
from posture_gym.tuning import score

out = Path("out/rl-example")
out.mkdir(parents=True, exist_ok=True)
agent = rl.load_agent(rl.train("ppo", 300_000, out, seed=0))  # randomised pushes, 16 robots at once
ilqr = ILQRPolicy([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])

for name, controller in (("PPO", agent), ("ILQR", ilqr)):
    paper, _, _ = score(controller, [PAPER_PUSH])
    held, _, _ = score(controller, HELD_OUT_PUSHES)
    f1, f2, f3 = paper.F[0]
    print(
        f"{name}: paper push f1 {f1:.2f} deg, f2 {f2:.1f} N m, f3 {f3:.2f} s; "
        f"falls on {held.fell.sum()} of {len(HELD_OUT_PUSHES)} held-out pushes"
    )
