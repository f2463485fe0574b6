"""Active vision: Q-learning of where to look next, policies, Gymnasium environments.

Importing this package registers ``activescene/ActiveView-v0`` and
``activescene/ActiveViewContinuous-v0`` with Gymnasium.
"""

from activescene.active.policies import EpsilonGreedy, GreedyQ, Policy, RandomMoves, Static, make_policy
from activescene.active.qlearning import discounted_returns, epsilon, q_loss, rewards_from_losses
from activescene.active.register import register_environments

register_environments()

__all__ = [
    "EpsilonGreedy",
    "GreedyQ",
    "Policy",
    "RandomMoves",
    "Static",
    "discounted_returns",
    "epsilon",
    "make_policy",
    "q_loss",
    "register_environments",
    "rewards_from_losses",
]
