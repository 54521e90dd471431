"""A run directory's guards: one training process at a time, a clear stop when the disk fills,
and a clean stop when the process is asked to end.

**The lock.** :func:`hold` takes ``<run_dir>/.lock`` for the lifetime of a training run: an
exclusive ``flock`` on an open file, which the operating system releases on any exit of the
process (``kill -9`` included), so a lock is never left held by a process that has ended. The
file records who holds it (pid, host, start time, command line) and is removed on a clean
release. A second :func:`hold` on the same directory, from another process or the same one, fails
at once with :class:`RunBusyError` naming the holder. A file left behind by a process that ended
without releasing it (``kill -9``, a power cut) is taken over, with one line that says whose it
was. :func:`holder` tells readers (evaluation, export) whether a live process is training the run
now, without taking the lock. ``flock`` is advisory and per host: two hosts that share a network
filesystem may not see each other's locks.

**A full disk.** :func:`is_disk_full` recognises a write that failed for want of space (Python's
``OSError`` with ``ENOSPC``, or the "No space left on device" and ``RESOURCE_EXHAUSTED`` write
errors of orbax's and TensorStore's writers, also when chained; not XLA's out-of-memory);
:class:`DiskFullError` is the one-line error the training loop raises instead, naming what
failed, the newest good checkpoint and the command that resumes the run.

**A stop signal.** A cluster scheduler, ``docker stop`` or ``timeout`` sends SIGTERM, a user
presses Ctrl-C (SIGINT). While :func:`stop_signals` is held, the first such signal only sets
:attr:`StopRequest.signum` and says so in one line: the training loop finishes the iteration under
way, writes a checkpoint, prints the command that resumes the run and exits with status
``128 + signum`` (143 for SIGTERM, 130 for SIGINT), as a shell reports a process ended by that
signal. A second signal ends the process at once, with the handler that was there before.

    with hold("runs/mine", "training"):
        ...  # train
    holder("runs/mine")  # None, or Holder(pid=..., host=..., started=..., command=...)
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import shlex
import signal
import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

from jaxloco import _logs
from jaxloco.config import ConfigError

__all__ = ["LOCK_NAME", "DiskFullError", "Holder", "RunBusyError", "StopRequest",
           "disk_full_error", "hold", "holder", "is_disk_full", "quiet_disk_full_logs",
           "resume_command", "stop_signals"]

LOCK_NAME = ".lock"
"""The lock file's name inside a run directory."""

try:  # POSIX; elsewhere (Windows) the lock is a no-op and says so once
    import fcntl
except ImportError:  # pragma: no cover - not on the platforms CI runs
    fcntl = None


class RunBusyError(ConfigError):
    """Another live process holds the run directory (a one-line message naming it)."""


class DiskFullError(OSError):
    """A write of the run failed for want of disk space; ``str()`` is the one-line message (what
    failed, the newest good checkpoint, the command that resumes). ``errno`` is ``ENOSPC``."""

    def __init__(self, message: str):
        super().__init__(errno.ENOSPC, message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class Holder(NamedTuple):
    """Who holds a run directory's lock (what the lock file records).

    Attributes:
      pid: process id.
      host: host name.
      started: when it took the lock, ``YYYY-MM-DD HH:MM:SS`` local time.
      command: its command line.
      purpose: what it does there (``"training"``).
    """

    pid: int
    host: str
    started: str
    command: str
    purpose: str

    def describe(self) -> str:
        """``pid 123 on host (training since 2026-12-21 10:00:00: python train.py ...)``."""
        return (f"pid {self.pid} on {self.host} ({self.purpose} since {self.started}: "
                f"{self.command})")


_HELD: dict[Path, int] = {}  # lock files this process holds -> their descriptors


def _read_holder(path: Path) -> Holder | None:
    try:
        data = json.loads(path.read_text())
        return Holder(int(data["pid"]), str(data["host"]), str(data["started"]),
                      str(data["command"]), str(data.get("purpose", "training")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _try_lock(fd: int, shared: bool = False) -> bool:
    flags = (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB
    try:
        fcntl.flock(fd, flags)
        return True
    except BlockingIOError:
        return False


def holder(run_dir: str | Path) -> Holder | None:
    """The live process that holds ``run_dir``'s lock now, or ``None`` (no lock file, or one that
    no live process holds). Reads only; takes no lock that lasts.

    Args:
      run_dir: a run directory.

    Returns:
      The :class:`Holder` (``pid`` -1 where the file cannot be read), or ``None``.
    """
    path = Path(run_dir) / LOCK_NAME
    if fcntl is None or not path.is_file():
        return None
    if path.absolute() in _HELD:
        return _read_holder(path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        if _try_lock(fd, shared=True):
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        return _read_holder(path) or Holder(-1, "?", "?", "?", "training")
    finally:
        os.close(fd)


@contextlib.contextmanager
def hold(run_dir: str | Path, purpose: str = "training", *,
         say=lambda msg: print(msg, flush=True)) -> Iterator[Path]:
    """Hold ``run_dir``'s lock for the ``with`` block (creating ``run_dir`` if need be).

    Args:
      run_dir: the run directory.
      purpose: what the holder does, recorded for whoever is refused.
      say: where the one line about a taken-over stale lock goes.

    Yields:
      The lock file's path.

    Raises:
      RunBusyError: another live process (or this one, in another ``hold``) holds it.
    """
    run_dir = Path(run_dir)
    path = (run_dir / LOCK_NAME).absolute()
    if path in _HELD:
        raise RunBusyError(f"{run_dir} is already held by this process "
                           f"({_read_holder(path).describe() if _read_holder(path) else '?'})")
    if fcntl is None:  # pragma: no cover
        yield path
        return
    created = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    fd = None
    for _ in range(5):  # the file can be replaced between open and flock by a releasing holder
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        locked = _try_lock(fd)
        for _ in range(3):  # a reader's brief shared lock (holder()) is not a holder
            if locked:
                break
            time.sleep(0.05)
            locked = _try_lock(fd)
        if not locked:
            os.close(fd)
            who = _read_holder(path)
            if created:
                with contextlib.suppress(OSError):
                    run_dir.rmdir()
            raise RunBusyError(
                f"{run_dir} is in use: {who.describe() if who else 'another process'} holds "
                f"{path.name}; wait for it to end, or choose another run directory")
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
        fd = None
    if fd is None:
        raise RunBusyError(f"{run_dir}: could not take {path.name} (it keeps being replaced)")
    stale = _read_holder(path)
    if stale is not None:
        say(f"{run_dir}: took over {path.name} of {stale.describe()}, which ended without "
            f"releasing it")
    me = {"pid": os.getpid(), "host": socket.gethostname(),
          "started": time.strftime("%Y-%m-%d %H:%M:%S"),
          "command": shlex.join([Path(sys.executable).name, *sys.argv]), "purpose": purpose}
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
    _HELD[path] = fd
    try:
        yield path
    finally:
        del _HELD[path]
        with contextlib.suppress(OSError):
            path.unlink()  # while still locked: nobody takes a file that is about to vanish
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
        if created:  # a run refused before it wrote anything leaves no directory behind
            with contextlib.suppress(OSError):
                run_dir.rmdir()


_FULL_MARKERS = ("no space left on device", "disk quota exceeded")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` (or an exception it was raised from or during) is a write that failed for
    want of space: ``OSError`` with ``ENOSPC`` or ``EDQUOT``, or an error whose message says
    "No space left on device", or a ``RESOURCE_EXHAUSTED`` of a write (orbax / TensorStore;
    XLA's out-of-memory is not one).

    Args:
      exc: the exception caught; its ``__cause__`` / ``__context__`` chain is searched too.

    Returns:
      ``True`` when some exception of the chain is a full disk.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        text = str(exc).lower()
        if any(m in text for m in _FULL_MARKERS):
            return True
        if "resource_exhausted" in text and "writ" in text and "memory" not in text:
            return True  # TensorStore's failed write; not XLA's out-of-memory
        exc = exc.__cause__ or exc.__context__
    return False


def disk_full_error(what: str, run_dir: str | Path, last_good: int | None) -> DiskFullError:
    """The :class:`DiskFullError` of a failed write.

    Args:
      what: what failed, e.g. ``"saving checkpoint 8"`` or ``"writing metrics.jsonl"``.
      run_dir: the run directory.
      last_good: the newest intact checkpoint on disk (``None``: none yet).

    Returns:
      The error, whose message names ``what``, the last good checkpoint and the resume command.
    """
    run_dir = Path(run_dir)
    if last_good is None:
        then = "no checkpoint was written yet; free space and start the run again"
    else:
        then = (f"the last good checkpoint is {last_good}; free space, then resume: "
                f"{resume_command(run_dir)}")
    return DiskFullError(f"the disk is full: {what} in {run_dir} failed; {then}")


def quiet_disk_full_logs():
    """Drop, for a ``with`` block, the ``absl`` log records (orbax's writer threads) that report
    a write failed for want of space or a writer stopped after one: the caller raises one
    :class:`DiskFullError` line for all of them. Other records pass.

    Returns:
      The context manager.
    """

    def about_a_full_disk(record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[1] is not None \
                and is_disk_full(record.exc_info[1]):
            return True
        low = record.getMessage().lower()
        return (any(m in low for m in _FULL_MARKERS) or
                ("resource_exhausted" in low and "writ" in low) or
                "cannot schedule new futures after shutdown" in low)

    return _logs.dropping(about_a_full_disk)


def resume_command(run_dir: str | Path) -> str:
    """The command that continues the run in ``run_dir`` (for the one-line messages).

    Args:
      run_dir: the run directory.

    Returns:
      ``python examples/train.py --run-dir RUN_DIR --resume`` with ``RUN_DIR`` shell-quoted.
    """
    return f"python examples/train.py --run-dir {shlex.quote(str(run_dir))} --resume"


class StopRequest:
    """What :func:`stop_signals` records: ``signum`` is ``None`` until a stop signal arrives,
    then its number (``signal.SIGTERM`` or ``signal.SIGINT``)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    @property
    def name(self) -> str:
        """The signal's name (``"SIGTERM"``), or ``""`` before one arrived."""
        return signal.Signals(self.signum).name if self.signum is not None else ""


@contextlib.contextmanager
def stop_signals(signals: tuple[int, ...] = (signal.SIGTERM, signal.SIGINT)
                 ) -> Iterator[StopRequest]:
    """Turn the first stop signal into a request the caller acts on between steps.

    The first of ``signals`` sets the request's ``signum`` and prints one line on stderr; the
    second (any of them) puts the previous handlers back and raises that signal again, which
    ends the process at once (SIGTERM's default) or raises ``KeyboardInterrupt`` (SIGINT's).
    The previous handlers are restored on exit. Off the main thread, where Python cannot
    install handlers, nothing is installed and the request never fires.

    Args:
      signals: the signal numbers to catch.

    Yields:
      The :class:`StopRequest` to poll.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {s: signal.getsignal(s) for s in signals}

    def restore() -> None:
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)

    def on_signal(signum, frame) -> None:
        if request.signum is not None:  # the second: at once
            restore()
            signal.raise_signal(signum)
            return
        request.signum = signum
        print(f"{signal.Signals(signum).name}: finishing this iteration, then a checkpoint and "
              f"exit (send it again to stop at once)", file=sys.stderr, flush=True)

    for s in signals:
        signal.signal(s, on_signal)
    try:
        yield request
    finally:
        restore()
