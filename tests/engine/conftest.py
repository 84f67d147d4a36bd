import pytest

from crl_sb3.priors import oracle_prior


@pytest.fixture(scope="session")
def prior():
    return oracle_prior("default")
