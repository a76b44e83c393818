"""Swap MQEA for pymoo's NSGA-II: change the algorithm object, keep budget and seed.

python examples/swap_in_nsga2.py
"""

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.indicators.hv import HV
from pymoo.optimize import minimize

from optimizers import MQEA, PSSA
from posture_gym.tuning import PostureProblem

hv = HV(ref_point=np.array([180.0, 2000.0, 10.0]))  # the fall penalties bound every objective
for name, algorithm in (("MQEA", MQEA()), ("NSGA-II", NSGA2(pop_size=50))):
    res = minimize(PostureProblem(), algorithm, ("n_eval", 550), seed=1)
    pick = res.F[PSSA(preferences=(1, 2, 10), measure="belief").do(res.F)]
    print(
        f"{name}: {len(res.F)} non-dominated, hypervolume {hv(res.F):.4g}, Case 2 belief pick {pick.round(3)}"
    )
