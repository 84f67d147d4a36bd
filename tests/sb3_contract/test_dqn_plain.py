"""The control: SB3's own DQN tests with plain ``DQN``, as upstream runs them (README.md)."""

from tests.sb3_contract.substitution import contract_tests

globals().update(contract_tests("sb3", "plain"))
