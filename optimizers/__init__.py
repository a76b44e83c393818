"""Generic pymoo components from the paper: MQEA (an Algorithm) and PSSA (decision making).

Usable on any pymoo problem; nothing here knows about robots.
"""

from optimizers.mqea import MQEA
from optimizers.pssa import PSSA
from optimizers.random_search import RandomSearch

__all__ = ["MQEA", "PSSA", "RandomSearch"]
