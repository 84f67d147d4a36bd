"""sb3-contrib's own QR-DQN tests with ``CRLQRDQN`` (method ``rl``, no rule) in QRDQN's place (README.md)."""

import pytest

pytest.importorskip("sb3_contrib")

from tests.sb3_contract.substitution import contract_tests

globals().update(contract_tests("sb3_contrib", "crl"))
