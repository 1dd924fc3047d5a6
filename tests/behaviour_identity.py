"""Prove a restructuring changed no behaviour: every scenario's summary and `hexapod replay
--verify` output, captured from two code trees, compared to the bit (minus what the wall clock
decides, `determinism_support.comparable`).

    python tests/behaviour_identity.py capture OUT [SCENARIO ...]   # from the tree at cwd
    python tests/behaviour_identity.py verify-against BASE OUT      # verify BASE's logs here
    python tests/behaviour_identity.py compare BASE OUT             # exit 1 on any difference

`capture` runs each scenario (`hexapod run NAME --summary OUT/NAME.json --record OUT/NAME.mcap`)
and re-runs every controller against its own recording (`OUT/NAME.verify.txt`);
`verify-against` re-runs this tree's controllers against the other tree's recordings
(`OUT/NAME.cross.txt`), which must report what that tree's own verify reported."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from determinism_support import differences

CONTROLLERS = ("guidance", "tilt", "planner", "height", "legs")


def _hexapod(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "hexapod", *args], capture_output=True, text=True)


def _verify(log: Path, out: Path) -> int:
    """The verify report (stdout) of `log`, the progress and process lines left out."""
    done = _hexapod("replay", str(log), "--verify", *CONTROLLERS)
    out.write_text(f"exit {done.returncode}\n{done.stdout}")
    return done.returncode


def capture(out: Path, names: list[str]) -> int:
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    for name in names:
        t0 = time.monotonic()
        summary, log = out / f"{name}.json", out / f"{name}.mcap"
        run = _hexapod("run", name, "--quiet", "--overwrite", "--summary", str(summary),
                       "--record", str(log))  # fmt: skip
        verify = _verify(log, out / f"{name}.verify.txt")
        failed += bool(run.returncode or verify)
        print(f"{name}: run exit {run.returncode}, verify exit {verify} "
              f"({time.monotonic() - t0:.0f} s)", flush=True)  # fmt: skip
    return 1 if failed else 0


def verify_against(base: Path, out: Path) -> int:
    failed = 0
    for log in sorted(base.glob("*.mcap")):
        failed += bool(_verify(log, out / f"{log.stem}.cross.txt"))
        print(f"{log.stem}: verified against {base.name}", flush=True)
    return 1 if failed else 0


def _report(path: Path) -> str:
    """A verify report without the line naming the log file (its directory differs) and
    without any captured stderr (progress)."""
    text = path.read_text().split("\n--stderr--", 1)[0]
    return "\n".join(line for line in text.strip().splitlines() if " against " not in line)


def compare(base: Path, out: Path) -> int:
    bad = 0
    for summary in sorted(base.glob("*.json")):
        name, other = summary.stem, out / summary.name
        if not other.exists():
            print(f"{name}: no summary in {out}")
            bad += 1
            continue
        diff = differences(json.loads(summary.read_text()), json.loads(other.read_text()))
        reports = [(kind, base / f"{name}.verify.txt", out / f"{name}.{kind}.txt")
                   for kind in ("verify", "cross")]  # fmt: skip
        same = [kind for kind, a, b in reports if b.exists() and _report(a) == _report(b)]
        differ = [kind for kind, _, b in reports if b.exists() and kind not in same]
        bad += bool(diff or differ)
        status = "identical" if not (diff or differ) else "DIFFERENT"
        print(f"{name}: summary {status} ({len(diff)} fields differ), verify reports identical: "
              f"{', '.join(same) or '-'}; differ: {', '.join(differ) or '-'}")  # fmt: skip
        for line in diff:
            print(f"    {line}")
    return 1 if bad else 0


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "capture":
        names = argv[2:] or sorted(p.stem for p in Path("scenarios").glob("*.yaml"))
        return capture(Path(argv[1]), names)
    if len(argv) == 3 and argv[0] in ("compare", "verify-against"):
        fn = compare if argv[0] == "compare" else verify_against
        return fn(Path(argv[1]), Path(argv[2]))
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
