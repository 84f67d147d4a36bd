#!/usr/bin/env bash
# Build the wheel and sdist, install the wheel into a fresh virtual environment, and exercise
# the CLI and gym.make from the installed package (run from outside the source tree, so the
# repository's crl_sb3/ folder cannot shadow it).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="${1:-$ROOT/.venv/bin/python}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
"$PY" -m build --outdir "$WORK/dist" "$ROOT" > "$WORK/build.log" 2>&1 || { cat "$WORK/build.log"; exit 1; }
ls "$WORK"/dist/crl_sb3-*.tar.gz "$WORK"/dist/crl_sb3-*-py3-none-any.whl
python3 -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet "$WORK"/dist/crl_sb3-*-py3-none-any.whl
cd "$WORK"
"$WORK/venv/bin/python" - <<'PY'
import pathlib

import gymnasium as gym

import crl_sb3

where = pathlib.Path(crl_sb3.__file__).resolve()
assert "site-packages" in where.parts, f"imported from {where}, not from the installed wheel"
env = gym.make("crl_sb3:ReminiscenceTherapy-v0")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(4)
assert info["state"] and isinstance(reward, float)
from importlib import resources  # the experiment configs ship in the wheel

configs = resources.files("crl_sb3.reproduce") / "configs"
assert (configs / "quick.yaml").is_file() and (configs / "paper.yaml").is_file()
# and the RL Zoo's hyperparameter files (read through crl_sb3: crl_sb3.zoo needs the zoo extra)
zoo = resources.files("crl_sb3") / "zoo" / "hyperparams"
for algo in ("dqn", "qrdqn", "crl_dqn", "crl_qrdqn", "qlearning"):
    text = (zoo / f"{algo}.yml").read_text()
    assert "ReminiscenceTherapy-v0:" in text, f"{algo}.yml has no ReminiscenceTherapy-v0 entry"
print(f"installed wheel {crl_sb3.__version__} at {where.parent}: gym.make and step OK")
PY
"$WORK/venv/bin/crl-sb3" simulate --episodes 50
# to a file, then its head: a pipe into head closes early, and pipefail would fail on the writer
"$WORK/venv/bin/crl-sb3" reference --persona default > "$WORK/reference.txt"
head -5 "$WORK/reference.txt"
# the simulator ensemble's fits ship in the wheel as personas
"$WORK/venv/bin/python" -c "import gymnasium as gym, crl_sb3; env = gym.make('ReminiscenceTherapy-v0', persona='fit-01'); env.reset(seed=0); print('fit-01 loads')"
echo "wheel install check passed"
