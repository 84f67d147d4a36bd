"""The control: sb3-contrib's own QR-DQN tests with plain ``QRDQN``, as upstream runs them (README.md)."""

import pytest

pytest.importorskip("sb3_contrib")

from tests.sb3_contract.substitution import contract_tests

globals().update(contract_tests("sb3_contrib", "plain"))
