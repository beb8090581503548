"""What to tell a user who met "Permission denied".

The installed files are root's and the service's: ``/etc/uav-supervisor`` is
``root:uav-supervisor 0750``, a serial CAN adapter is ``root:dialout 0660``. A user running
``supervisor check``, ``doctor`` or ``rules test`` on the aircraft without sudo gets a bare
``Permission denied`` from the kernel; these helpers turn it into one line saying which path
keeps them out, that it needs root or membership of the path's group, and the command to run
again with sudo.
"""

from __future__ import annotations

import errno
import grp
import os
import pwd
import shlex
import stat
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

_DENIED = (errno.EACCES, errno.EPERM)


def denied_cause(exc: BaseException) -> OSError | None:
    """The permission error (EACCES, EPERM) in ``exc`` or its causes, if any. Libraries wrap
    it (python-can's ``CanInitializationError`` around pyserial's ``SerialException``, which
    carries errno 13 but is not a ``PermissionError``)."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        if isinstance(cur, OSError) and (isinstance(cur, PermissionError)
                                         or cur.errno in _DENIED):
            return cur
        cur = cur.__cause__ or cur.__context__
    return None


def _group_name(gid: int) -> str:
    try:
        return grp.getgrgid(gid).gr_name
    except KeyError:
        return str(gid)


def _user_name(uid: int) -> str:
    try:
        return pwd.getpwuid(uid).pw_name
    except KeyError:
        return str(uid)


@dataclass(frozen=True, slots=True)
class Guard:
    """The path that keeps a user out, its owner, group and mode, and whether its group
    may pass (so that joining the group would help)."""

    path: Path
    owner: str
    group: str
    mode: int
    group_may: bool

    def __str__(self) -> str:
        return f"{self.path} is {self.owner}:{self.group}, mode {self.mode:04o}"


def _guard_of(p: Path, st: os.stat_result, want: int) -> Guard:
    bits = {os.R_OK: stat.S_IRGRP, os.W_OK: stat.S_IWGRP, os.X_OK: stat.S_IXGRP}
    group_may = all(st.st_mode & g for w, g in bits.items() if want & w)
    return Guard(p, _user_name(st.st_uid), _group_name(st.st_gid), stat.S_IMODE(st.st_mode),
                 group_may)


def guard(path: str | os.PathLike[str]) -> Guard | None:
    """The first path on the way to ``path`` this user may not pass (a directory it cannot
    enter, or ``path`` itself if it cannot read it, or read and write a device node); None
    when none is found (it vanished, or access is refused for another reason such as a
    sandbox)."""
    target = Path(os.path.abspath(path))
    for p in [*reversed(target.parents), target]:
        try:
            st = p.stat()
        except OSError:
            return None
        is_dir = stat.S_ISDIR(st.st_mode)
        if p != target:
            if is_dir and not os.access(p, os.X_OK):
                return _guard_of(p, st, os.X_OK)
            continue
        want = os.R_OK | (os.X_OK if is_dir else 0)
        if stat.S_ISCHR(st.st_mode):
            want = os.R_OK | os.W_OK  # a device node: opened read-write
        if not os.access(p, want):
            return _guard_of(p, st, want)
    return None


def sudo_command(argv: Sequence[str] | None = None) -> str:
    """This command line again under sudo, with the program's full path (sudo's
    ``secure_path`` does not include the venv); ``python -m`` for a module run."""
    args = list(sys.argv if argv is None else argv)
    if not args:
        return "sudo supervisor ..."
    prog = args[0]
    if prog.endswith(".py") or prog == "-m":
        cmd = [sys.executable, "-m", "supervisor.cli.main", *args[1:]]
    else:
        cmd = [os.path.abspath(prog) if os.sep in prog else prog, *args[1:]]
    return "sudo " + shlex.join(cmd)


def needs_root(path: str | os.PathLike[str] | None, *,
               argv: Sequence[str] | None = None) -> str:
    """``needs root or membership of group 'G' (P is root:G, mode 0750); run: sudo ...``;
    ``needs root (P is root:root, mode 0600, not open to its group)`` when joining the
    group would not help."""
    where = guard(path) if path is not None else None
    if where is None:
        who = "needs root"
    elif where.group_may:
        who = f"needs root or membership of group '{where.group}' ({where})"
    else:
        who = f"needs root ({where}, not open to its group)"
    return f"{who}; run: {sudo_command(argv)}"


def running_as_root() -> bool:
    """Whether this process is root (no hint needed: root was refused for another reason)."""
    return hasattr(os, "geteuid") and os.geteuid() == 0
