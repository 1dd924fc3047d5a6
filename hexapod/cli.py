"""The `hexapod` command. Each subcommand lives in its own module `hexapod/<name>.py` with a
`register(subparsers)` function that adds its parser and sets `func` (returns an exit code)."""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = ("up", "run", "router", "config", "bench", "replay", "report")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hexapod",
        description="Hexapod guidance and control stack: every control layer its own process "
        "on Zenoh, the same software in pybullet and on the robot.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"hexapod.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"hexapod.{name}":
                raise
            continue
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
