"""Tabular Q-learning as an SB3 algorithm."""

from crl_sb3.qlearning.policies import QTablePolicy
from crl_sb3.qlearning.qlearning import QLearning

__all__ = ["QLearning", "QTablePolicy"]
