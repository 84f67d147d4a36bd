"""Output folders and files: crl-sb3 writes only where it may, and never deletes or overwrites what
it did not write.

A folder a command writes (``discover``, ``reproduce``, ``chat``) carries a manifest,
``.crl-sb3.json``, that says which command owns it and which entries were there before crl-sb3
was let in. The rules (docs/outputs.md):

* ``--out`` is checked before any work starts: an existing file, a path under a file, or a folder
  of another command is a one-line error.
* A new or empty folder is ours. A non-empty folder without our manifest is refused, unless the
  user passes ``--force``; then its entries are recorded as *foreign* and are never touched.
* An input of the run (``--data``, ``--overrides``, ...) is never overwritten, even with ``--force``.
* One run at a time per folder: [`folder_lock`][] takes an exclusive lock (released by the
  kernel if the process dies), and a second run is told who holds it. A command takes it when it
  starts, re-entrantly, so that the library call it runs (``run_discovery``, which takes it again at
  its final write) shares it.
* A path crl-sb3 cannot create or write (a read-only parent) is refused when it is checked, not
  when the first file is written.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import os
import socket
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crl_sb3._io import atomic_write_json, make_dirs
from crl_sb3.version import __version__

#: the manifest that marks a folder as written by crl-sb3
MANIFEST = ".crl-sb3.json"
LOCK = ".crl-sb3.lock"
#: who holds the lock (the lock file itself is truncated by each attempt to take it)
LOCK_OWNER = ".crl-sb3.lock-owner.json"
#: our own bookkeeping, never foreign and never listed as an output
BOOKKEEPING = frozenset({MANIFEST, LOCK, LOCK_OWNER})


class OutputError(ValueError):
    """An output path crl-sb3 may not write (a clear one-line message)."""


class FolderBusyError(OutputError):
    """Another run holds the output folder's lock."""


def _check_path(path: Path, what: str) -> None:
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{what} {path}: {parent} is a file, so no folder can be created under it")


def _check_writable(path: Path, what: str, given: str | os.PathLike[str]) -> None:
    """Refuse ``path`` (a folder or file to create, or an existing folder to write in) that this process
    cannot write: the existing folder itself, or the nearest existing parent that would hold it.

    :param path: the absolute path.
    :param what: how the path is named in errors (``--out``, ``--save``, ...).
    :param given: the path as the user gave it.
    """
    existing = path if path.is_dir() else next((p for p in path.parents if p.exists()), None)
    if existing is None:  # pragma: no cover - the root always exists
        return
    if not os.access(existing, os.W_OK | os.X_OK):
        where = "the folder" if existing == path else f"its parent {existing}"
        raise OutputError(
            f"{what} {given}: {where} is not writable (permission denied); choose a folder you can write, "
            "e.g. under your home folder"
        )


def check_output_folder(path: str | os.PathLike[str], what: str) -> Path:
    """Check a folder crl-sb3 writes into without owning it (``train --tensorboard-log``): not a file,
    not under a file, and writable; before any work. Writes nothing.

    :param path: the folder.
    :param what: how the path is named in errors.
    :raises OutputError: with a one-line message.
    """
    root = Path(os.path.abspath(Path(path).expanduser()))
    _check_path(root, what)
    if root.exists() and not root.is_dir():
        raise OutputError(f"{what} {path}: is a file, not a folder; give a folder (new or existing)")
    _check_writable(root, what, path)
    return root


def _read_manifest(folder: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("tool") == "crl-sb3" else None


@dataclass
class OutputFolder:
    """A checked output folder (see the module docstring); [`claim`][] writes its manifest.

    :param root: the folder (absolute).
    :param command: the command that owns it.
    :param foreign: entries (relative names) that were there before crl-sb3 was let in.
    :param files: what the owning command recorded as its outputs last time.
    """

    root: Path
    command: str
    foreign: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    claimed: bool = False

    def claim(self) -> OutputFolder:
        """Create the folder and write the manifest (once)."""
        if not self.claimed:
            make_dirs(self.root)
            self.write_manifest(self.files)
            self.claimed = True
        return self

    def write_manifest(self, files: Iterable[str]) -> None:
        """Record ``files`` (relative names) as this command's outputs."""
        self.files = sorted(set(files))
        atomic_write_json(
            self.root / MANIFEST,
            {
                "tool": "crl-sb3",
                "version": __version__,
                "command": self.command,
                "foreign": self.foreign,
                "files": self.files,
            },
        )

    def is_foreign(self, name: str) -> bool:
        """Whether the entry ``name`` (relative to the root; its first part decides) is not ours."""
        return Path(name).parts[0] in self.foreign if name else False


#: what the ``summary.json`` of each command's folder holds (how a folder from before the manifest
#: is recognised as crl-sb3's)
_LEGACY_SUMMARIES = {
    "reproduce": {"config", "fingerprint", "claims", "timings_s"},
    "discover": {"rows", "dataset_sha256", "scores", "suggestions"},
    "chat": {"turns", "consistency_rate", "give_choice_overrides"},
}


def _legacy_owner(root: Path) -> str | None:
    """The command that wrote ``root`` before folders carried a manifest (``None``: not ours)."""
    try:
        doc = json.loads((root / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    for command, keys in _LEGACY_SUMMARIES.items():
        if keys <= doc.keys() and (command != "chat" or (root / "transcript.jsonl").is_file()):
            return command
    return None


def check_output_dir(
    path: str | os.PathLike[str],
    command: str,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    outputs: Iterable[str] = (),
    what: str = "--out",
) -> OutputFolder:
    """Check ``path`` as ``command``'s output folder before any work; writes nothing.

    :param path: the folder (``.`` is the current folder, by its absolute name).
    :param command: the command that will own it (``discover``, ``reproduce``, ``chat``).
    :param force: let crl-sb3 into a non-empty folder it did not write (its entries stay untouched).
    :param inputs: the run's input files: refused if one would be overwritten by an output.
    :param outputs: the names the command writes at the top of the folder (for ``inputs``).
    :param what: how the path is named in errors.
    :raises OutputError: with a one-line message saying what is wrong and what to do.
    """
    root = Path(os.path.abspath(Path(path).expanduser()))
    _check_path(root, what)
    if root.exists() and not root.is_dir():
        raise OutputError(f"{what} {path}: is a file, not a folder; give a folder (new or written by crl-sb3)")
    _check_writable(root, what, path)
    manifest = _read_manifest(root) if root.is_dir() else None
    if manifest is None and root.is_dir() and (legacy := _legacy_owner(root)) is not None:
        # written by crl-sb3 before folders carried a manifest: ours, with nothing recorded as foreign
        manifest = {"tool": "crl-sb3", "command": legacy, "foreign": [], "files": []}
    folder = OutputFolder(root, command)
    if manifest is not None:
        owner = manifest.get("command")
        if owner != command and not force:
            raise OutputError(
                f"{what} {path}: is a crl-sb3 `{owner}` folder, not a `{command}` one; choose another folder "
                "(or --force to write beside it)"
            )
        folder.foreign = [str(x) for x in manifest.get("foreign", [])]
        folder.files = [str(x) for x in manifest.get("files", [])] if owner == command else []
        if owner != command:  # forced into another command's folder: all of it is someone else's
            folder.foreign = sorted(e.name for e in root.iterdir() if e.name not in BOOKKEEPING)
    elif root.is_dir():
        entries = sorted(e.name for e in root.iterdir() if e.name not in BOOKKEEPING)
        if entries and not force:
            shown = ", ".join(entries[:3]) + (f" and {len(entries) - 3} more" if len(entries) > 3 else "")
            raise OutputError(
                f"{what} {path}: the folder holds files crl-sb3 did not write ({shown}); choose a new or empty "
                "folder, or pass --force to write beside them (nothing of theirs is deleted or overwritten)"
            )
        folder.foreign = entries
    names = set(outputs)
    for given in inputs:
        if given is None:
            continue
        src = Path(os.path.abspath(Path(given).expanduser()))
        if src.parent == root and src.name in names:
            raise OutputError(
                f"{what} {path}: {command} writes {src.name} there, which would overwrite the input {given}; "
                "choose another folder"
            )
    return folder


def prepare_output_dir(
    path: str | os.PathLike[str],
    command: str,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    outputs: Iterable[str] = (),
) -> OutputFolder:
    """[`check_output_dir`][], then create the folder and mark it as ours."""
    return check_output_dir(path, command, force, inputs, outputs).claim()


def check_output_file(
    path: str | os.PathLike[str],
    is_ours: Callable[[Path], bool],
    force: bool = False,
    what: str = "--out",
) -> Path:
    """Check a single output file before any work: its folder can be created, it is not a folder,
    and an existing file is overwritten only if crl-sb3 wrote it (``is_ours``) or with ``force``.

    :raises OutputError: with a one-line message.
    """
    target = Path(os.path.abspath(Path(path).expanduser()))
    _check_path(target, what)
    if target.is_dir():
        raise OutputError(f"{what} {path}: is a folder; give a file name")
    if target.exists() and not force and not is_ours(target):
        raise OutputError(
            f"{what} {path}: the file exists and crl-sb3 did not write it; choose another name, or pass --force "
            "to replace it"
        )
    _check_writable(target, what, path)  # its folder: the write is a temporary sibling, then a rename
    return target


def foreign_subfolder(folder: OutputFolder, name: str, command: str) -> str | None:
    """Why ``command`` cannot write its subfolder ``name`` of ``folder`` (``None``: it can).

    ``--force`` lets crl-sb3 write *beside* a folder's foreign entries, never *into* one of them:
    a foreign subfolder with the name of one ``command`` writes its own files in is refused.

    :param folder: the checked output folder.
    :param name: the subfolder's name (``causal`` for ``reproduce``).
    :param command: the command that writes it.
    """
    sub = folder.root / name
    if not folder.is_foreign(name) or not sub.is_dir():
        return None
    entries = sorted(e.name for e in sub.iterdir() if e.name not in BOOKKEEPING)
    if not entries or _read_manifest(sub) is not None or _legacy_owner(sub) is not None:
        return None
    shown = ", ".join(entries[:3]) + (f" and {len(entries) - 3} more" if len(entries) > 3 else "")
    return (
        f"its subfolder {name}/ holds files crl-sb3 did not write ({shown}), and {command} writes its own files "
        f"in {name}/; --force lets crl-sb3 write beside a folder's files, never into a subfolder of them: "
        f"move or rename {name}/, or choose another --out"
    )


# ------------------------------------------------------------------------------------ the lock
#: the folders whose lock this process holds re-entrantly (``folder_lock(..., reentrant=True)``), by thread,
#: and how many blocks hold it
_HELD: dict[tuple[Path, int], int] = {}


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str], command: str, reentrant: bool = False) -> Iterator[None]:
    """Hold ``folder``'s exclusive lock for the block; the kernel releases it if the process dies.

    :param folder: the folder (created).
    :param command: the command that holds it (named to a second run).
    :param reentrant: let a block inside this one, in the same thread, on the same folder, share the
        lock (a command takes it when it starts; the library call it runs takes it again to write).
        Without it a second block is refused, in this process as in any other.
    :raises FolderBusyError: another process (or block) holds it (the message says which, and since when).
    """
    from filelock import FileLock, Timeout

    root = make_dirs(folder)
    key = (Path(os.path.realpath(root)), threading.get_ident())
    if _HELD.get(key):  # inside a re-entrant block on this folder
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    lock = FileLock(str(root / LOCK), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise FolderBusyError(
            f"{root} is in use by {_owner(root)}; wait for it to finish, or use another --out"
        ) from None
    try:
        owner = {
            "command": command,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "since": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "argv": sys.argv,
        }
        atomic_write_json(root / LOCK_OWNER, owner)
        if reentrant:
            _HELD[key] = 1
        yield
    finally:
        _HELD.pop(key, None)
        with contextlib.suppress(OSError):
            (root / LOCK_OWNER).unlink()
        lock.release()


def _owner(root: Path) -> str:
    try:
        doc = json.loads((root / LOCK_OWNER).read_text(encoding="utf-8"))
        return f"crl-sb3 {doc['command']} (pid {doc['pid']} on {doc['host']}, since {doc['since']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another crl-sb3 run"


__all__ = [
    "MANIFEST",
    "FolderBusyError",
    "OutputError",
    "OutputFolder",
    "check_output_dir",
    "check_output_file",
    "check_output_folder",
    "folder_lock",
    "foreign_subfolder",
    "prepare_output_dir",
]
