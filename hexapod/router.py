"""The local Zenoh hub (`hexapod router`): a router-mode session on `tcp/127.0.0.1:7447` that
the service peers connect to and learn each other from (gossip); data then flows peer to peer,
so it keeps flowing while the router restarts. On a robot and in Docker the `eclipse/zenoh`
router of the same version (`zenohd`) takes this place."""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading

import zenoh

from shared.config import ConfigError
from shared.runtime import BusOptions, zenoh_config


def run_router(config_file: str | None = None) -> int:
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        bus = BusOptions.from_env()
    except ConfigError as exc:
        print(f"router: {exc}", file=sys.stderr)
        return 2
    bus = dataclasses.replace(bus, zenoh_config=config_file or bus.zenoh_config)
    try:
        session = zenoh.open(zenoh_config("router", bus))
    except zenoh.ZError as exc:
        print(f"router: cannot listen on {bus.hub}: {exc}", file=sys.stderr)
        return 1
    print(f"router: listening on {bus.hub}", flush=True)
    while not stop.wait(1.0) and not bus.orphaned():
        pass
    session.close()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "router", help="run the local Zenoh hub the services connect to", description=__doc__
    )
    p.add_argument("--zenoh-config", help="Zenoh config file for the router")
    p.set_defaults(func=lambda a: run_router(a.zenoh_config))
