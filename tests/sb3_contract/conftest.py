"""Collection of the SB3 contract: the algorithm's tests only, the controls and the heavy tests marked slow."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.sb3_contract.substitution import SELECT

#: the vendored files are run through the flavour modules, never collected as they are
collect_ignore_glob = ["upstream/*"]

HERE = Path(__file__).parent

#: flavour module -> (upstream package, flavour)
FLAVOURS = {
    "test_dqn_crl.py": ("sb3", "crl"),
    "test_dqn_plain.py": ("sb3", "plain"),
    "test_qrdqn_crl.py": ("sb3_contrib", "crl"),
    "test_qrdqn_plain.py": ("sb3_contrib", "plain"),
}

#: tests that take more than about two seconds on a shared core (``ALGO``: the class under test):
#: marked slow, so ``make test`` runs them and the default run does not
HEAVY = {
    "sb3": {
        "test_run__test_dqn",
        "test_save_load__test_save_load[ALGO]",
        "test_save_load__test_set_env[ALGO]",
        "test_save_load__test_warn_buffer[True-ALGO]",
        "test_save_load__test_save_load_policy[False-CnnPolicy-ALGO]",
        "test_save_load__test_save_load_q_net[MlpPolicy-ALGO]",
        "test_save_load__test_save_load_q_net[CnnPolicy-ALGO]",
        "test_deterministic__test_deterministic_training_common[ALGO]",
        "test_spaces__test_identity_spaces[env0-ALGO]",
        "test_spaces__test_identity_spaces[env1-ALGO]",
        "test_spaces__test_identity_spaces[env2-ALGO]",
        "test_spaces__test_discrete_obs_space[Taxi-v3-ALGO]",
        "test_train_eval_mode__test_dqn_train_with_batch_norm",
        "test_identity__test_discrete[env0-ALGO]",
        "test_cnn__test_cnn[False-ALGO]",
        "test_cnn__test_features_extractor_target_net[False-ALGO]",
        "test_cnn__test_image_like_input[False-ALGO]",
    },
    "sb3_contrib": {
        "test_run__test_qrdqn",
        "test_save_load__test_save_load[ALGO]",
        "test_save_load__test_set_env[ALGO]",
        "test_save_load__test_save_load_replay_buffer[ALGO]",
        "test_save_load__test_save_load_policy[CnnPolicy-ALGO]",
        "test_save_load__test_save_load_q_net[CnnPolicy-ALGO]",
        "test_deterministic__test_deterministic_training_common[ALGO]",
        "test_train_eval_mode__test_qrdqn_train_with_batch_norm",
        "test_identity__test_discrete[env0-ALGO]",
        "test_cnn__test_cnn[False-ALGO]",
        "test_cnn__test_feature_extractor_target_net[False-ALGO]",
        "test_cnn__test_image_like_input[False-ALGO]",
    },
}


def pytest_configure(config: pytest.Config) -> None:
    # SB3's own marker (its pyproject.toml), used in a vendored file; --strict-markers needs it declared
    config.addinivalue_line("markers", "expensive: SB3's mark of its expensive tests (vendored upstream tests only)")


_ALGO = re.compile(r"(CRL)?(QR)?DQN")


def upstream_name(name: str) -> str:
    """An item's name with the class under test written ``ALGO`` (``test_cnn__test_cnn[False-ALGO]``)."""
    head, bracket, params = name.partition("[")
    return head + bracket + _ALGO.sub("ALGO", params)


@pytest.hookimpl(tryfirst=True)  # before ``-m 'not slow'`` deselects
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    kept: list[pytest.Item] = []
    for item in items:
        path = Path(str(item.path))
        flavour = FLAVOURS.get(path.name) if path.parent == HERE else None
        if flavour is None:
            kept.append(item)
            continue
        package, kind = flavour
        # the upstream file's other algorithms (PPO, SAC, ...) are not part of the contract: left out
        # silently, as `pytest -k DQN` on SB3's tests leaves them out
        if SELECT[package] not in item.name.lower():
            continue
        if kind == "plain" or upstream_name(item.name) in HEAVY[package]:
            item.add_marker(pytest.mark.slow)
        kept.append(item)
    items[:] = kept
