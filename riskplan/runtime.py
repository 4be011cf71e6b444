"""Process and file-system helpers of the long-running commands (bench, dataset generate).

* :func:`die_with_parent`: the initializer of every local worker process: the worker exits when
  the process that started it dies (``kill -9`` included), so no worker is left re-parented to
  PID 1 holding its memory (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` plus a parent-pid
  watchdog thread as a portable backup);
* :class:`DirLock`: an exclusive ``fcntl.flock`` on a lock file in an output folder (the kernel
  releases it when its holder dies, so a lock left by a killed run is simply taken over);
* :func:`writable_dir`: create an output folder and check it can be written, with one clear line;
* :func:`private_tmpdir`: a temporary folder removed when the process ends, however it ends
  normally: by interpreter exit (atexit), as a pool worker (multiprocessing finalizers) or through
  ``os._exit`` after :func:`run_cleanups` (the console entry and the test session leave that way).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 0.5


def _watch_parent(parent_pid: int, period: float) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(1)
        time.sleep(period)


def die_with_parent(parent_pid: int, period: float = WATCHDOG_PERIOD_S) -> None:
    """Make this (worker) process exit when ``parent_pid`` dies.

    Parameters
    ----------
    parent_pid : pid of the process that started this one (``os.getpid()`` there)
    period : how often the watchdog thread compares ``os.getppid()`` with it [s]
    """
    import signal

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the watchdog alone
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(int(parent_pid), float(period)), daemon=True,
                     name="riskplan-parent-watchdog").start()


class LockedError(ValueError):
    """The folder is locked by another running process."""


class DirLock:
    """Exclusive lock of an output folder: ``DIR/<name>`` held with ``fcntl.flock``.

    The lock file records the holder's pid and command; a lock file whose holder died (the kernel
    released its flock) is taken over, and :attr:`stale_pid` says whose it was.
    """

    def __init__(self, directory: str | Path, name: str = ".lock", what: str = "folder") -> None:
        self.path = Path(directory) / name
        self.what = what
        self.stale_pid: int | None = None
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        """Take the lock or raise :class:`LockedError` (one line) when another process holds it."""
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ValueError(f"cannot write to the {self.what} {self.path.parent}: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split("\n")[0].strip()
            os.close(fd)
            raise LockedError(f"the {self.what} {self.path.parent} is in use by another running process"
                              + (f" (pid {holder})" if holder else "") + "; wait for it or use another folder"
                              ) from None
        old = os.pread(fd, 200, 0).decode("utf-8", "replace").split("\n")[0].strip()
        if old.isdigit() and int(old) != os.getpid():
            self.stale_pid = int(old)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        import fcntl

        try:
            os.ftruncate(self._fd, 0)
        except OSError:
            pass
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def writable_dir(path: str | Path, what: str = "output folder") -> Path:
    """Create ``path`` (with parents) and check that a file can be created in it.

    Raises
    ------
    ValueError with one line (read-only file system, /proc, no permission, a file in the way).
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ValueError(f"{what} {path} is a file, not a folder") from None
    except OSError as exc:
        raise ValueError(f"cannot create the {what} {path}: {exc.strerror}") from None
    probe = path / f".write-test.{os.getpid()}"
    try:
        with open(probe, "wb") as fh:
            fh.write(b"ok")
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"cannot write to the {what} {path}: {exc.strerror}") from None
    return path


_CLEANUPS: list = []


def run_cleanups() -> None:
    """Run the registered clean-ups now (once each); for callers that leave with ``os._exit``."""
    while _CLEANUPS:
        fn, args = _CLEANUPS.pop()
        try:
            fn(*args)
        except Exception:  # noqa: BLE001 - a clean-up must not hide the exit status
            pass


def private_tmpdir(prefix: str) -> str:
    """A new temporary folder, removed with its contents when the process ends (see the module
    docstring); returns its path."""
    import atexit
    import shutil
    import tempfile
    from multiprocessing import util

    path = tempfile.mkdtemp(prefix=prefix)
    _CLEANUPS.append((shutil.rmtree, (path, True)))
    atexit.register(shutil.rmtree, path, True)
    # pool workers leave by os._exit, without atexit; their finalizers still run
    util.Finalize(None, shutil.rmtree, args=(path, True), exitpriority=0)
    return path
