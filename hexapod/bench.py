"""`hexapod bench`: benchmarks, reported and never asserted (DEVELOPERS.md)."""

from __future__ import annotations

import argparse
import subprocess
import sys

from hexapod.supervisor import ROOT

BENCHES = {"height": "services.height.bench"}


def cmd_bench(args: argparse.Namespace) -> int:
    argv = [sys.executable, "-m", BENCHES[args.name], *(["--json"] if args.json else [])]
    return subprocess.call(argv, cwd=ROOT)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark", description=__doc__)
    p.add_argument("name", choices=sorted(BENCHES), help="what to benchmark")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=cmd_bench)
