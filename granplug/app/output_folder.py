"""The output folder of a run (or a sweep): what may be written there, by whom, and when.

- **Names.** Every file a run writes lies inside its folder: an observer's file option is a
  relative name with no ``..`` and not the folder itself (:func:`output_name_problem`, checked
  when the scenario is read), and a name whose resolved path leaves the folder (through a
  symbolic link) is refused before the run (:func:`planned_outputs`).
- **One run at a time.** :class:`FolderLock` holds ``.granplug.lock`` in the folder, taken
  atomically (``flock``) for the whole run or sweep and given back on every way out; the
  operating system drops the lock of a process that died, so a lock file left by a killed
  run is taken over. A second run into the folder is refused, naming the first.
- **A run owns only its own files.** :class:`OutputRecord` keeps ``.granplug-outputs.json``:
  every file the run wrote there with its size and SHA-256, listed while the run goes (as
  "being written") and with its hash once written. :func:`claim` refuses a folder holding an
  earlier run's files unless ``overwrite``, and then removes exactly the files that record
  lists and that are still byte for byte what granplug wrote: never the folder itself, never
  a path outside it, never a file the record does not list (a hand-edited or foreign
  ``metrics.json`` lists nothing that counts). A file this run would write that is not
  granplug's is never replaced, ``overwrite`` or not.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import socket
import sys
import time
from pathlib import Path, PurePosixPath

from ..atomic import write_text
from ..errors import ScenarioError

try:
    import fcntl
except ImportError:  # not on this system: a lock file's process id decides alone
    fcntl = None

LOCK = ".granplug.lock"
"""The lock file a run or a sweep holds in its output folder."""

RECORD = ".granplug-outputs.json"
"""The record of the files granplug wrote in an output folder (sizes and SHA-256)."""

RESERVED = (LOCK, RECORD)


def output_folder(out: str | os.PathLike) -> Path:
    """``out`` as a folder a run can write into, or a ScenarioError saying why not."""
    if not str(out).strip():
        raise ScenarioError("the output folder is an empty name: give a folder (--out DIR)")
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScenarioError(f"the output folder {out_dir} is a file, not a folder")
    existing = out_dir
    while not existing.exists():  # the nearest folder that exists, which mkdir writes into
        existing = existing.parent
    if not existing.is_dir():
        raise ScenarioError(
            f"the output folder {out_dir} cannot be made: {existing} is a file, not a folder"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ScenarioError(
            f"the output folder {out_dir} cannot be written ({existing} is read-only)"
        )
    return out_dir


def output_name_problem(value: str) -> str | None:
    """Why ``value`` cannot name a file in the output folder (None if it can): it must be a
    relative name that stays inside the folder, not the folder itself, not ``..`` anywhere,
    not one of granplug's own files there."""
    if not value.strip():
        return "an empty name is not a file in the output folder"
    if "\0" in value:
        return "a file name cannot hold a NUL character"
    path = PurePosixPath(value)
    if path.is_absolute():
        return "an absolute path would write outside the output folder: give a name inside it"
    if ".." in path.parts:
        return "'..' would lead outside the output folder: give a name inside it"
    if not path.parts:  # ".", "./."
        return "that is the output folder itself, not a file in it"
    if path.parts[0] in RESERVED:
        return f"{path.parts[0]} is granplug's own file in the output folder"
    return None


def planned_outputs(
    out_dir: Path, outputs: list[tuple[Path, str, str | None]], scenario_path: str | None = None
) -> dict[Path, str]:
    """Every file a run will write, resolved, to who writes it. ``outputs`` holds ``(path,
    who writes it, its key path or None)``. Refused (ScenarioError): a path that resolves
    outside ``out_dir`` or onto it (through a symbolic link), and two outputs on one path."""
    inside = out_dir.resolve()
    planned: dict[Path, str] = {}
    for path, who, key in outputs:
        resolved = path.resolve()
        if resolved == inside or not resolved.is_relative_to(inside):
            raise ScenarioError(
                f"{path} leads outside the output folder {out_dir} (to {resolved}, through a "
                "symbolic link): give a name inside it",
                key=key,
                path=scenario_path,
            )
        if resolved in planned:
            raise ScenarioError(
                f"{path} would be written by both {planned[resolved]} and {who}: "
                "give one of them another file name",
                key=key,
                path=scenario_path,
            )
        planned[resolved] = who
    return planned


# --- one run at a time ------------------------------------------------------------------------
class FolderLock:
    """``.granplug.lock`` in ``folder`` (created, with its parents), held from :meth:`acquire`
    (or entering a ``with`` block) to :meth:`release`. The file says who holds it: process
    id, host, start time and command line."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.path = self.folder / LOCK
        self._fd: int | None = None
        self.held = False

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> FolderLock:
        """Take the lock, or raise a ScenarioError naming the run that holds it."""
        self.folder.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if fcntl is None:
                    raise OSError(errno.ENOLCK, "no flock here")
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                holder = _read_holder(fd)
                os.close(fd)
                if not isinstance(err, BlockingIOError) and not _alive(holder):
                    # no flock on this file system: the process id decides
                    self._write_holder_unlocked()
                    return self
                raise ScenarioError(
                    f"the output folder {self.folder} is in use by another granplug run "
                    f"({_describe(holder)}): wait for it to end, or choose another folder"
                ) from None
            # the holder may have removed the file between our open and our lock: then ours is
            # a lock on a file no one else sees, and we try again
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(_holder()).encode())
        self._fd, self.held = fd, True
        return self

    def _write_holder_unlocked(self) -> None:
        self.path.write_text(json.dumps(_holder()))
        self.held = True

    def release(self) -> None:
        """Remove the lock file and let go (nothing if not held)."""
        if not self.held:
            return
        self.held = False
        with contextlib.suppress(OSError):
            self.path.unlink()  # still holding it: a run waiting on the old file tries again
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _holder() -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "",
    }


def _read_holder(fd: int) -> dict:
    # the holder writes who it is just after taking the lock: wait a moment for it
    for _ in range(20):
        try:
            data = json.loads(os.pread(fd, 4096, 0) or b"null")
        except (OSError, ValueError):
            data = None
        if isinstance(data, dict):
            return data
        time.sleep(0.01)
    return {}


def _alive(holder: dict) -> bool:
    pid = holder.get("pid")
    if not isinstance(pid, int) or holder.get("host") != socket.gethostname():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _describe(holder: dict) -> str:
    if not holder:
        return "one that is just starting"
    parts = [f"process {holder.get('pid')}"]
    if holder.get("command"):
        parts.append(f"'{holder['command']}'")
    if holder.get("started"):
        parts.append(f"started {holder['started']}")
    return ", ".join(parts)


# --- a run owns only its own files ------------------------------------------------------------
def _digest(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _files_under(path: Path) -> list[Path]:
    """``path`` itself if a file, else every regular file below it (no symbolic links)."""
    if path.is_symlink() or not path.is_dir():
        return [path] if path.is_file() and not path.is_symlink() else []
    return sorted(p for p in path.rglob("*") if p.is_file() and not p.is_symlink())


class OutputRecord:
    """The record of what a run writes in ``out_dir`` (:data:`RECORD`): :meth:`start` lists
    the planned outputs as being written, :meth:`finish` every file written with its size and
    SHA-256."""

    def __init__(self, out_dir: Path, planned: list[Path]):
        self.out_dir = out_dir
        self.inside = out_dir.resolve()
        self.planned = planned
        self.finished = False

    def _name(self, path: Path) -> str:
        return path.relative_to(self.inside).as_posix()

    def start(self) -> OutputRecord:
        files = {self._name(p): {"writing": True} for p in self.planned}
        self._write(files, complete=False)
        return self

    def finish(self) -> None:
        """Record every planned output that is there (a folder's files one by one)."""
        files: dict[str, dict] = {}
        for p in self.planned:
            if p.is_dir() and not p.is_symlink():
                files[self._name(p)] = {"folder": True}
            for f in _files_under(p):
                files[self._name(f)] = {"size": f.stat().st_size, "sha256": _digest(f)}
        self._write(files, complete=True)
        self.finished = True

    def _write(self, files: dict, *, complete: bool) -> None:
        record = {"granplug_outputs": 1, "complete": complete, "pid": os.getpid(), "files": files}
        write_text(self.out_dir / RECORD, json.dumps(record, indent=1))


def _recorded(out_dir: Path) -> dict[str, dict]:
    """The files the folder's record lists, by relative name: only names inside the folder
    (anything else a hand-edited record holds is ignored); {} without a readable record."""
    try:
        record = json.loads((out_dir / RECORD).read_text(encoding="utf-8"))
        files = record["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    if not isinstance(files, dict):
        return {}
    inside = out_dir.resolve()
    out = {}
    for name, entry in files.items():
        if not isinstance(name, str) or not isinstance(entry, dict):
            continue
        if output_name_problem(name) is not None:
            continue
        path = out_dir / name
        if not path.resolve().is_relative_to(inside) or path.resolve() == inside:
            continue
        out[PurePosixPath(name).as_posix()] = entry
    return out


def recorded_outputs(out_dir: Path) -> list[str]:
    """The names the folder's record lists that are there, relative to the folder."""
    return [name for name in _recorded(out_dir) if os.path.lexists(out_dir / name)]


def _is_ours(path: Path, entry: dict | None) -> bool | None:
    """Whether the file or folder at ``path`` is granplug's as its record ``entry`` says:
    True, False (there, but not what granplug wrote), None (not there)."""
    if not os.path.lexists(path):
        return None
    if entry is None or path.is_symlink():
        return False
    if entry.get("writing"):  # a run that never finished was writing it: nobody else was
        return True
    if entry.get("folder"):
        return path.is_dir()
    if not path.is_file():
        return False
    return entry.get("size") == path.stat().st_size and entry.get("sha256") == _digest(path)


def claim(out_dir: Path, planned: dict[Path, str], overwrite: bool) -> None:
    """Make ``out_dir`` (held by this run's :class:`FolderLock`) ready for a run writing
    ``planned``: refuse it (ScenarioError) if it holds a file the run would write that is not
    granplug's, or a file granplug wrote that changed since; refuse it unless ``overwrite`` if
    it holds an earlier run's outputs, and then remove them (see the module's doc)."""
    if not out_dir.is_dir():
        return
    inside = out_dir.resolve()
    recorded = _recorded(out_dir)
    ours: list[Path] = []  # granplug's, to remove: files, then folders (deepest first)
    theirs: list[str] = []
    entries = {inside / name: entry for name, entry in recorded.items()}
    for path, entry in entries.items():
        owned = _is_ours(path, entry)
        if owned is True:
            ours.append(path)
        elif owned is False:
            theirs.append(path.relative_to(inside).as_posix())
    for path in planned:
        if path not in entries and os.path.lexists(path):
            # a file this run would write, which no record says granplug wrote
            theirs.append(path.relative_to(inside).as_posix())
    for path in ours:
        if entries[path].get("folder"):
            # a folder of granplug's holds granplug's files only
            theirs.extend(
                f.relative_to(inside).as_posix() for f in _files_under(path) if f not in entries
            )
    if theirs:
        raise ScenarioError(
            f"the output folder {out_dir} holds {_names(sorted(set(theirs)))}, not written "
            f"there by granplug or changed since it was (its record is {RECORD}): a run "
            "never replaces or removes such files, --overwrite included; move them away, or "
            "choose another folder"
        )
    if not ours:
        return
    if not overwrite:
        folders = [p for p in ours if p.is_dir()]
        shown = {  # a folder's files as the folder
            next((f for f in folders if p.is_relative_to(f)), p) for p in ours
        }
        names = sorted(p.relative_to(inside).as_posix() + "/" * p.is_dir() for p in shown)
        raise ScenarioError(
            f"the output folder {out_dir} holds an earlier run's outputs ({_names(names)}): "
            "choose another folder, or overwrite them (--overwrite)"
        )
    folders = []
    for path in ours:
        if path.is_dir() and not path.is_symlink():
            folders.append(path)
            if entries[path].get("writing"):  # what a run that never finished wrote in it
                for f in _files_under(path):
                    f.unlink()
                folders.extend(p for p in path.rglob("*") if p.is_dir() and not p.is_symlink())
        else:
            path.unlink()
    for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):  # one holding a file that is not granplug's stays
            folder.rmdir()
    with contextlib.suppress(FileNotFoundError):
        (out_dir / RECORD).unlink()


def _names(names: list[str]) -> str:
    shown = ", ".join(names[:4])
    return shown + (f" and {len(names) - 4} more" if len(names) > 4 else "")
