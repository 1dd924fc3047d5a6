"""A fork server for the supervisor: one interpreter that has imported what every service
imports (PRELOAD) and forks each service process from there, so a service starts without
importing numpy, Zenoh and `shared` again (~0.2 CPU-s a process). Every service is still its own
process: started, signalled, restarted and reaped one by one (D31).

The server never opens a Zenoh session or starts a thread (a fork copies one thread only), so
each child opens its own. It speaks lines on its stdin and stdout: a request is one JSON
object {argv, env, cwd, log}; the answer `pid N`; each exit `exit N CODE` (CODE as
`subprocess.Popen.returncode`: negative, a signal). At end of input it reaps what has exited
and exits; a child left running then finds itself orphaned and ends (`BusOptions.orphaned`).

    python -m hexapod.forkserver   (started by `Supervisor(fork_server=True)`)
"""

from __future__ import annotations

import atexit
import json
import os
import runpy
import select
import signal
import subprocess
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import IO, Any

# Imported once here, inherited by every child (a module imported later is the child's own).
PRELOAD = ("services", "numpy", "zenoh", "msgpack", "yaml", "shared.runtime", "shared.scenario")
EXIT_CRASH = 1  # a child whose module raised, or exited with a text
WAIT_POLL_S = 0.01  # s, how often `Forked.wait` looks for the exit


def _child(request: dict[str, Any], wake_fds: tuple[int, int]) -> None:
    """In the forked child: the process `python -m MODULE ARGS` would be, then exit."""
    code = EXIT_CRASH
    try:
        for fd in wake_fds:
            os.close(fd)
        os.setsid()  # a session of its own, as the supervisor's Popen gives
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a new interpreter
        os.chdir(request["cwd"])
        log = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        for fd, to in ((null, 0), (log, 1), (log, 2)):  # the server's pipes are replaced
            os.dup2(fd, to)
        os.close(log)
        os.close(null)
        os.environ.clear()
        os.environ.update(request["env"], HEXAPOD_SUPERVISOR_PID=str(os.getppid()))
        try:
            _run(request["argv"])
            code = 0
        except SystemExit as exc:
            code = _exit_code(exc)
        atexit._run_exitfuncs()  # as an interpreter's exit does (logging, multiprocessing)
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _exit_code(exc: SystemExit) -> int:
    """The exit code of a `SystemExit`, its text (`sys.exit("...")`) on stderr, as the
    interpreter does."""
    if exc.code is None or isinstance(exc.code, int):
        return exc.code or 0
    print(exc.code, file=sys.stderr)
    return EXIT_CRASH


def _run(argv: list[str]) -> None:
    """What `python -m MODULE ARGS` or `python -c CODE ARGS` runs (argv[0] the interpreter)."""
    flag, what, args = argv[1], argv[2], argv[3:]
    if flag == "-m":
        sys.argv = [what, *args]
        runpy.run_module(what, run_name="__main__", alter_sys=True)
    elif flag == "-c":
        sys.argv = ["-c", *args]
        exec(compile(what, "<string>", "exec"), {"__name__": "__main__"})
    else:
        raise ValueError(f"hexapod fork server: runs -m or -c, not {flag}")


def _returncode(status: int) -> int:
    return -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)


def _reap(out: IO[str]) -> None:
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        out.write(f"exit {pid} {_returncode(status)}\n")
        out.flush()


def serve() -> int:
    """The server loop: fork on each request line, report exits, stop at end of input."""
    for name in PRELOAD:  # `services` first: it sets one BLAS thread (D25) before numpy
        __import__(name)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # wakes the select below
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the supervisor stops us by closing stdin
    inp, out = sys.stdin.fileno(), sys.stdout
    pending = b""  # read unbuffered: a buffered reader's read-ahead would hide lines from select
    while True:
        ready, _, _ = select.select([inp, wake_r], [], [])
        if wake_r in ready:
            os.read(wake_r, 4096)
            _reap(out)
        if inp not in ready:
            continue
        data = os.read(inp, 65536)
        if not data:
            _reap(out)
            return 0
        *lines, pending = (pending + data).split(b"\n")
        for line in lines:
            pid = os.fork()
            if pid == 0:
                _child(json.loads(line), (wake_r, wake_w))
            out.write(f"pid {pid}\n")
            out.flush()


class ForkServer:
    """The supervisor's end: starts the server, asks it for children, hears their exits."""

    def __init__(self, env: dict[str, str], cwd: Path) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "hexapod.forkserver"],
            env=env,
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,
            text=True,
        )
        self._lock = threading.Lock()
        self._pids: list[int] = []
        self._got_pid = threading.Condition(self._lock)
        self.exits: dict[int, int] = {}
        threading.Thread(target=self._read, name="forkserver", daemon=True).start()

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            what, pid, *code = line.split()
            with self._lock:
                if what == "pid":
                    self._pids.append(int(pid))
                    self._got_pid.notify_all()
                else:
                    self.exits[int(pid)] = int(code[0])

    def spawn(self, argv: list[str], env: dict[str, str], cwd: Path, log: Path) -> Forked:
        """A child running `argv` ([python, -m MODULE | -c CODE, args...]) with its output in
        `log`."""
        request = {"argv": argv, "env": env, "cwd": str(cwd), "log": str(log)}
        with self._lock:
            assert self._proc.stdin is not None
            self._proc.stdin.write(json.dumps(request) + "\n")
            self._proc.stdin.flush()
            while not self._pids:
                if self._proc.poll() is not None:
                    raise OSError("hexapod fork server: gone")
                self._got_pid.wait(1.0)
            return Forked(self._pids.pop(0), self)

    def close(self) -> None:
        """End the server once its children have exited, and reap it (its CPU, and that of
        the children it reaped, count in ours)."""
        if self._proc.stdin is not None:
            self._proc.stdin.close()
        self._proc.wait()


class Forked:
    """A child of the fork server with the part of `subprocess.Popen` the supervisor uses."""

    def __init__(self, pid: int, server: ForkServer) -> None:
        self.pid = pid
        self._server = server
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._server.exits.get(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout or 0.0)
            time.sleep(WAIT_POLL_S)
        return self.returncode  # type: ignore[return-value]

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


if __name__ == "__main__":
    raise SystemExit(serve())
