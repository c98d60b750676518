"""Write a group of files whole or not at all.

Each file is written under a temporary name in its target folder (so the final rename
stays on one file system and is atomic); only when every file of the group is written
are they renamed into place. If anything fails -- an exception while writing, a target
that turns out to be a folder, a rename that fails half-way -- the temporaries are
removed, files already renamed are restored from hard-link backups, and folders the
group created are removed if they are still empty: the folders look as before. Files
that were there before are only ever replaced by a complete new version, never deleted.

Examples
--------
>>> import json, pathlib, tempfile
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> with AtomicFiles() as files:
...     _ = files.temp(out / "summary.json").write_text(json.dumps({"a": 1}))
...     _ = files.temp(out / "notes.txt").write_text("done")
>>> sorted(p.name for p in out.iterdir())
['notes.txt', 'summary.json']
"""

from __future__ import annotations

import os
import re
import socket
import stat
import tempfile
import zlib
from pathlib import Path

__all__ = ["AtomicFiles", "write_bytes", "write_text", "dir_problem", "file_problem"]

_TMP_SUFFIX = ".tmp"
_BAK_SUFFIX = ".bak"
# bytes a temporary name adds to its target's: "." + "." + 8 + "-" + pid + "-" + 8 + ".tmp"
_TEMP_EXTRA = 2 + 8 + 1 + 10 + 1 + 8 + len(_TMP_SUFFIX)


def _owner_tag() -> str:
    """``<host>-<pid>``: which process on which machine a temporary file belongs to."""
    host = zlib.crc32(socket.gethostname().encode("utf-8", "replace")) & 0xFFFFFFFF
    return f"{host:08x}-{os.getpid()}"


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # exists, owned by someone else (or cannot tell: keep the file)
    return True


def remove_stale_temps(target: str | os.PathLike) -> list[Path]:
    """Remove the temporaries and backups of ``target`` left by a process that has died.

    A process killed while writing (SIGKILL, a power cut: nothing runs on the way out)
    leaves ``.<name>.<host>-<pid>-<random>.tmp`` (or ``.bak``) beside the target. Those
    of this machine whose process no longer exists are removed; those of a live process
    or another machine are left alone.

    Parameters
    ----------
    target : str or path-like
        The final path whose leftovers to remove.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    key = Path(os.path.abspath(target))
    host = _owner_tag().split("-")[0]
    pattern = re.compile(
        re.escape(f".{key.name}.") + r"([0-9a-f]{8})-(\d+)-[A-Za-z0-9_]+"
        + f"({re.escape(_TMP_SUFFIX)}|{re.escape(_BAK_SUFFIX)})$"
    )
    removed = []
    try:
        entries = list(os.scandir(key.parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None or m.group(1) != host or _pid_alive(int(m.group(2))):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class AtomicFiles:
    """A group of files written under temporary names and renamed into place together.

    Use as a context manager: :meth:`temp` returns the temporary path to write for a
    target; leaving the ``with`` block normally commits (:meth:`commit`), leaving it by
    an exception rolls back (:meth:`abort`) and re-raises.

    Parameters
    ----------
    make_dirs : bool, optional
        Create missing parent folders of the targets (removed again on failure if they
        are still empty). Default ``False``: a missing folder raises
        :class:`FileNotFoundError` from :meth:`temp`.

    Notes
    -----
    Every single rename is atomic (``os.replace`` within one folder). The group as a
    whole is all-or-nothing as far as the process controls it: a failed rename rolls
    back the renames before it from hard-link backups of the replaced files. A power
    cut between two renames can still leave a mix of old and new files.
    """

    def __init__(self, *, make_dirs: bool = False):
        self._make_dirs = bool(make_dirs)
        self._targets: list[Path] = []
        self._temps: dict[Path, Path] = {}
        self._created_dirs: list[Path] = []
        self._done = False

    # ------------------------------------------------------------------ writing
    def temp(self, target: str | os.PathLike) -> Path:
        """Register ``target`` and return the temporary file to write in its stead.

        Parameters
        ----------
        target : str or path-like
            Final path of the file.

        Returns
        -------
        pathlib.Path
            An empty file in the target's folder, named ``.<name>.<host>-<pid>-<random>.tmp``
        (leftovers of a process that died are removed first: :func:`remove_stale_temps`); write
            it (any writer that takes a path; pass the format explicitly to writers that
            guess it from the suffix, e.g. ``savefig(..., format="png")``).

        Raises
        ------
        ValueError
            If ``target`` is registered twice or the group is already committed.
        FileNotFoundError
            If the folder is missing and ``make_dirs`` is false.
        OSError
            If the temporary file cannot be created.
        """
        if self._done:
            raise ValueError("this group of files is already committed or aborted")
        target = Path(target)
        key = Path(os.path.abspath(target))
        if key in self._temps:
            raise ValueError(f"{target}: registered twice in one group of files")
        parent = key.parent
        if self._make_dirs and not parent.exists():
            missing = []
            p = parent
            while not p.exists():
                missing.append(p)
                p = p.parent
            for d in reversed(missing):
                d.mkdir()
                self._created_dirs.append(d)
        remove_stale_temps(key)
        fd, name = tempfile.mkstemp(dir=parent, prefix=f".{key.name}.{_owner_tag()}-",
                                    suffix=_TMP_SUFFIX)  # fmt: skip
        os.close(fd)
        tmp = Path(name)
        try:
            mode = stat.S_IMODE(key.stat().st_mode) if key.is_file() else 0o666 & ~_umask()
            os.chmod(tmp, mode)
        except OSError:
            pass  # keep mkstemp's 0600
        self._targets.append(key)
        self._temps[key] = tmp
        return tmp

    # ------------------------------------------------------------------ finishing
    def commit(self) -> list[Path]:
        """Rename every temporary file onto its target (all or none).

        Returns
        -------
        list of pathlib.Path
            The targets, in registration order.

        Raises
        ------
        IsADirectoryError
            If a target exists as a folder (nothing is renamed).
        OSError
            If a rename fails (the renames before it are undone, nothing is left behind).
        """
        if self._done:
            raise ValueError("this group of files is already committed or aborted")
        try:
            for key in self._targets:
                if key.is_dir() and not key.is_symlink():
                    raise IsADirectoryError(
                        21, f"is a folder where the file {key.name!r} must go", str(key)
                    )
                if not self._temps[key].is_file():
                    raise FileNotFoundError(2, "temporary file vanished", str(self._temps[key]))
            for key in self._targets:  # contents on disk before any rename
                _fsync(self._temps[key])
            backups: dict[Path, Path | None] = {}
            replaced: list[Path] = []
            try:
                for key in self._targets:
                    backups[key] = _backup(key)
                for key in self._targets:
                    os.replace(self._temps[key], key)
                    replaced.append(key)
            except BaseException:
                for key in reversed(replaced):
                    b = backups.get(key)
                    try:
                        if b is not None:
                            os.replace(b, key)
                            backups[key] = None
                        else:
                            os.unlink(key)
                    except OSError:
                        pass
                raise
            finally:
                for b in backups.values():
                    if b is not None:
                        _unlink(b)
            _fsync_dirs({k.parent for k in self._targets})
        except BaseException:
            self.abort()
            raise
        self._done = True
        return [Path(k) for k in self._targets]

    def abort(self) -> None:
        """Remove the temporary files and the folders this group created (if empty)."""
        for tmp in self._temps.values():
            _unlink(tmp)
        for d in reversed(self._created_dirs):
            try:
                d.rmdir()
            except OSError:
                pass
        self._done = True

    def __enter__(self) -> AtomicFiles:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            if not self._done:
                self.abort()
            return None
        if not self._done:
            self.commit()
        return None


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def _backup(key: Path) -> Path | None:
    """Hard-link an existing target to a hidden name so a failed group can restore it."""
    if not key.exists() and not key.is_symlink():
        return None
    fd, name = tempfile.mkstemp(dir=key.parent, prefix=f".{key.name}.{_owner_tag()}-",
                                suffix=_BAK_SUFFIX)  # fmt: skip
    os.close(fd)
    os.unlink(name)
    try:
        os.link(key, name, follow_symlinks=False)
    except OSError:
        return None  # no hard links here: the target is replaced without a backup
    return Path(name)


def _fsync(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_dirs(dirs) -> None:
    for d in dirs:
        _fsync(d)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` whole or not at all.

    Parameters
    ----------
    path : str or path-like
        Target file (its folder must exist).
    data : bytes
        Content.

    Returns
    -------
    pathlib.Path
        The target.
    """
    with AtomicFiles() as files:
        files.temp(path).write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole or not at all.

    Parameters
    ----------
    path : str or path-like
        Target file (its folder must exist).
    text : str
        Content.
    encoding : str, optional
        Text encoding (default UTF-8).

    Returns
    -------
    pathlib.Path
        The target.
    """
    return write_bytes(path, text.encode(encoding))


def _name_max(folder: Path) -> int:
    while True:
        try:
            return int(os.pathconf(folder, "PC_NAME_MAX"))
        except (OSError, ValueError, AttributeError):
            if folder == folder.parent:
                return 255
            folder = folder.parent


def _probe(folder: Path) -> str | None:
    """Try to create and remove a temporary file in ``folder``; the reason if it fails."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".write-test.", suffix=_TMP_SUFFIX)
    except OSError as exc:
        return f"cannot write in {folder} ({exc.strerror or exc})"
    os.close(fd)
    _unlink(Path(name))
    return None


def dir_problem(path: str | os.PathLike, *, create: bool = True) -> str | None:
    """Why files cannot be written into the folder ``path``, or ``None`` if they can.

    Parameters
    ----------
    path : str or path-like
        The output folder.
    create : bool, optional
        Whether a missing folder (and missing parents) may be created.

    Returns
    -------
    str or None
        A short reason (e.g. ``"is a file, not a folder"``), or ``None``.
    """
    try:
        return _dir_problem(Path(path), create)
    except OSError as exc:  # e.g. a name too long for the file system
        return _os_reason(exc, path)


def _os_reason(exc: OSError, path) -> str:
    import errno

    if exc.errno == errno.ENAMETOOLONG:
        longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
        return f"a name in this path is too long for the file system ({longest} bytes)"
    return f"cannot use this path ({exc.strerror or exc})"


def _dir_problem(p: Path, create: bool) -> str | None:
    if p.exists():
        if not p.is_dir():
            return "is a file, not a folder"
        return _probe(p)
    if not create:
        return "no such folder"
    anc = p.parent
    while not anc.exists():
        if anc == anc.parent:
            return "no such folder"
        anc = anc.parent
    if not anc.is_dir():
        return f"{anc} is a file, not a folder"
    return _probe(anc)


def file_problem(path: str | os.PathLike) -> str | None:
    """Why the file ``path`` cannot be written (its folder must exist), or ``None``.

    Parameters
    ----------
    path : str or path-like
        The output file.

    Returns
    -------
    str or None
        A short reason, or ``None``.
    """
    try:
        return _file_problem(Path(path))
    except OSError as exc:  # e.g. a name too long for the file system
        return _os_reason(exc, path)


def _file_problem(p: Path) -> str | None:
    n, limit = len(os.fsencode(p.name)), _name_max(p.parent)
    if n + _TEMP_EXTRA > limit:  # the file is written under a longer temporary name first
        return (f"the name is too long for the file system ({n} bytes; at most "
                f"{limit - _TEMP_EXTRA} here, with the temporary name it is written under)")
    if p.is_dir():
        return "is a folder, not a file"
    parent = p.parent
    if not parent.exists():
        anc = parent
        while not anc.exists() and anc != anc.parent:
            anc = anc.parent
        if anc.exists() and not anc.is_dir():
            return f"{anc} is a file, not a folder"
        return f"the folder {parent} does not exist (create it first)"
    if not parent.is_dir():
        return f"{parent} is a file, not a folder"
    return _probe(parent)
