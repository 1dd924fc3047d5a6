"""`hexapod bench bus`: its tick graph is the key table's, and it measures every node."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import ROOT

from hexapod import benchbus
from shared import keys


def test_every_tick_key_is_the_key_tables_with_one_publisher_among_the_nodes() -> None:
    for suffix in benchbus.TICK_KEYS:
        assert suffix in keys.KEYS
        assert len([n for n in benchbus.WAITS if suffix in benchbus.outputs(n)]) == 1, suffix


def test_a_node_waits_only_for_what_it_subscribes_to_and_someone_publishes() -> None:
    published = {k for n in benchbus.WAITS for k in benchbus.outputs(n)}
    for node, waits in benchbus.WAITS.items():
        assert set(waits) <= set(benchbus.inputs(node)) & published, node
    # the chain is closed: the sim waits for the command that the last node publishes
    assert benchbus.WAITS["sim"] == ("cmd/joints",) and "cmd/joints" in benchbus.outputs("legs")


@pytest.mark.integration
def test_bench_bus_reports_every_node() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "hexapod", "bench", "bus", "--ticks", "100", "--ticks-per-s", "0",
         "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert set(result["ms_per_tick"]) == set(benchbus.WAITS)
    assert all(v > 0 for v in result["ms_per_tick"].values())
    assert result["total_ms_per_tick"] == pytest.approx(sum(result["ms_per_tick"].values()), 1e-3)
