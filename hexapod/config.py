"""`hexapod config`: check a robot config file, print the defaults or the key reference."""

from __future__ import annotations

import argparse
import sys

from shared.config import ConfigError, default_yaml, describe, load_config


def docs_markdown() -> str:
    rows = [
        "# Robot config reference",
        "",
        "Generated from `shared/config.py` (`make docs`). The file is `config/robot.yaml`;",
        "`hexapod config --check FILE` validates one. Every key states its unit.",
        "",
        "| key | type | default | range / unit | meaning |",
        "| --- | --- | --- | --- | --- |",
    ]
    rows += [f"| `{k}` | {t} | `{d}` | {r} | {doc} |" for k, t, d, r, doc in describe()]
    return "\n".join(rows) + "\n"


def cmd_config(args: argparse.Namespace) -> int:
    if args.docs:
        sys.stdout.write(docs_markdown())
        return 0
    if args.defaults:
        sys.stdout.write(default_yaml())
        return 0
    try:
        cfg = load_config(args.check)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.check or 'config/robot.yaml'}: ok (robot {cfg.name})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "config", help="check the robot config or print its reference", description=__doc__
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--check", metavar="FILE", help="validate FILE (default config/robot.yaml)")
    g.add_argument("--defaults", action="store_true", help="print the default config YAML")
    g.add_argument("--docs", action="store_true", help="print the key reference (Markdown)")
    p.set_defaults(func=cmd_config)
