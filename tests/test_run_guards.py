"""A run directory's guards (``jaxloco.rundir``): one training process at a time, and one clear
line when the disk fills during a run.

The lock cases use a real second process that holds the lock (``_Holder``), since ``flock`` locks
belong to processes; the full-disk cases inject the error at the write (``OSError(ENOSPC)``, or
the ``RESOURCE_EXHAUSTED`` error that orbax's TensorStore writer raises), and one case fills a
real small filesystem where this machine lets the test mount one. The runs use ``ToyEnv``.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_training import ToyEnv, toy_config

from jaxloco import checkpoint, rundir, training
from jaxloco.policy import load_policy
from jaxloco.scripts import train as train_script

ROOT = Path(__file__).resolve().parents[1]


class _Holder:
    """Another process that holds ``run_dir``'s lock until :meth:`stop` (or ``kill -9``)."""

    def __init__(self, run_dir: Path):
        code = textwrap.dedent(f"""
            import sys, time
            from jaxloco import rundir
            with rundir.hold({str(run_dir)!r}, "training"):
                print("held", flush=True)
                time.sleep(120)
        """)
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=ROOT)
        line = self.proc.stdout.readline()
        assert line.strip() == "held", self.proc.stderr.read()
        self.pid = self.proc.pid

    def kill9(self) -> None:
        os.kill(self.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)


def _error_lines(capsys) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error:")]


# --------------------------------------------------------------------------------------------
# Two runs in one directory
# --------------------------------------------------------------------------------------------


def test_the_lock_is_exclusive_and_released_on_exit(tmp_path):
    # law: while one hold is open a second fails (same process too); after it closes, the next
    # succeeds and the lock file is gone; a directory the hold created is removed if left empty
    d = tmp_path / "new"
    with rundir.hold(d):
        assert (d / rundir.LOCK_NAME).is_file()
        with pytest.raises(rundir.RunBusyError, match="already held by this process"):
            with rundir.hold(d):
                pass
    assert not d.exists()
    (d / "x").mkdir(parents=True)
    with pytest.raises(KeyError):
        with rundir.hold(d):
            raise KeyError("any error")
    assert not (d / rundir.LOCK_NAME).exists() and rundir.holder(d) is None
    with rundir.hold(d):
        pass


@pytest.mark.slow
def test_a_second_training_of_a_run_in_progress_is_refused_naming_the_holder(run, tmp_path,
                                                                            capsys):
    # was: a second start 8 s after the first (still compiling, no checkpoint yet) ran to the
    # end beside it, both writing config.json, metrics.jsonl and checkpoints/
    fresh = tmp_path / "fresh"
    holders = [_Holder(fresh), _Holder(run)]
    try:
        with pytest.raises(rundir.RunBusyError, match=f"in use: pid {holders[0].pid} "):
            training.train(toy_config(iterations=2), fresh, progress=False, env=ToyEnv())
        assert sorted(p.name for p in fresh.iterdir()) == [rundir.LOCK_NAME]  # nothing written
        before = (run / "metrics.jsonl").read_text()
        with pytest.raises(rundir.RunBusyError, match=f"pid {holders[1].pid} .*training since"):
            training.train(toy_config(iterations=6), run, resume=True, progress=False,
                           env=ToyEnv())
        assert (run / "metrics.jsonl").read_text() == before
        assert train_script.main(["--resume", "--run-dir", str(run)]) == 2  # --resume too
        [line] = _error_lines(capsys)
        assert f"is in use: pid {holders[1].pid}" in line and "Traceback" not in line
        assert rundir.holder(run).pid == holders[1].pid
    finally:
        for h in holders:
            h.stop()
    assert rundir.holder(run) is None  # a terminated holder released it


@pytest.mark.slow
def test_a_lock_left_by_a_killed_run_is_taken_over_with_one_line(tmp_path, capsys):
    d = tmp_path / "run"
    holder = _Holder(d)
    holder.kill9()
    assert (d / rundir.LOCK_NAME).is_file() and rundir.holder(d) is None  # stale, not held
    result = training.train(toy_config(iterations=2), d, progress=False, env=ToyEnv())
    assert result.iterations == 2
    out = capsys.readouterr().out
    assert f"took over {rundir.LOCK_NAME} of pid {holder.pid} " in out
    assert "ended without releasing it" in out
    assert not (d / rundir.LOCK_NAME).exists()  # released at the end of the run


@pytest.mark.slow
def test_loading_a_run_being_trained_reads_its_newest_complete_checkpoint_and_says_so(run,
                                                                                       capsys):
    partial = run / "checkpoints" / "6.orbax-checkpoint-tmp"  # a save under way
    partial.mkdir()
    holder = _Holder(run)
    try:
        policy = load_policy(run)
    finally:
        holder.stop()
    assert policy.step == 4
    err = capsys.readouterr().err
    assert f"being trained now by pid {holder.pid}" in err
    assert "read its newest complete checkpoint 4" in err
    load_policy(run)  # nobody trains it now: nothing said
    assert "being trained" not in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# A disk that fills during a run
# --------------------------------------------------------------------------------------------

_ORBAX_FULL = ('RESOURCE_EXHAUSTED: Failed writing: "checkpoints/8.orbax-checkpoint-tmp/'
               'train_state/d/1f": Failed to write 775 bytes to file 9: No space left on '
               "device [os_error_code='28']")


@pytest.mark.parametrize("error, full", [
    (OSError(errno.ENOSPC, "No space left on device"), True),
    (OSError(errno.EDQUOT, "Disk quota exceeded"), True),
    (ValueError(_ORBAX_FULL), True),
    (ValueError("RESOURCE_EXHAUSTED: Error writing local file x"), True),
    (RuntimeError("wrapped"), True),  # raised while handling an ENOSPC (chained)
    (ValueError("RESOURCE_EXHAUSTED: Out of memory while trying to allocate 8.00GiB"), False),
    (OSError(errno.EACCES, "Permission denied"), False),
    (ValueError("bad value"), False),
])
def test_is_disk_full_knows_a_write_that_ran_out_of_space(error, full):
    # law: ENOSPC / EDQUOT, TensorStore's failed writes and their chains are full disks; XLA's
    # out-of-memory (also RESOURCE_EXHAUSTED) and other OS errors are not
    if str(error) == "wrapped":
        error.__context__ = OSError(errno.ENOSPC, "No space left on device")
    assert rundir.is_disk_full(error) is full


@pytest.mark.slow
def test_a_full_disk_during_a_checkpoint_save_stops_with_one_line_and_resumes(run, monkeypatch):
    # was: rc 1 and 224 lines of log with three tracebacks ending in orbax's RESOURCE_EXHAUSTED
    real = checkpoint.save_carry

    def full_at_8(manager, step, carry, meta=None):
        if step < 8:
            return real(manager, step, carry, meta)
        partial = run / "checkpoints" / f"{step}.orbax-checkpoint-tmp"
        (partial / "train_state").mkdir(parents=True)  # what orbax leaves of a failed save
        raise ValueError(_ORBAX_FULL)

    monkeypatch.setattr(checkpoint, "save_carry", full_at_8)
    with pytest.raises(rundir.DiskFullError) as failed:
        training.train(toy_config(iterations=12, checkpoint_every=2), run, resume=True,
                       progress=False, env=ToyEnv())
    message = str(failed.value)
    assert failed.value.errno == errno.ENOSPC and "\n" not in message
    assert message.startswith(f"the disk is full: saving checkpoint 8 in {run} failed")
    assert "the last good checkpoint is 6" in message
    assert f"python examples/train.py --run-dir {run} --resume" in message
    assert not list((run / "checkpoints").glob("*.orbax-checkpoint-tmp"))  # space given back
    assert checkpoint.checkpoint_steps(run) == [2, 4, 6]
    assert rundir.holder(run) is None and not (run / rundir.LOCK_NAME).exists()
    monkeypatch.setattr(checkpoint, "save_carry", real)  # space freed: the resume goes on
    result = training.train(toy_config(iterations=10, checkpoint_every=2), run, resume=True,
                            progress=False, env=ToyEnv())
    assert result.iterations == 10 and len(result.history) == 4  # 6 -> 10


@pytest.mark.slow
def test_a_full_disk_while_writing_metrics_names_metrics_and_the_last_checkpoint(run,
                                                                                 monkeypatch):
    real_open = Path.open

    def open_(self, mode="r", *args, **kwargs):
        if self.name == "metrics.jsonl" and "a" in mode:
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return real_open(self, mode, *args, **kwargs)

    monkeypatch.setattr(Path, "open", open_)
    with pytest.raises(rundir.DiskFullError,
                       match=r"writing metrics.jsonl in .* failed; the last good checkpoint is 4"):
        training.train(toy_config(iterations=8, checkpoint_every=2), run, resume=True,
                       progress=False, env=ToyEnv())


@pytest.mark.slow
def test_a_full_disk_in_tensorboards_writer_thread_is_the_same_one_line(run, monkeypatch,
                                                                        capsys):
    from tensorboardX import record_writer

    real, calls = record_writer.RecordWriter.write, []

    def full_after_the_header(self, data):
        calls.append(len(data))
        if len(calls) == 1:  # the event file's header, written as the writer opens
            return real(self, data)
        raise OSError(errno.ENOSPC, "No space left on device")  # the writer thread's events

    monkeypatch.setattr(record_writer.RecordWriter, "write", full_after_the_header)
    with pytest.raises(rundir.DiskFullError, match=r"writing TensorBoard events \(tb/\)"):
        training.train(toy_config(iterations=8, checkpoint_every=2), run, resume=True,
                       progress=False, env=ToyEnv())
    assert "Exception in thread" not in capsys.readouterr().err  # recorded, not printed


def test_the_train_cli_turns_a_full_disk_into_one_error_line_and_exit_2(tmp_path, monkeypatch,
                                                                        capsys):
    def full(config, run_dir, **kwargs):
        raise rundir.disk_full_error("saving checkpoint 8", run_dir, 6)

    monkeypatch.setattr(training, "train", full)
    assert train_script.main(["--run-dir", str(tmp_path / "r"), "--no-progress"]) == 2
    [line] = _error_lines(capsys)
    assert line.startswith("error: the disk is full: saving checkpoint 8")


@pytest.mark.slow
def test_a_real_small_filesystem_that_fills_gives_one_line(tmp_path):
    """The full path, orbax's writer threads included, on a 600 KB tmpfs filled to about 250 KB
    free; needs a machine that lets this process mount one (root with CAP_SYS_ADMIN)."""
    small = tmp_path / "small"
    small.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(small)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("mounting a small tmpfs is not permitted here; the injected cases above "
                    "cover the same paths")
    try:
        (small / "fill").write_bytes(b"\0" * 350_000)
        script = textwrap.dedent(f"""
            import sys
            sys.path.insert(0, {str(ROOT / "tests")!r})
            from test_training import ToyEnv, toy_config
            from jaxloco import rundir, training
            try:
                training.train(toy_config(iterations=60, checkpoint_every=2),
                               {str(small / "run")!r}, progress=False, env=ToyEnv())
            except rundir.DiskFullError as e:
                print("error:", e, file=sys.stderr)
                sys.exit(2)
        """)
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              cwd=ROOT, env={**os.environ, "JAX_PLATFORMS": "cpu"}, timeout=600)
        assert done.returncode == 2, done.stderr[-3000:]
        err = [ln for ln in done.stderr.splitlines()
               if ln.strip() and "Warning" not in ln and "np.nanmax" not in ln]
        assert len(err) == 1 and err[0].startswith("error: the disk is full: "), err[:20]
        steps = checkpoint.checkpoint_steps(small / "run")
        assert not list((small / "run" / "checkpoints").glob("*.orbax-checkpoint-tmp"))
        if steps:
            assert f"the last good checkpoint is {steps[-1]}" in err[0]
    finally:
        subprocess.run(["umount", str(small)], capture_output=True)


# --------------------------------------------------------------------------------------------
# Stop signals (a scheduler's SIGTERM, Ctrl-C)
# --------------------------------------------------------------------------------------------


def _wait_for(predicate, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def _metrics_rows(run_dir: Path) -> int:
    path = run_dir / "metrics.jsonl"
    return len(path.read_text().splitlines()) if path.exists() else 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_finishes_the_iteration_checkpoints_and_exits_128_plus_it(tmp_path, sig):
    # law: on SIGTERM / SIGINT a run ends after the iteration under way with a checkpoint of
    # exactly the iterations done, one line naming the resume command, exit status 128 + N; the
    # resume continues from that checkpoint.
    run_dir = tmp_path / "run"
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from test_training import ToyEnv, toy_config
        from jaxloco import training
        r = training.train(toy_config(iterations=100000, checkpoint_every=100000),
                           {str(run_dir)!r}, progress=False, env=ToyEnv())
        sys.exit(128 + r.signal if r.signal is not None else 0)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "JAX_PLATFORMS": "cpu"})
    try:
        _wait_for(lambda: _metrics_rows(run_dir) >= 3 or proc.poll() is not None)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err[-2000:]
    name = signal.Signals(sig).name
    assert f"{name}: finishing this iteration" in err
    done = _metrics_rows(run_dir)
    steps = checkpoint.checkpoint_steps(run_dir)
    assert steps == [done], (steps, done)  # the checkpoint holds every iteration logged
    lines = [ln for ln in out.splitlines() if ln.startswith(f"{name}: stopped")]
    assert len(lines) == 1, out[-2000:]
    assert f"checkpoint {done} written; resume: python examples/train.py --run-dir" in lines[0]
    again = training.train(toy_config(iterations=done + 2, checkpoint_every=100000), run_dir,
                           resume=True, progress=False, env=ToyEnv())
    assert again.iterations == done + 2 and len(again.history) == 2 and again.signal is None


def test_a_second_stop_signal_ends_the_process_at_once(tmp_path):
    # law: the first SIGTERM only sets the request; the second restores the default action and
    # the process ends by that signal, without waiting for the work under way.
    code = textwrap.dedent("""
        import sys, time
        from jaxloco import rundir
        with rundir.stop_signals() as stop:
            print("ready", flush=True)
            while stop.signum is None:
                time.sleep(0.01)
            print("requested", stop.name, flush=True)
            time.sleep(120)  # the long work a second signal must not wait for
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGTERM)
        assert proc.stdout.readline().strip() == "requested SIGTERM"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
        assert time.monotonic() - t0 < 10
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGTERM


def test_the_stop_request_restores_the_previous_handlers():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    with rundir.stop_signals() as stop:
        assert stop.signum is None and stop.name == ""
        assert signal.getsignal(signal.SIGTERM) is not before[0]
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before
