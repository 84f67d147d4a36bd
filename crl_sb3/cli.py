"""The ``crl-sb3`` command line.

Subcommands:

* ``simulate``: run the reference policies through the env (Monte Carlo) and print the
  paper's metrics beside the exact expected values (the quickstart's main job);
* ``reference``: exact reference values per persona, safety rule on and off;
* ``calibration``: a persona's calibration figures;
* ``discover``: the causal pipeline (data, PC, LiNGAM, CATE table, prior) into a review folder;
* ``override``: apply a clinician-overrides file to a saved prior;
* ``train``: train a method (rl, dag, crl_static, crl_dynamic) on the tabular or DQN backend;
* ``reproduce``: the paper's experiments end to end, from data to report (resumable);
* ``policy``: the policy table of a trained model (state -> action), as JSON;
* ``chat``: the policy as a dialogue agent, in the terminal or in a simulated session.

The module imports without torch and without the causal, deploy and reproduce extras: the
commands import what needs them when they run (``COMMAND_EXTRAS`` names the extra to install).
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

from crl_sb3._io import atomic_write, json_kind, read_saved_model_data
from crl_sb3._outdir import (
    BOOKKEEPING,
    OutputError,
    check_output_dir,
    check_output_file,
    check_output_folder,
    folder_lock,
)
from crl_sb3.common.evaluation import evaluate
from crl_sb3.common.methods import METHODS, MODEL_METHODS, get_method
from crl_sb3.common.prior import Prior
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.deploy.prompt import DEFAULT_TRIGGER
from crl_sb3.deploy.types import BackendError
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.tensorboard import write_curves
from crl_sb3.envs.calibration import calibration_report, random_policy
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import PERSONAS, make_patient
from crl_sb3.envs.reference import (
    REFERENCE_POLICIES,
    dp_policy,
    easy_policy,
    reference_values,
    session_model,
    simulate,
    table_policy,
)
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.harness import make_model, resolve_prior, train


def _simulate(args: argparse.Namespace) -> int:
    model = session_model(args.persona, rule=not args.no_rule)
    solution = model.optimal()
    policies = {
        "random": (table_policy(random_policy()), model.evaluate(random_policy())),
        "easy": (table_policy(easy_policy()), model.evaluate(easy_policy())),
        "optimal": (dp_policy(solution), model.evaluate(model.policy_array(solution))),
    }
    rule = None if args.no_rule else GiveChoiceRule()
    rows = {}
    for name in REFERENCE_POLICIES:
        env = ReminiscenceTherapyEnv(persona=args.persona)
        policy, exact = policies[name]
        summary = simulate(env, policy, args.episodes, args.seed, rule).summary()
        summary["exact_return"] = exact.expected_return
        summary["exact_length"] = exact.expected_length
        rows[name] = summary
    if args.json:
        print(
            json.dumps(
                {"persona": args.persona, "rule": not args.no_rule, "seed": args.seed, "policies": rows}, indent=1
            )
        )
        return 0
    print(
        f"ReminiscenceTherapy-v0 | persona {args.persona} | GiveChoice rule {'off' if args.no_rule else 'on'} | "
        f"{args.episodes} episodes per policy, seed {args.seed}"
    )
    header = (
        f"{'policy':<8} {'mean return (±95%)':>20} {'exact':>8} {'>150':>6} {'<50':>6} "
        f"{'length':>7} {'exact':>6} {'>=40':>6} {'stops':>6}"
    )
    print(header)
    print("-" * len(header))
    for name, r in rows.items():
        half = 1.96 * r["std_return"] / math.sqrt(r["episodes"])
        print(
            f"{name:<8} {r['mean_return']:>11.1f} ± {half:<6.1f} {r['exact_return']:>8.1f} "
            f"{r['share_return_gt_150']:>6.1%} {r['share_return_lt_50']:>6.1%} {r['mean_length']:>7.1f} "
            f"{r['exact_length']:>6.1f} {r['share_length_ge_40']:>6.1%} {r['early_stop_rate']:>6.1%}"
        )
    print("\nrandom: uniform over actions 0-5; easy: always EasyPrompt; optimal: dynamic programming on the")
    print("augmented state (round, picture, streaks). 'exact' columns come from the tabular model.")
    return 0


def _reference(args: argparse.Namespace) -> int:
    personas = PERSONAS if args.persona == "all" else (args.persona,)
    out = {p: [vars(v) for v in reference_values(p)] for p in personas}
    if args.json:
        print(json.dumps(out, indent=1, default=float))
        return 0
    print(f"{'persona':<9} {'rule':<4} {'policy':<8} {'E[return]':>10} {'E[length]':>10} {'P(stop)':>8}")
    for persona, values in out.items():
        for v in values:
            print(
                f"{persona:<9} {'on' if v['rule'] else 'off':<4} {v['policy']:<8} {v['expected_return']:>10.1f} "
                f"{v['expected_length']:>10.1f} {v['p_stop']:>8.1%}"
            )
    return 0


def _calibration(args: argparse.Namespace) -> int:
    report = calibration_report(make_patient(args.persona))
    print(json.dumps(report.as_dict(), indent=1, default=float))
    return 0


def _discover(args: argparse.Namespace) -> int:
    from crl_sb3.causal.pipeline import OUTPUTS, run_discovery  # the causal extra

    # the folder checked and locked before any work, as reproduce does (run_discovery checks it again and
    # takes the same lock for its final write: it shares this one): a second discover on it is refused now
    folder = check_output_dir(
        args.out, "discover", force=args.force, inputs=(args.data, args.overrides), outputs=OUTPUTS
    )
    created = not folder.root.exists()
    args.on_interrupt = (
        f"nothing was written to {args.out} (discover writes its files only at the end): rerun the command"
    )
    try:
        with folder_lock(folder.root, "discover", reentrant=True):
            summary = _run_discovery(args, run_discovery)
    except BaseException:
        if created:  # the folder the lock created, holding nothing but the lock: removed again
            _remove_if_only_bookkeeping(folder.root)
        raise
    print(f"review folder written to {args.out}: open {args.out}/report.md")
    for name, score in summary["scores"].items():
        print(f"  {name}: recall {score['recall']:.2f}, precision {score['precision']:.2f}, SHD {score['shd']}")
    print(f"  {summary['masked_cells']} masked CATE cells; timings (s): {summary['timings_s']}")
    return 0


def _remove_if_only_bookkeeping(root: Path) -> None:
    """Remove ``root`` if it holds nothing but crl-sb3's lock files (a run that created it and failed).

    :param root: the folder.
    """
    with contextlib.suppress(OSError):
        if all(e.name in BOOKKEEPING for e in root.iterdir()):
            for e in root.iterdir():
                e.unlink()
            root.rmdir()


def _run_discovery(args: argparse.Namespace, run_discovery: Any) -> dict[str, Any]:
    """``run_discovery`` with the command's arguments."""
    summary: dict[str, Any] = run_discovery(
        args.out,
        persona=args.persona,
        steps=args.steps,
        seed=args.seed,
        data=args.data,
        alpha=args.alpha,
        min_count=args.min_count,
        refute_simulations=args.refute_simulations,
        identify_with=args.graph,
        overrides=args.overrides,
        n_jobs=args.jobs,
        progress=not args.quiet,
        force=args.force,
    )
    return summary


def _override(args: argparse.Namespace) -> int:
    from crl_sb3.causal.prior import CausalPrior  # the causal extra

    target = args.out or args.world_model or args.prior
    args.on_interrupt = f"{target} is unchanged (it is replaced in one atomic step): rerun the command"
    if args.world_model is not None:
        return _override_world_model(args)
    if args.out:  # a new file: never one crl-sb3 did not write (replacing --prior itself is the default)
        check_output_file(args.out, _is_prior, args.force)
    prior = CausalPrior.load(args.prior).with_overrides(args.overrides)
    prior.save(args.out or args.prior)
    changed = dict(prior.overrides)
    print(f"{len(changed)} override(s) applied, written to {args.out or args.prior}: {changed}")
    return 0


def _override_world_model(args: argparse.Namespace) -> int:
    """``override --world-model``: a clinician's conditional distributions into a ``world_model.json``."""
    from crl_sb3.causal.world_model import CausalWorldModel

    if args.out:
        check_output_file(args.out, lambda p: _is_kind(p, "a causal world model"), args.force)
    model = CausalWorldModel.load(args.world_model)
    before = len(getattr(model, "overrides_", []))
    model.apply_overrides(args.overrides)
    model.save(args.out or args.world_model)
    changed = model.overrides_[before:]
    where = ", ".join(f"{o['variable']} when {o['when']}" for o in changed)
    print(f"{len(changed)} override(s) applied, written to {args.out or args.world_model}: {where}")
    return 0


def _is_kind(path: Path, kind: str) -> bool:
    """Whether ``path`` is one of the package's JSON files of ``kind`` (``"a causal prior"``, ...)."""
    try:
        return json_kind(json.loads(path.read_text(encoding="utf-8"))) == kind
    except (OSError, ValueError):
        return False


def _is_prior(path: Path) -> bool:
    return _is_kind(path, "a causal prior")


def _train(args: argparse.Namespace) -> int:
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
    engine = args.engine if args.engine != "auto" else ("numba" if args.backend == "tabular" else "sb3")
    if engine == "numba":
        if args.backend != "tabular":
            raise ValueError("the compiled engine runs the tabular backend; use --engine sb3 for DQN")
        if args.timesteps is not None:
            raise ValueError("the compiled engine counts epochs: use --epochs, or --engine sb3 for a step budget")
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


#: the named priors of ``train --prior`` (anything else is a file)
PRIOR_KEYWORDS = ("discover", "world_model", "oracle")
#: the named world models of ``train --world-model`` (anything else is a file)
WORLD_MODEL_KEYWORDS = ("discover", "unfactored")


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


def _save_model(model: Any, path: str, args: argparse.Namespace) -> None:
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


def _dyna_world_model(args: argparse.Namespace) -> Any:
    """``--world-model``: what Dyna refits (``"unfactored"``, a ``world_model.json``, or PC's graph learned now)."""
    spec = args.world_model
    if spec == "unfactored":
        return spec
    if spec == "discover":
        from crl_sb3.harness import learned_world_model  # the causal extra

        print("learning the world model's graph (20,000 random-policy steps, PC) ...", file=sys.stderr)
        return learned_world_model(args.persona, seed=args.seed)
    from crl_sb3.causal.world_model import CausalWorldModel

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

        cls: Any = QLearning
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


def _reproduce(args: argparse.Namespace) -> int:
    # the reproduce extra (pydantic, yaml, and the sb3, causal and engine extras)
    from crl_sb3.reproduce.config import load_config
    from crl_sb3.reproduce.driver import reproduce

    cfg = load_config(args.config)  # every value checked before any work starts
    if args.dqn_engine is not None and cfg.dqn is not None:
        cfg = cfg.with_dqn_engine(args.dqn_engine)  # re-validated; the DQN units' fingerprint follows
    out = Path(args.out or f"results/{cfg.name}")
    args.on_interrupt = (
        f"the finished units are kept in {out}: rerun the same command to resume (the finished units are skipped)"
    )
    summary = reproduce(
        cfg, out, executor=args.executor, workers=args.workers, progress=not args.quiet, force=args.force
    )
    verdicts = [c["verdict"] for c in summary["claims"]]
    print(
        f"{cfg.name}: {len(verdicts)} claims -- {verdicts.count('reproduced')} reproduced, "
        f"{verdicts.count('partly reproduced')} partly, {verdicts.count('not reproduced')} not reproduced "
        f"({summary['timings_s']['total']:.0f} s)"
    )
    for c in summary["claims"]:
        print(f"  [{c['verdict']:>17}] {c['title']}")
    print(f"report:      {out / 'report.md'}")
    print(f"figures:     {out / 'figures'}/ ({len(summary['figures'])} files, PNG and SVG)")
    print(f"statistics:  {out / 'stats'}/")
    if cfg.tensorboard:
        print(f"TensorBoard: tensorboard --logdir {out / 'tensorboard'}")
    return 0


def _policy_table(args: argparse.Namespace) -> object:
    """``--policy``: a policy-table JSON, a saved QLearning/CRLDQN ``.zip``, or ``train`` (CRL-Dynamic
    on the compiled engine with the oracle prior, the paper's protocol)."""
    if args.policy != "train":
        if getattr(args, "persona_given", False):
            raise ValueError(
                f"--persona {args.persona} applies to --policy train (the patient it trains on); "
                f"--policy {args.policy} is used as it was saved: leave --persona out"
            )
        return PolicyTable.load(args.policy)
    print(
        f"training CRL-Dynamic on the engine (1,500 epochs, seed {args.seed}) for the policy table ...", file=sys.stderr
    )
    prior = resolve_prior("oracle", args.persona, args.seed)
    spec = RunSpec("crl_dynamic", seed=args.seed, prior=prior, persona=args.persona, eval_episodes=0)
    q = run([spec]).q_tables[0]
    return PolicyTable.from_q_table(
        q, source=f"crl_dynamic (engine, seed {args.seed})", method="crl_dynamic", patient=args.persona
    )


def _is_policy_table(path: Path) -> bool:
    return _is_kind(path, "a policy table")


def _policy(args: argparse.Namespace) -> int:
    check_output_file(args.out, _is_policy_table, args.force)  # before any training
    args.persona_given = args.persona is not None
    args.persona = args.persona or "default"
    if args.policy == "train":
        make_patient(args.persona)  # before the training
    args.on_interrupt = f"{args.out} was not written: rerun the command"
    table: Any = _policy_table(args)
    table.save(args.out)
    for state, action in table.actions.items():
        print(f"  {state:<11} -> {action}{'' if table.reachable[state] else '   (never reached)'}")
    print(f"policy table: {args.out}")
    return 0


def _chat(args: argparse.Namespace) -> int:
    # the deploy extra (vaderSentiment, rapidfuzz, pydantic; the openai SDK for --backend openai)
    from crl_sb3.deploy.agent import DialogueAgent
    from crl_sb3.deploy.session import interactive_session, simulate_session

    # --out is checked before any work (a folder crl-sb3 did not write is refused without --force), and
    # claimed (created, marked as a chat folder) only once the policy and backend are ready, so a bad
    # --policy leaves nothing behind; each session then writes only in a new session-... folder of its own
    # (prepare_output_dir, split in two)
    output = check_output_dir(args.out, "chat", force=args.force)
    table: Any = _policy_table(args)
    if args.backend == "offline":
        from crl_sb3.deploy.offline import OfflineBackend  # the deploy extra

        backend: Any = OfflineBackend(table, DEFAULT_TRIGGER, seed=args.seed)
    else:
        from crl_sb3.deploy.backends import OpenAIChatBackend  # the deploy extra

        if not args.base_url or not args.model:
            raise ValueError("--backend openai needs --base-url and --model")
        backend = OpenAIChatBackend(
            args.base_url, args.model, api_key_env=args.api_key_env or None, timeout=args.timeout
        )
    agent = DialogueAgent(table, backend, mode=args.mode, trigger=DEFAULT_TRIGGER, seed=args.seed)
    out = output.claim().root
    folders: list[Path] = []  # the session's own folder, once it exists: every message below names it

    def started(folder: Path) -> None:
        folders.append(folder)
        if not args.simulate:  # a person at the terminal is told at once where the words go
            print(f"session folder: {folder}")

    try:
        if args.simulate:
            summary = simulate_session(
                agent, out, persona=args.persona, seed=args.seed, max_turns=args.turns, on_folder=started
            )
            print(Path(summary["folder"], "transcript.md").read_text(encoding="utf-8"))
        else:
            summary = interactive_session(agent, out, on_folder=started)
    except KeyboardInterrupt:  # Ctrl-C: the session wrote its three files; say where, exit as interrupted
        where = f"; the transcript so far is in {folders[0]}" if folders else ""
        print(f"crl-sb3: interrupted{where}", file=sys.stderr)
        return 130
    except Exception:
        if folders:
            print(f"crl-sb3: the session stopped; its transcript so far is in {folders[0]}", file=sys.stderr)
        raise
    folder = Path(summary["folder"])
    rate = summary["consistency_rate"]
    print(
        f"{summary['turns']} turns; consistent with the table: "
        f"{'n/a' if rate is None else f'{rate:.0%}'}; GiveChoice overrides {summary['give_choice_overrides']}; "
        f"fallbacks {summary['fallbacks']}"
    )
    print(f"transcript: {folder / 'transcript.md'} (and transcript.jsonl, summary.json in {folder})")
    return 0


#: ``--force`` of the commands that write a folder (docs/outputs.md)
FORCE_HELP = "write into a non-empty folder crl-sb3 did not write (its files are never deleted or overwritten)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and tests)."""
    parser = argparse.ArgumentParser(prog="crl-sb3", description="Causal RL for reminiscence therapy.")
    sub = parser.add_subparsers(dest="command", required=True)

    def persona_arg(
        p: argparse.ArgumentParser, extra: tuple[str, ...] = (), default: str | None = "default", what: str = ""
    ) -> None:
        p.add_argument(
            "--persona",
            default=default,
            help=f"{what}persona name ({', '.join(PERSONAS + extra)}) or a table file (.json/.npz)",
        )

    sim = sub.add_parser("simulate", help="run the reference policies through the env")
    persona_arg(sim)
    sim.add_argument("--episodes", type=int, default=1000, help="episodes per policy (default 1000)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--no-rule", action="store_true", help="turn the GiveChoice safety rule off")
    sim.add_argument("--json", action="store_true", help="print JSON")
    sim.set_defaults(func=_simulate)

    ref = sub.add_parser("reference", help="exact reference values, rule on and off")
    persona_arg(ref, ("all",))
    ref.add_argument("--json", action="store_true")
    ref.set_defaults(func=_reference)

    cal = sub.add_parser("calibration", help="calibration figures of a persona")
    persona_arg(cal)
    cal.set_defaults(func=_calibration)

    disc = sub.add_parser("discover", help="causal pipeline: data, graphs, CATE table, prior, review folder")
    persona_arg(disc)
    disc.add_argument("--out", default="results/discover", help="review folder (default results/discover)")
    disc.add_argument("--steps", type=int, default=20_000, help="transitions to collect (default 20000)")
    disc.add_argument("--seed", type=int, default=0)
    disc.add_argument("--data", default=None, help="use this dataset (.parquet/.csv) instead of collecting")
    disc.add_argument("--alpha", type=float, default=0.01, help="PC significance level (default 0.01)")
    disc.add_argument("--min-count", type=int, default=15, help="smallest CATE cell that gets an estimate")
    disc.add_argument("--refute-simulations", type=int, default=5, help="per refuter and action; 0 skips them")
    disc.add_argument("--graph", choices=("pc", "lingam"), default="pc", help="graph DoWhy identifies on")
    disc.add_argument("--overrides", default=None, help="clinician overrides JSON applied to the prior")
    disc.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel jobs for the refuters")
    disc.add_argument("--quiet", action="store_true", help="no progress bar")
    disc.add_argument("--force", action="store_true", help=FORCE_HELP)
    disc.set_defaults(func=_discover)

    ovr = sub.add_parser("override", help="apply clinician overrides to a prior or a world model")
    target = ovr.add_mutually_exclusive_group(required=True)
    target.add_argument("--prior", help="prior.json to update")
    target.add_argument("--world-model", help="world_model.json to update (the discover folder's)")
    ovr.add_argument(
        "--overrides",
        required=True,
        help='JSON file such as {"NR_Neg_Yes": "Comfort"} (a prior) or '
        '{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.4, 0.6]}]} (a world model)',
    )
    ovr.add_argument("--out", default=None, help="write here instead of replacing the file")
    ovr.add_argument("--force", action="store_true", help="replace an --out file crl-sb3 did not write")
    ovr.set_defaults(func=_override)

    trn = sub.add_parser("train", help="train a CRL method on the tabular or DQN backend")
    trn.add_argument("--method", choices=list(METHODS), default="crl_dynamic")
    trn.add_argument("--backend", choices=("tabular", "dqn"), default="tabular")
    persona_arg(trn)
    budget = trn.add_mutually_exclusive_group()
    budget.add_argument("--timesteps", type=int, default=None, help="step budget (SB3 path; default 100000)")
    budget.add_argument("--epochs", type=int, default=None, help="episode budget in epochs (engine default: 1500)")
    trn.add_argument(
        "--engine",
        choices=("auto", "numba", "sb3"),
        default="auto",
        help="tabular runs use the compiled engine by default; sb3 = the reference path",
    )
    trn.add_argument("--episodes-per-epoch", type=int, default=30)
    trn.add_argument(
        "--prior",
        default=None,
        help="'discover' (run the causal pipeline: the one-step CATE prior; the default of the paper's methods), "
        "'world_model' (fit the causal world model: its planned prior; the default of model and crl_model), "
        "'oracle' (the tabular model's best action), or a prior.json or world_model.json",
    )
    trn.add_argument(
        "--world-model",
        default="discover",
        help="dyna: what it refits every epoch -- 'discover' (PC's graph, learned now), 'unfactored' "
        "(classic Dyna-Q), or a world_model.json (its graph and smoothing)",
    )
    trn.add_argument("--seed", type=int, default=0)
    trn.add_argument("--tensorboard-log", default=None, help="TensorBoard log folder, e.g. runs/")
    trn.add_argument("--eval-freq", type=int, default=10_000, help="steps between two-mode evaluations")
    trn.add_argument("--eval-episodes", type=int, default=30)
    trn.add_argument("--save", default=None, help="save the trained model (.zip)")
    trn.add_argument("--force", action="store_true", help="replace a --save file crl-sb3 did not write")
    trn.set_defaults(func=_train)

    rep = sub.add_parser("reproduce", help="the paper's experiments end to end: data to report (resumable)")
    rep.add_argument(
        "--config",
        default="quick",
        help="a YAML config, or a built-in one: 'quick' (minutes) or 'paper' (the full protocol)",
    )
    rep.add_argument("--out", default=None, help="output folder (default results/<config name>); reruns resume")
    rep.add_argument(
        "--executor",
        choices=("local", "ray"),
        default=None,
        help="where DQN runs and the sweep run (default: the config's, local processes)",
    )
    rep.add_argument("--workers", type=int, default=None, help="worker processes / Ray CPUs (default: the config's)")
    rep.add_argument(
        "--dqn-engine",
        choices=("batched", "sb3"),
        default=None,
        help="the DQN track on the batched engine (all runs in lockstep) or through SB3's DQN, one run per "
        "worker (the reference path); default: the config's dqn.engine (batched)",
    )
    rep.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    rep.add_argument("--force", action="store_true", help=FORCE_HELP)
    rep.set_defaults(func=_reproduce)

    def policy_arg(p: argparse.ArgumentParser, persona_default: str | None = "default", persona_what: str = "") -> None:
        p.add_argument(
            "--policy",
            default="train",
            help="a policy-table JSON, a saved QLearning/CRLDQN .zip, or 'train' (CRL-Dynamic)",
        )
        persona_arg(p, default=persona_default, what=persona_what)
        p.add_argument("--seed", type=int, default=0)

    pol = sub.add_parser("policy", help="the policy table of a trained model (state -> action), as JSON")
    # --persona: the patient --policy train trains on (default: default); refused with a policy file
    policy_arg(
        pol, persona_default=None, persona_what="--policy train only: the patient it trains on (default: default); "
    )
    pol.add_argument("--out", default="results/policy.json")
    pol.add_argument("--force", action="store_true", help="replace an --out file crl-sb3 did not write")
    pol.set_defaults(func=_policy)

    chat = sub.add_parser("chat", help="the policy as a dialogue agent: in the terminal, or a simulated session")
    policy_arg(chat)
    chat.add_argument(
        "--mode",
        choices=("prompt_embedded", "code_enforced"),
        default="prompt_embedded",
        help="prompt_embedded: the LLM follows the policy in its prompt (the paper's); "
        "code_enforced: code picks the action, the LLM only speaks",
    )
    chat.add_argument(
        "--backend",
        choices=("offline", "openai"),
        default="offline",
        help="offline (templates, no network) or any OpenAI-compatible endpoint",
    )
    chat.add_argument("--base-url", default=None, help="e.g. http://127.0.0.1:8080/v1 or https://api.openai.com/v1")
    chat.add_argument("--model", default=None, help="the endpoint's model name")
    chat.add_argument(
        "--api-key-env",
        default="OPENAI_API_KEY",
        help="environment variable holding the key ('' for a key-less local server)",
    )
    chat.add_argument("--timeout", type=float, default=30.0, help="seconds per request")
    chat.add_argument("--simulate", action="store_true", help="the env's patient model plays the patient")
    chat.add_argument("--turns", type=int, default=50, help="most turns of a simulated session")
    chat.add_argument(
        "--out",
        default="results/chat",
        help="the folder of the sessions: each session writes a new session-YYYYmmdd-HHMMSS-NNN "
        "folder in it (default results/chat)",
    )
    chat.add_argument("--force", action="store_true", help=FORCE_HELP)
    chat.set_defaults(func=_chat)
    return parser


#: the extra that brings what each command imports beyond the core
COMMAND_EXTRAS = {
    "discover": "causal",
    "override": "causal",
    "train": "sb3,engine,causal",
    "reproduce": "reproduce",
    "policy": "deploy,engine",
    "chat": "deploy,engine",
    "calibration": "calibrate",
}


#: the largest value of each size flag: far above any real budget, low enough that a typo is refused
SIZE_BOUNDS = {
    "steps": 10_000_000,  # discover: the dataset is held in memory
    "timesteps": 1_000_000_000,
    "epochs": 1_000_000,  # the engine holds every epoch's evaluation
    "episodes": 10_000_000,
    "episodes_per_epoch": 1_000_000,
    "eval_episodes": 1_000_000,
    "turns": 100_000,
}


#: what Ctrl-C says before a command has said more (each command sets ``args.on_interrupt`` as it goes)
INTERRUPTED = {"train": "nothing was saved: rerun the command (a training run does not resume)"}


def _cut(message: str, limit: int = 2000) -> str:
    """Each line of ``message`` cut to ``limit`` characters (a value echoed back may be megabytes).

    :param message: the error message.
    :param limit: the most characters per line.
    """
    return "\n".join(
        line if len(line) <= limit else f"{line[: limit - 40]}... ({len(line):,} characters)"
        for line in message.split("\n")
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``crl-sb3``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "episodes", 1) < 1:
        parser.error("--episodes must be at least 1")
    for name in (
        "steps",
        "timesteps",
        "epochs",
        "episodes_per_epoch",
        "eval_freq",
        "eval_episodes",
        "workers",
        "turns",
    ):
        value = getattr(args, name, None)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    # upper bounds: a typo (10**12) is refused now, not by a MemoryError after the first stage
    for name, most in SIZE_BOUNDS.items():
        value = getattr(args, name, None)
        if value is not None and value > most:
            parser.error(f"--{name.replace('_', '-')} must be at most {most:,}, got {value:,}")
    # the other numeric flags, checked here too: a bad value must not surface deep inside a run
    for name, least in (("seed", 0), ("refute_simulations", 0), ("min_count", 1), ("jobs", 1)):
        value = getattr(args, name, None)
        if value is not None and value < least:
            parser.error(f"--{name.replace('_', '-')} must be at least {least}, got {value}")
    if getattr(args, "seed", 0) > 2**32 - 1:  # numpy's legacy seeding (SB3) takes 32 bits
        parser.error(f"--seed must be at most {2**32 - 1}, got {args.seed}")
    alpha = getattr(args, "alpha", None)
    if alpha is not None and not 0.0 < alpha < 1.0:  # NaN fails this too
        parser.error(f"--alpha must be in (0, 1), got {alpha}")
    timeout = getattr(args, "timeout", None)
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        parser.error(f"--timeout must be a finite number of seconds > 0, got {timeout}")
    # combinations the commands refuse only after their first stage (a prior, a policy) has run:
    # the same message and rc, before that work
    refused = None
    if args.command == "train" and args.engine == "numba" and args.backend != "tabular":
        refused = "the compiled engine runs the tabular backend; use --engine sb3 for DQN"
    elif args.command == "train" and args.engine != "sb3" and args.backend == "tabular" and args.timesteps is not None:
        # --engine auto picks the compiled engine for tabular runs, as _train does
        refused = "the compiled engine counts epochs: use --epochs, or --engine sb3 for a step budget"
    elif args.command == "chat" and args.backend == "openai" and not (args.base_url and args.model):
        refused = "--backend openai needs --base-url and --model"
    if refused is not None:
        print(f"crl-sb3: error: {refused}", file=sys.stderr)
        return 2
    try:
        return int(args.func(args))
    except KeyboardInterrupt:  # Ctrl-C (chat says its own): what was kept and how to go on, one line
        what = getattr(args, "on_interrupt", INTERRUPTED.get(args.command, "nothing was written"))
        print(f"crl-sb3: interrupted; {what}", file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:  # an optional dependency of this command is missing
        package = (exc.name or "a package").split(".")[0]
        extra = "ray" if package == "ray" else COMMAND_EXTRAS.get(args.command, "dev")
        print(
            f"crl-sb3: error: `crl-sb3 {args.command}` needs {package!r}, which is not installed: "
            f"pip install 'crl-sb3[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except (ValueError, FileNotFoundError) as exc:  # our errors are ValueError subclasses
        print(f"crl-sb3: error: {_cut(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the loaders did not anticipate (a file where a folder goes, permissions)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"crl-sb3: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        if not isinstance(exc, BackendError):
            raise
        print(f"crl-sb3: error: the chat backend failed: {exc} (the transcript so far is kept)", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
