"""Process supervision for `hexapod up` and `hexapod run`: every service its own OS process,
a dead one reported and restarted within a second, all stopped cleanly on request."""

from __future__ import annotations

import enum
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SERVICES = ("recorder", "guidance", "tilt", "height", "planner", "legs", "viz", "sim")
HARDWARE_SERVICES = ("hw_gateway",)
POLL_S = 0.05
STOP_GRACE_S = 5.0
RESTART_BACKOFF_MAX_S = 5.0


class ChildState(enum.Enum):
    """Life of a supervised process."""

    RUNNING = "running"  # started and not seen to exit
    RESTARTING = "restarting"  # died unexpectedly; restarts after its backoff
    FINISHED = "finished"  # exited 0 on its own and is not restarted (a sim at the end of a run)
    STOPPED = "stopped"  # stopped by the supervisor


@dataclass
class Child:
    name: str
    argv: list[str]
    restart: bool = True
    proc: subprocess.Popen[bytes] | None = None
    state: ChildState = ChildState.STOPPED
    restarts: int = 0
    pids: list[int] = field(default_factory=list)
    next_start: float = 0.0
    exit_code: int | None = None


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
    ) -> None:
        self.env = dict(
            os.environ if env is None else env,
            PYTHONUNBUFFERED="1",
            HEXAPOD_SUPERVISOR_PID=str(os.getpid()),
        )
        self.report = report or (
            lambda text: print(f"hexapod: {text}", file=sys.stderr, flush=True)
        )
        self.log_dir = log_dir
        self.children: list[Child] = []

    def add(self, name: str, extra: list[str] | None = None, restart: bool = True) -> Child:
        child = Child(name, service_argv(name, extra or []), restart)
        self.children.append(child)
        return child

    def _spawn(self, child: Child) -> None:
        out = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = open(self.log_dir / f"{child.name}.log", "ab")  # noqa: SIM115 (child owns it)
        child.proc = subprocess.Popen(
            child.argv,
            env=self.env,
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT if out else None,
        )
        if out is not None:
            out.close()
        child.pids.append(child.proc.pid)
        child.state = ChildState.RUNNING

    def start(self, child: Child) -> None:
        self._spawn(child)
        self.report(f"started {child.name} (pid {child.proc.pid})")

    def start_all(self) -> None:
        for child in self.children:
            self.start(child)

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def poll(self) -> None:
        """One supervision pass: notice exits, restart what should run."""
        now = time.monotonic()
        for c in self.children:
            if c.state is ChildState.RUNNING and c.proc is not None:
                code = c.proc.poll()
                if code is None:
                    continue
                c.exit_code = code
                if code == 0 and not c.restart:
                    c.state = ChildState.FINISHED
                    continue
                why = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
                c.state = ChildState.RESTARTING
                c.restarts += 1
                # First restart at once (the 1 s promise); repeated crashes back off.
                delay = min(RESTART_BACKOFF_MAX_S, 0.0 if c.restarts == 1 else 0.5 * c.restarts)
                c.next_start = now + delay
                self.report(
                    f"{c.name} died ({why}); restarting" + (f" in {delay:.1f} s" if delay else "")
                )
            if c.state is ChildState.RESTARTING and now >= c.next_start:
                self._spawn(c)
                self.report(f"restarted {c.name} (pid {c.proc.pid}, restart {c.restarts})")

    def supervise(self, until: Callable[[], bool]) -> None:
        while not until():
            self.poll()
            time.sleep(POLL_S)

    def stop_all(self) -> None:
        """SIGTERM in reverse start order, SIGKILL whoever outlives the grace period."""
        live = [c for c in reversed(self.children) if c.proc is not None and c.proc.poll() is None]
        for c in live:
            c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in live:
            try:
                c.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.report(f"{c.name} ignored SIGTERM; killing it")
                c.proc.kill()
                c.proc.wait()
        for c in self.children:
            if c.state is not ChildState.FINISHED:
                c.state = ChildState.STOPPED

    def processes(self) -> dict[str, dict[str, object]]:
        return {
            c.name: {"pid": c.pids[-1] if c.pids else None, "pids": c.pids, "restarts": c.restarts}
            for c in self.children
        }
