"""Process supervision for `hexapod up` and `hexapod run`: every service its own OS process,
a dead one reported and restarted within a second (repeated crashes back off), a service that
cannot start (exit 2, a config or usage error) reported once and left down, all stopped
cleanly on request."""

from __future__ import annotations

import enum
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from hexapod.forkserver import Forked, ForkServer

ROOT = Path(__file__).resolve().parent.parent
SERVICES = ("recorder", "guidance", "tilt", "height", "planner", "legs", "viz", "sim")
HARDWARE_SERVICES = ("hw_gateway",)
POLL_S = 0.05
STOP_GRACE_S = 5.0
RESTART_BACKOFF_S = 0.5  # s, the second restart of a crash series; doubles with each crash
RESTART_BACKOFF_MAX_S = 8.0  # s, the cap of the back-off
HEALTHY_S = 10.0  # s running: the child counts as healthy, its crash series ends
USAGE_EXIT = 2  # a usage, config or input-file error: restarting cannot help
STOP_LAST = ("recorder", "router")  # stopped after the other children, in this order


class ChildState(enum.Enum):
    """Life of a supervised process."""

    RUNNING = "running"  # started and not seen to exit
    RESTARTING = "restarting"  # died unexpectedly; restarts after its backoff
    FINISHED = "finished"  # exited 0 on its own and is not restarted (a sim at the end of a run)
    FAILED = "failed"  # died (non-zero exit or signal) and must not restart (restart=False)
    GAVE_UP = "gave_up"  # exited 2 before it ran HEALTHY_S: a config error; not restarted
    STOPPED = "stopped"  # stopped by the supervisor

    @property
    def ended(self) -> bool:
        """The child will not run again unless started by hand."""
        return self in (ChildState.FINISHED, ChildState.FAILED, ChildState.GAVE_UP)


@dataclass
class Child:
    name: str
    argv: list[str]
    restart: bool = True
    proc: subprocess.Popen[bytes] | Forked | None = None
    state: ChildState = ChildState.STOPPED
    restarts: int = 0
    pids: list[int] = field(default_factory=list)
    next_start: float = 0.0  # monotonic s of the pending restart
    started_at: float = 0.0  # monotonic s of the latest start
    crashes: int = 0  # consecutive crashes, each within HEALTHY_S of its start
    exit_code: int | None = None  # of the latest exit; negative: the signal number

    def how(self) -> str:
        """How the latest exit happened (`exit_text`)."""
        return exit_text(self.exit_code)


def exit_text(code: int | None) -> str:
    """A process's return code as "exit code N" or "signal NAME"."""
    if code is not None and code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def restart_delay(crashes: int) -> float:
    """Seconds before restarting a child after its `crashes`-th crash in a row: the first at
    once (a killed service is back within a second), then doubling up to the cap."""
    if crashes <= 1:
        return 0.0
    return min(RESTART_BACKOFF_MAX_S, RESTART_BACKOFF_S * 2.0 ** (crashes - 2))


def service_argv(name: str, extra: list[str]) -> list[str]:
    module = "hexapod" if name == "router" else f"services.{name}"
    return [sys.executable, "-m", module, *(["router"] if name == "router" else []), *extra]


class Supervisor:
    """Starts children in order, restarts the dead, stops all in reverse order."""

    def __init__(
        self,
        env: dict[str, str] | None = None,
        report: Callable[[str], None] | None = None,
        log_dir: Path | None = None,
        healthy_s: float = HEALTHY_S,
        fork_server: bool = False,
    ) -> None:
        """`fork_server` (with a `log_dir`): children forked from one pre-imported
        interpreter (`hexapod.forkserver`) instead of started afresh."""
        self.env = dict(
            os.environ if env is None else env,
            PYTHONUNBUFFERED="1",
            HEXAPOD_SUPERVISOR_PID=str(os.getpid()),
        )
        self.report = report or (
            lambda text: print(f"hexapod: {text}", file=sys.stderr, flush=True)
        )
        self.log_dir = log_dir
        self.healthy_s = healthy_s
        self.children: list[Child] = []
        self.fork_server = fork_server and log_dir is not None
        self._server: ForkServer | None = None

    def add(self, name: str, extra: list[str] | None = None, restart: bool = True) -> Child:
        child = Child(name, service_argv(name, extra or []), restart)
        self.children.append(child)
        return child

    def _spawn(self, child: Child) -> None:
        if self.fork_server and self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            if self._server is None:
                self._server = ForkServer(self.env, ROOT)
            log = self.log_dir / f"{child.name}.log"
            child.proc = self._server.spawn(child.argv, self.env, ROOT, log)
        else:
            child.proc = self._popen(child)
        child.pids.append(child.proc.pid)
        child.state = ChildState.RUNNING
        child.started_at = time.monotonic()

    def _popen(self, child: Child) -> subprocess.Popen[bytes]:
        out = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{child.name}.log", "ab")  # noqa: SIM115 (child owns it)
        # A session of its own: a Ctrl-C in the terminal reaches the supervisor only, which
        # stops the children in order (a child mid-import would die with a traceback).
        proc = subprocess.Popen(
            child.argv,
            env=self.env,
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT if out else None,
            start_new_session=True,
        )
        if out is not None:
            out.close()
        return proc

    def start(self, child: Child) -> None:
        self._spawn(child)
        self.report(f"started {child.name} (pid {child.proc.pid})")

    def start_all(self) -> None:
        for child in self.children:
            self.start(child)

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def log_path(self, child: Child) -> Path | None:
        return None if self.log_dir is None else self.log_dir / f"{child.name}.log"

    def _where(self, child: Child) -> str:
        path = self.log_path(child)
        return "" if path is None else f"; log {path}"

    def poll(self) -> None:
        """One supervision pass: notice exits, restart what should run."""
        now = time.monotonic()
        for c in self.children:
            if c.state is ChildState.RUNNING and c.proc is not None:
                code = c.proc.poll()
                if code is None:
                    continue
                self._exited(c, code, now)
            if c.state is ChildState.RESTARTING and now >= c.next_start:
                self._spawn(c)
                self.report(f"restarted {c.name} (pid {c.proc.pid}, restart {c.restarts})")

    def _exited(self, c: Child, code: int, now: float) -> None:
        """The next state of a child seen to exit with `code`."""
        c.exit_code = code
        healthy = now - c.started_at >= self.healthy_s
        if code == 0 and not c.restart:
            c.state = ChildState.FINISHED
        elif code == USAGE_EXIT and not healthy:
            c.state = ChildState.GAVE_UP
            self.report(
                f"{c.name} cannot start ({c.how()}: a config or usage error); "
                f"not restarted{self._where(c)}"
            )
        elif not c.restart:
            c.state = ChildState.FAILED
            self.report(f"{c.name} died ({c.how()}); not restarted{self._where(c)}")
        else:
            c.crashes = 1 if healthy else c.crashes + 1
            c.restarts += 1
            delay = restart_delay(c.crashes)
            c.state = ChildState.RESTARTING
            c.next_start = now + delay
            self.report(
                f"{c.name} died ({c.how()}); restarting" + (f" in {delay:.1f} s" if delay else "")
            )

    def ended(self, names: Iterable[str]) -> bool:
        """None of these children runs or will restart."""
        return all(self.child(n).state.ended for n in names)

    def supervise(self, until: Callable[[], bool]) -> None:
        while not until():
            self.poll()
            time.sleep(POLL_S)

    def stop_all(self) -> None:
        """SIGTERM in reverse start order, SIGKILL whoever outlives the grace period: the
        services first, then the recorder, which so records their last status, then the
        router that carried it (STOP_LAST)."""
        live = [c for c in reversed(self.children) if c.proc is not None and c.proc.poll() is None]
        waves = [[c for c in live if c.name not in STOP_LAST]]
        waves += [[c for c in live if c.name == name] for name in STOP_LAST]
        for wave in waves:
            self._stop(wave)
        for c in self.children:
            if not c.state.ended:
                c.state = ChildState.STOPPED
        if self._server is not None:
            self._server.close()
            self._server = None

    def _stop(self, children: list[Child]) -> None:
        for c in children:
            c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in children:
            try:
                c.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.report(f"{c.name} ignored SIGTERM; killing it")
                c.proc.kill()
                c.proc.wait()

    def processes(self) -> dict[str, dict[str, object]]:
        return {
            c.name: {
                "pid": c.pids[-1] if c.pids else None,
                "pids": c.pids,
                "restarts": c.restarts,
                "state": c.state.value,
            }
            for c in self.children
        }
