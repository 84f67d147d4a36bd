"""DQN with CRL routing."""

from crl_sb3.dqn.crl_dqn import CRLDQN, wrap

__all__ = ["CRLDQN", "wrap"]
