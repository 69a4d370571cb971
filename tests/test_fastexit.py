"""The command's quick exit: output flushed, exit handlers run, the code kept; other threads waited for."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap


def _run(body: str) -> subprocess.CompletedProcess:
    code = "import atexit, sys, threading, time\nfrom fdtde._util.fastexit import exit_now\n" + textwrap.dedent(body)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


def test_output_is_flushed_and_exit_handlers_run_before_the_process_ends():
    p = _run(
        """
        atexit.register(lambda: print("handler ran", file=sys.stderr))
        sys.stdout.write("partial line without a newline " * 1000)  # held in the buffer
        exit_now(3)
        print("never printed")
        """
    )
    assert p.returncode == 3
    assert p.stdout == "partial line without a newline " * 1000
    assert p.stderr.strip() == "handler ran"


def test_a_live_non_daemon_thread_is_waited_for(tmp_path):
    out = tmp_path / "late.txt"
    p = _run(
        f"""
        def late():
            time.sleep(0.3)
            open({str(out)!r}, "w").write("written")
        threading.Thread(target=late).start()
        exit_now(4)
        """
    )
    assert p.returncode == 4
    assert out.read_text() == "written"  # os._exit would have cut the thread off


def test_a_closed_pipe_does_not_raise():
    # the reader (`true`) is gone before the buffered line is flushed: the flush meets a broken pipe
    code = "import time; from fdtde._util.fastexit import exit_now; print('x' * 1000); time.sleep(0.5); exit_now(0)"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # the line must wait in the buffer
    p = subprocess.run(
        f'{sys.executable} -c "{code}" | true; exit ${{PIPESTATUS[0]}}',
        shell=True,
        executable="/bin/bash",
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""  # Python's own exit prints "Exception ignored ... BrokenPipeError" and exits 120


def test_the_command_line_ends_with_its_code(tmp_path):
    args = ["detect", str(tmp_path / "missing.mcap"), "--calibration", str(tmp_path / "c.json")]
    p = subprocess.run([sys.executable, "-m", "fdtde.cli", *args], capture_output=True, text=True, timeout=60)
    assert p.returncode == 3, p.stderr  # a bad input file, returned by main() and passed on by command()
    assert p.stderr.startswith("fdtde: error:") and len(p.stderr.strip().splitlines()) == 1


def test_pool_workers_answer_and_end_with_code_zero():
    from concurrent.futures import ProcessPoolExecutor

    from fdtde._util.fastexit import spawn_context

    pool = ProcessPoolExecutor(max_workers=2, mp_context=spawn_context())
    assert sorted(pool.map(abs, [-3, -1, 2, -5])) == [1, 2, 3, 5]  # a builtin: picklable by name
    procs = list(pool._processes.values())
    assert len(procs) == 2
    pool.shutdown(wait=True)
    assert [p.exitcode for p in procs] == [0, 0]  # os._exit(0) after the last call, not a signal or an error


def test_a_pool_worker_whose_target_raises_keeps_its_error_code():
    from fdtde._util.fastexit import spawn_context

    p = spawn_context().Process(target=divmod, args=(1, 0))  # ZeroDivisionError in the child
    p.start()
    p.join(60)
    assert p.exitcode == 1  # the quick end applies only when the target returned
