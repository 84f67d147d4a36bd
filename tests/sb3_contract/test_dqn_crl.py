"""SB3's own DQN tests with ``CRLDQN`` (method ``rl``, no rule) in DQN's place: the SB3 contract (README.md)."""

from tests.sb3_contract.substitution import contract_tests

globals().update(contract_tests("sb3", "crl"))
