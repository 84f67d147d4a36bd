"""``crl-sb3 train``: a method (rl, dag, crl_static, crl_dynamic, the planning methods) on the tabular
or DQN backend, through SB3 or the compiled engine."""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium as gym

from crl_sb3._io import atomic_write, read_saved_model_data
from crl_sb3._outdir import OutputError, check_output_file, check_output_folder
from crl_sb3.cli import arg_types
from crl_sb3.cli.options import add_force, add_persona, add_seed
from crl_sb3.common.evaluation import evaluate
from crl_sb3.common.methods import METHODS, MODEL_METHODS, get_method
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.tensorboard import write_curves
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import make_patient
from crl_sb3.harness import make_model, train
from crl_sb3.priors import Prior, resolve_prior

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

    from crl_sb3.world_model import CausalWorldModel

#: the named priors of ``train --prior`` (anything else is a file)
PRIOR_KEYWORDS = ("discover", "world_model", "oracle")
#: the named world models of ``train --world-model`` (anything else is a file)
WORLD_MODEL_KEYWORDS = ("discover", "unfactored")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``train``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("train", help="train a CRL method on the tabular or DQN backend")
    p.add_argument("--method", choices=list(METHODS), default="crl_dynamic", help="the method")
    p.add_argument("--backend", choices=("tabular", "dqn"), default="tabular", help="the learner")
    add_persona(p)
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--timesteps", type=arg_types.count(1_000_000_000), default=None, help="step budget (SB3 path; default 100000)"
    )
    # the engine holds every epoch's evaluation
    budget.add_argument(
        "--epochs",
        type=arg_types.count(1_000_000),
        default=None,
        help="episode budget in epochs (engine default: 1500)",
    )
    p.add_argument(
        "--engine",
        choices=("auto", "numba", "sb3"),
        default="auto",
        help="tabular runs use the compiled engine by default; sb3 = the reference path",
    )
    p.add_argument("--episodes-per-epoch", type=arg_types.count(1_000_000), default=30, help="episodes in one epoch")
    p.add_argument(
        "--prior",
        default=None,
        help="'discover' (run the causal pipeline: the one-step CATE prior; the default of the paper's methods), "
        "'world_model' (fit the causal world model: its planned prior; the default of model and crl_model), "
        "'oracle' (the tabular model's best action), or a prior.json or world_model.json",
    )
    p.add_argument(
        "--world-model",
        default="discover",
        help="dyna: what it refits every epoch -- 'discover' (PC's graph, learned now), 'unfactored' "
        "(classic Dyna-Q), or a world_model.json (its graph and smoothing)",
    )
    add_seed(p)
    p.add_argument("--tensorboard-log", default=None, help="TensorBoard log folder, e.g. runs/")
    p.add_argument(
        "--eval-freq", type=arg_types.int_at_least(1), default=10_000, help="steps between two-mode evaluations"
    )
    p.add_argument(
        "--eval-episodes", type=arg_types.count(1_000_000), default=30, help="episodes of each two-mode evaluation"
    )
    p.add_argument("--save", default=None, help="save the trained model (.zip)")
    add_force(p, "a --save file")
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``train``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    engine = _engine(args)  # a refused combination: before any import or work
    # the sb3 extra (torch), imported before any work as both backends need it
    from crl_sb3.common.callbacks import CRLCallback

    preset = get_method(args.method)
    # every path and name checked before the training (and the prior's discovery) it would otherwise come after
    if args.save:
        args.save = str(_model_path(args.save, args.force))
    if args.tensorboard_log:
        check_output_folder(args.tensorboard_log, "--tensorboard-log")
    make_patient(args.persona)  # an unknown persona or a bad table file: now, not after the prior
    if preset.needs_prior and args.prior is not None:
        _check_spec("--prior", args.prior, PRIOR_KEYWORDS, "a prior.json or world_model.json")
    if preset.planning_steps:
        _check_spec("--world-model", args.world_model, WORLD_MODEL_KEYWORDS, "a world_model.json")
    kept = f"; the TensorBoard curves so far, if any, are in {args.tensorboard_log}" if args.tensorboard_log else ""
    what = f"nothing was saved (--save {args.save} is written when training ends)" if args.save else "nothing was saved"
    args.on_interrupt = f"{what}{kept}: rerun the command (a training run does not resume)"
    prior: Prior = None
    if preset.needs_prior:
        if args.prior is None:  # the planning methods follow the world model's plan, the paper's the CATE prior
            args.prior = "world_model" if args.method in MODEL_METHODS else "discover"
        if args.prior == "discover":
            print("learning the causal prior (20,000 random-policy steps, PC, CATE) ...", file=sys.stderr)
        elif args.prior == "world_model":
            print("fitting the causal world model (20,000 random-policy steps, PC) ...", file=sys.stderr)
        prior = resolve_prior(args.prior, args.persona, args.seed)
    args.world_model_spec = _dyna_world_model(args) if preset.planning_steps else None
    if engine == "numba":
        return _train_engine(args, prior)
    env = gym.make("ReminiscenceTherapy-v0", persona=args.persona)
    extra = {} if args.world_model_spec is None else {"world_model": args.world_model_spec}
    model = make_model(
        args.method, args.backend, env, prior=prior, seed=args.seed, tensorboard_log=args.tensorboard_log, **extra
    )
    callback = CRLCallback(
        gym.make("ReminiscenceTherapy-v0", persona=args.persona),
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        seed=args.seed,
    )
    if args.epochs is not None:
        train(model, episodes=args.epochs * args.episodes_per_epoch, callback=callback)
    else:
        train(model, timesteps=args.timesteps or 100_000, callback=callback)
    if args.save:
        _save_model(model, args.save, args)
    eval_env = gym.make("ReminiscenceTherapy-v0", persona=args.persona)
    for mode in ("rl_only", "strategy"):
        m = evaluate(model, eval_env, 100, mode=mode, seed=args.seed + 1).metrics
        print(f"{args.method} ({args.backend}), {mode:<8}: {_metrics_line(m)}")
    if args.tensorboard_log:
        print(f"TensorBoard: tensorboard --logdir {args.tensorboard_log}")
    return 0


def _engine(args: argparse.Namespace) -> str:
    """The engine the run uses (``--engine auto``: the compiled one for tabular runs), after refusing the
    combinations it cannot run.

    :param args: the parsed arguments.
    :return: ``"numba"`` or ``"sb3"``.
    :raises ValueError: for the compiled engine on the DQN backend or with a step budget.
    """
    engine: str = args.engine if args.engine != "auto" else ("numba" if args.backend == "tabular" else "sb3")
    if engine == "numba" and args.backend != "tabular":
        raise ValueError("the compiled engine runs the tabular backend; use --engine sb3 for DQN")
    if engine == "numba" and args.timesteps is not None:
        raise ValueError("the compiled engine counts epochs: use --epochs, or --engine sb3 for a step budget")
    return engine


def _check_spec(flag: str, value: str, keywords: tuple[str, ...], files: str) -> None:
    """Refuse a ``flag`` value that is neither one of ``keywords`` nor a path (a bare word such as the
    typo ``oracel``), listing the keywords and the closest one.

    :param flag: the flag, for the message.
    :param value: what the user gave.
    :param keywords: the names the flag takes.
    :param files: what a file given to the flag is.
    """
    path = Path(value).expanduser()
    if value in keywords or path.exists() or path.suffix or len(path.parts) > 1:
        return  # a file (a missing one is named by its loader)
    close = difflib.get_close_matches(value, keywords, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(f"{flag} {value!r}: not one of {list(keywords)}{hint}, and no such file ({files})")


def _model_path(path: str, force: bool) -> Path:
    """``--save``: where SB3 writes the model (it adds ``.zip`` to a name without a suffix), checked."""
    target = Path(path)
    if target.expanduser().is_dir():  # SB3 would write <folder>.zip beside it
        raise OutputError(
            f"--save {path}: is a folder (SB3 would write {path.rstrip('/')}.zip beside it); give a file name, "
            f"e.g. --save {Path(path) / 'model.zip'}"
        )
    if not target.suffix:
        target = target.with_name(target.name + ".zip")
    return check_output_file(target, _is_crl_model, force, what="--save")


def _is_crl_model(path: Path) -> bool:
    """Whether ``path`` is a model crl-sb3 saved (an SB3 zip of a CRL-routed algorithm)."""
    data = read_saved_model_data(path)
    return data is not None and "crl_method" in data


def _save_model(model: BaseAlgorithm, path: str, args: argparse.Namespace) -> None:
    """Save atomically: an interrupted save leaves the previous model file whole.

    :param model: the trained model.
    :param path: the checked ``--save`` path.
    :param args: the command's arguments (what an interruption after the save says).
    """
    atomic_write(path, model.save)
    print(f"model saved to {path}")
    args.on_interrupt = f"the model was saved to {path} (the evaluation after it was cut short)"


def _metrics_line(m: dict[str, float]) -> str:
    """The paper's metrics on one line."""
    return (
        f"mean return {m['mean_return']:7.1f} | >150 {m['share_return_gt_150']:.0%} | <50 "
        f"{m['share_return_lt_50']:.0%} | length {m['mean_length']:.1f} | >=40 {m['share_length_ge_40']:.0%} | "
        f"overrides {m['override_rate']:.1%}"
    )


def _dyna_world_model(args: argparse.Namespace) -> str | CausalWorldModel:
    """``--world-model``: what Dyna refits (``"unfactored"``, a ``world_model.json``, or PC's graph learned now)."""
    spec: str = args.world_model
    if spec == "unfactored":
        return spec
    if spec == "discover":
        from crl_sb3.world_model.learn import learned_world_model  # the causal extra

        print("learning the world model's graph (20,000 random-policy steps, PC) ...", file=sys.stderr)
        return learned_world_model(args.persona, seed=args.seed)
    from crl_sb3.world_model import CausalWorldModel

    return CausalWorldModel.load(spec)


def _train_engine(args: argparse.Namespace, prior: Prior) -> int:
    epochs = args.epochs or 1500
    extra = {} if args.world_model_spec is None else {"world_model": args.world_model_spec}
    spec = RunSpec(
        args.method,
        seed=args.seed,
        prior=prior,
        epochs=epochs,
        episodes_per_epoch=args.episodes_per_epoch,
        eval_episodes=args.eval_episodes,
        persona=args.persona,
        **extra,
    )
    result = run([spec])
    print(
        f"{args.method} (tabular, compiled engine): {epochs} epochs x {args.episodes_per_epoch} episodes, "
        f"{int(result.steps[0]):,} steps in {result.seconds:.1f} s"
    )
    tail = min(30, epochs)
    last = result.evaluation[0, -tail:].mean(axis=0)  # the last epochs
    for m, mode in enumerate(MODES):
        print(f"  {mode:<8} (mean of the last {tail} epochs): {_metrics_line(dict(zip(METRICS, last[m])))}")
    if args.tensorboard_log:
        from stable_baselines3.common.utils import get_latest_run_id  # the sb3 extra (torch)

        # a new run folder each time, as SB3 names them (<name>_1, <name>_2, ...): never appended to
        name = f"{args.method}_engine_seed{args.seed}"
        name = f"{name}_{get_latest_run_id(args.tensorboard_log, name) + 1}"
        path = write_curves(result, 0, args.tensorboard_log, name)
        print(f"TensorBoard: tensorboard --logdir {args.tensorboard_log}  ({path})")
    if args.save:
        from crl_sb3.qlearning import QLearning  # the sb3 extra (torch)

        cls: type[QLearning] = QLearning
        if args.world_model_spec is not None:  # the planning methods' learner (its model starts afresh)
            from crl_sb3.dyna import DynaQ

            cls, extra = DynaQ, {"world_model": args.world_model_spec}
        # the run is complete: a dynamic schedule is at its end weights for strategy-consistent use
        model = cls.from_q_table(
            result.q_tables[0],
            gym.make("ReminiscenceTherapy-v0", persona=args.persona),
            method=args.method,
            prior=prior,
            seed=args.seed,
            trained_episodes=epochs * args.episodes_per_epoch,
            **extra,
        )
        _save_model(model, args.save, args)
    return 0
