from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from crl_sb3.reproduce.config import resolve_config_path


def quick_doc() -> dict[str, Any]:
    return yaml.safe_load(resolve_config_path("quick").read_text())


def tiny_doc() -> dict[str, Any]:
    """The quick config cut down to seconds: for the resume and executor tests."""
    doc = copy.deepcopy(quick_doc())
    doc["name"] = "tiny"
    doc["figures"] = False  # the quick-config test draws them
    doc["causal"].update(steps=3000, refute_simulations=0)
    doc["tabular"].update(seeds=4, epochs=40)
    doc["evaluation"].update(episodes_per_epoch=5, final_episodes=20)
    doc["statistics"].update(bootstrap_reps=200, early_epochs=10, final_epochs=10, verdict_seeds=[2])
    doc["evaluation"].update(exact_share_seeds=1)
    doc["ablations"].update(seeds=2, priors=["random"], rule_off=False, transfer=["mild"])
    doc["ensemble"].update(enabled=False)
    doc["replications"].update(seeds=2)  # two discoveries: the stage and its resume, in seconds
    doc["dqn"].update(
        seeds=1,
        epochs=2,
        episodes_per_epoch=3,
        eval_episodes=2,
        final_episodes=3,
        hyperparameters={"learning_starts": 50},
    )
    doc["sweep"].update(seeds=3, epochs=20, factors={"lambda_stop": [-100.0], "dynamic_end": [[0.9, 0.0]]})
    return doc


@pytest.fixture
def tiny_config(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_doc(), sort_keys=False))
    return path
