"""Atomic, durable file writes, and the one-line errors of reading the files users give.

The guarantee, exactly (POSIX, one local file system):

* **Atomic.** A reader, or a run resumed after a crash, sees the old file or the new one under
  ``path``, never half of one: the content is written to a hidden temporary sibling, then
  ``os.replace`` moves it into place in one step.
* **Durable.** The temporary file is ``fsync``-ed before the move and the folder after it, so
  once a write function returns, the new file survives a power loss or a kernel crash (as far
  as the disk honours ``fsync``).
* **Ordinary permissions.** New files get ``0o666`` and new folders ``0o777``, less the
  process's umask (what ``open`` and ``mkdir`` give), not ``tempfile``'s private ``0o600``.
* **Leftovers are recognisable.** A process killed mid-write can leave its temporary file
  behind: hidden, and named ``.<name>.<random>.crl-tmp<suffix>``. [`clean_leftovers`][] removes
  such files (the reproduction's resume calls it); nothing else ever matches the pattern.

Several files are not written as one transaction: each file is atomic on its own.

Reading: [`read_text_file`][] and [`read_json_file`][] give every file a user names (a persona
table, a prior, overrides, a dataset, a config, a policy table) the same one-line errors for a
folder, a missing file, bytes that are not UTF-8 text, and a JSON object with a key given twice.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

#: the infix of every temporary file written here (see [`clean_leftovers`][])
TMP_MARK = ".crl-tmp"


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - a platform without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def make_dirs(path: str | os.PathLike[str]) -> Path:
    """``mkdir -p`` with the umask's permissions; a part of the path that is a file gets a clear error."""
    path = Path(path)
    for parent in [*reversed(path.parents), path]:
        if parent.exists() and not parent.is_dir():
            raise NotADirectoryError(f"cannot create folder {path}: {parent} is a file")
    path.mkdir(parents=True, exist_ok=True)
    return path


def temporary_sibling(path: str | os.PathLike[str]) -> Path:
    """Create (exclusively, umask permissions) and return an empty temporary file beside ``path``.

    It keeps ``path``'s suffix, so writers that choose a format by suffix work.
    """
    path = Path(path)
    while True:
        tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}{TMP_MARK}{path.suffix}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        os.close(fd)
        return tmp


def atomic_write(path: str | os.PathLike[str], write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary sibling of ``path``, then move it into place (see the module
    docstring for the guarantee). If ``write`` raises, ``path`` is left as it was."""
    path = Path(path)
    make_dirs(path.parent)
    tmp = temporary_sibling(path)
    try:
        write(tmp)
        _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_write_json(path: str | os.PathLike[str], doc: Any) -> Path:
    """Write ``doc`` as indented JSON atomically."""
    return atomic_write_text(path, json.dumps(doc, indent=1, default=_jsonable) + "\n")


def atomic_save_npz(path: str | os.PathLike[str], **arrays: Any) -> Path:
    """``np.savez_compressed`` atomically."""

    def write(tmp: Path) -> None:
        fh: BinaryIO
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    return atomic_write(path, write)


def is_leftover(path: Path) -> bool:
    """Whether ``path`` is a temporary file of an interrupted [`atomic_write`][]."""
    return path.name.startswith(".") and TMP_MARK in path.name


def clean_leftovers(root: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files that interrupted writes left anywhere under ``root``; returns them.

    Call it only where no other process is writing (the reproduction calls it under its lock).
    """
    removed = []
    for p in sorted(Path(root).rglob(f".*{TMP_MARK}*")):
        if not is_leftover(p) or not p.exists():
            continue
        if p.is_dir() and not p.is_symlink():  # a staging folder (see `staging_folder`)
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def staging_folder(parent: str | os.PathLike[str]) -> Path:
    """A new hidden folder in ``parent`` (umask permissions) to assemble files before they move into
    place; [`clean_leftovers`][] recognises it if a crash leaves it behind."""
    parent = make_dirs(parent)
    while True:
        path = parent / f".staging.{secrets.token_hex(4)}{TMP_MARK}"
        try:
            path.mkdir(0o777)
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        return path


def move_into_place(staging: Path, target: Path, names: list[str]) -> None:
    """Move the files ``names`` (relative) from ``staging`` into ``target``, each atomically and durably;
    then remove ``staging``. Each file is replaced on its own: the set is not one transaction."""
    for name in names:
        src, dst = staging / name, target / name
        make_dirs(dst.parent)
        _fsync_file(src)
        os.replace(src, dst)
    for folder in {(target / n).parent for n in names} | {target}:
        _fsync_dir(folder)
    shutil.rmtree(staging, ignore_errors=True)


# --- reading the files users give -------------------------------------------------------
# (shared by the prior, the dataset, the config and the policy-table loaders: every file a user
# names gets the same one-line errors for a folder, a missing file and bytes that are not text)


class DuplicateKeyError(ValueError):
    """A JSON object that names one key twice (``json`` would silently keep the last value)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise DuplicateKeyError(f"key {key!r} appears twice in one object (only one value can count: remove one)")
        out[key] = value
    return out


def parse_json(text: str) -> Any:
    """``json.loads`` that refuses duplicate keys in any object.

    :param text: the JSON text.
    :raises DuplicateKeyError: naming the repeated key.
    :raises json.JSONDecodeError: for text that is not JSON.
    """
    return json.loads(text, object_pairs_hook=_unique_keys)


def existing_file(
    path: str | os.PathLike[str], expected: str, missing: str, error: type[ValueError] = ValueError
) -> Path:
    """``path`` as a ``Path``, checked to name a file (a user's input, about to be read).

    :param path: the file.
    :param expected: what the file should be, for the folder message (``"a dataset file (.csv)"``).
    :param missing: what it is, for the not-found message (``"dataset"``).
    :param error: the ``ValueError`` subclass to raise for a folder (the caller's own error type).
    :raises FileNotFoundError: ``<missing> not found: <path>`` when nothing is there.
    """
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a folder, expected {expected}")
    if not path.is_file():
        raise FileNotFoundError(f"{missing} not found: {path}")
    return path


def read_text_file(path: str | os.PathLike[str], expected: str, error: type[ValueError] = ValueError) -> str:
    """The text of a file a user named, decoded as UTF-8 (a leading byte-order mark is dropped).

    :param path: the file.
    :param expected: what the file should be, for the messages (``"a .json file"``).
    :param error: the ``ValueError`` subclass to raise (the caller's own error type).
    :raises FileNotFoundError: when nothing is at ``path``.
    :raises ValueError: (``error``) for a folder, an unreadable file or bytes that are not UTF-8 text.
    """
    path = Path(path)
    if path.is_dir():
        raise error(f"{path}: is a folder, expected {expected}")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: not found (expected {expected})") from None
    except OSError as exc:  # permissions, a device, ...
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: is not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start}); expected {expected}"
        ) from None


#: What each of the package's JSON files carries to say what it is (its key and value).
_JSON_KINDS = (
    ("format", "crl_sb3.transition_table", "a transition table"),
    ("schema", "crl_sb3.causal_prior", "a causal prior"),
    ("kind", "crl_sb3.policy_table", "a policy table"),
    ("format", "crl_sb3.causal_world_model", "a causal world model"),
)


def json_kind(doc: Any) -> str | None:
    """Which of the package's files a parsed JSON document is, for "you gave the wrong file" messages.

    :param doc: the parsed JSON.
    :return: ``"a transition table"``, ``"a causal prior"``, ``"a policy table"``, ``"a causal world
        model"`` or ``None``.
    """
    if not isinstance(doc, dict):
        return None
    for key, marker, kind in _JSON_KINDS:
        if doc.get(key) == marker:
            return kind
    return None


def read_json_file(path: str | os.PathLike[str], expected: str, error: type[ValueError] = ValueError) -> Any:
    """Parse a JSON file a user named: [`read_text_file`][]'s checks, then [`parse_json`][].

    :param path: the file.
    :param expected: what the file should be, for the messages.
    :param error: the ``ValueError`` subclass to raise.
    :raises FileNotFoundError: when nothing is at ``path``.
    :raises ValueError: (``error``) for every other problem, naming the file.
    """
    text = read_text_file(path, expected, error)
    try:
        return parse_json(text)
    except DuplicateKeyError as exc:
        raise error(f"{path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None


def saved_zip_path(path: str | os.PathLike[str]) -> str | None:
    """The file SB3's ``load`` reads for ``path`` (as given, else with ``.zip`` added), or ``None``: neither exists."""
    target = os.fspath(path)
    if os.path.exists(target):
        return target
    return target + ".zip" if os.path.exists(target + ".zip") else None


def read_saved_model_data(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any] | None:
    """The ``data`` JSON of a saved Stable-Baselines3 ``.zip`` (what class, policy and attributes it
    holds), or ``None`` when it is not one. A path without ``.zip`` finds the file SB3 would; a file
    object is read and put back at its position."""
    try:
        if isinstance(path, (str, os.PathLike)):
            target = saved_zip_path(path) or os.fspath(path)  # SB3 accepts the name without its suffix
            with zipfile.ZipFile(target) as archive:
                data = json.loads(archive.read("data"))
        else:  # a file object: read, then put the position back for SB3
            start = path.tell()
            try:
                with zipfile.ZipFile(path) as archive:
                    data = json.loads(archive.read("data"))
            finally:
                path.seek(start)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, AttributeError):
        return None
    return data if isinstance(data, dict) else None


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serializable")
