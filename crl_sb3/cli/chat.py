"""``crl-sb3 chat``: the policy as a dialogue agent, in the terminal or in a simulated session."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from crl_sb3._outdir import check_output_dir
from crl_sb3.cli import arg_types
from crl_sb3.cli.options import add_force, add_policy, policy_table
from crl_sb3.deploy.prompt import DEFAULT_TRIGGER

if TYPE_CHECKING:
    from crl_sb3.deploy.dialogue import ChatBackend


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``chat``.

    :param subparsers: the ``crl-sb3`` subcommands.
    """
    p = subparsers.add_parser("chat", help="the policy as a dialogue agent: in the terminal, or a simulated session")
    add_policy(p)
    p.add_argument(
        "--mode",
        choices=("prompt_embedded", "code_enforced"),
        default="prompt_embedded",
        help="prompt_embedded: the LLM follows the policy in its prompt (the paper's); "
        "code_enforced: code picks the action, the LLM only speaks",
    )
    p.add_argument(
        "--backend",
        choices=("offline", "openai"),
        default="offline",
        help="offline (templates, no network) or any OpenAI-compatible endpoint",
    )
    p.add_argument("--base-url", default=None, help="e.g. http://127.0.0.1:8080/v1 or https://api.openai.com/v1")
    p.add_argument("--model", default=None, help="the endpoint's model name")
    p.add_argument(
        "--api-key-env",
        default="OPENAI_API_KEY",
        help="environment variable holding the key ('' for a key-less local server)",
    )
    p.add_argument("--timeout", type=arg_types.seconds, default=30.0, help="seconds per request")
    p.add_argument("--simulate", action="store_true", help="the env's patient model plays the patient")
    p.add_argument("--turns", type=arg_types.count(100_000), default=50, help="most turns of a simulated session")
    p.add_argument(
        "--out",
        default="results/chat",
        help="the folder of the sessions: each session writes a new session-YYYYmmdd-HHMMSS-NNN folder in it",
    )
    add_force(p)
    p.set_defaults(func=handle)


def handle(args: argparse.Namespace) -> int:
    """Run ``chat``.

    :param args: the parsed arguments.
    :return: the exit code.
    """
    if args.backend == "openai" and not (args.base_url and args.model):  # before the policy's training
        raise ValueError("--backend openai needs --base-url and --model")
    # the deploy extra (vaderSentiment, rapidfuzz, pydantic; the openai SDK for --backend openai)
    from crl_sb3.deploy.agent import DialogueAgent
    from crl_sb3.deploy.conversation import interactive_session, simulate_session

    # --out is checked before any work (a folder crl-sb3 did not write is refused without --force), and
    # claimed (created, marked as a chat folder) only once the policy and backend are ready, so a bad
    # --policy leaves nothing behind; each session then writes only in a new session-... folder of its own
    # (prepare_output_dir, split in two)
    output = check_output_dir(args.out, "chat", force=args.force)
    table = policy_table(args)
    backend: ChatBackend
    if args.backend == "offline":
        from crl_sb3.deploy.offline import OfflineBackend  # the deploy extra

        backend = OfflineBackend(table, DEFAULT_TRIGGER, seed=args.seed)
    else:
        from crl_sb3.deploy.backends import OpenAIChatBackend  # the deploy extra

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
