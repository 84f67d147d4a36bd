"""The vendored upstream tests are those of the installed SB3 and sb3-contrib: a new release is re-vendored."""

from importlib import metadata

import pytest

from tests.sb3_contract.substitution import PINNED


@pytest.mark.parametrize("distribution", sorted(PINNED))
def test_installed_version_is_the_vendored_one(distribution: str) -> None:
    pinned = PINNED[distribution]
    try:
        installed = metadata.version(distribution)
    except metadata.PackageNotFoundError:
        pytest.skip(f"{distribution} is not installed")
    assert installed == pinned["version"], (
        f"{distribution} {installed} is installed, but tests/sb3_contract/upstream/ holds the tests of "
        f"{pinned['version']} ({pinned['repository']} at {pinned['commit']}): re-vendor the upstream tests of "
        f"{installed} (tests/sb3_contract/README.md, 'Re-vendoring'), update PINNED in substitution.py, and run "
        "tests/sb3_contract with -m 'slow or not slow' to see whether the new release breaks the contract"
    )
