import pytest

from crl_sb3.harness import oracle_prior


@pytest.fixture(scope="session")
def prior():
    return oracle_prior("default")
