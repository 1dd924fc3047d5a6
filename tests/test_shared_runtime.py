"""The service runtime over a real Zenoh hub: malformed payloads are counted and dropped,
lockstep waits follow the publisher's liveliness, triggers run on the node's main thread."""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import recorder_support
import zenoh
from conftest import wait_until

from shared import messages as m
from shared.config import RobotConfig
from shared.runtime import (
    FUTURE_WINDOW_S,
    REPLAY_ATTACHMENT,
    SEQUENCE,
    STARTUP_S,
    BusOptions,
    Node,
    Service,
    ServiceFailure,
    Tick,
    Timing,
    alive_services,
    zenoh_config,
)


@pytest.fixture
def nodes(bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Node]]:
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, bus_env[k])
    made: list[Node] = []
    yield made
    for n in made:
        n.close()
    # A run loop still closing its session when the interpreter exits is torn down inside
    # Zenoh's code, and the process aborts ("FATAL: exception not rethrown", exit 134).
    while RUNNING:
        RUNNING.pop().join(5.0)


def make(nodes: list[Node], name: str) -> Node:
    node = Node(name, RobotConfig(), BusOptions.from_env())
    nodes.append(node)
    return node


def on_clock(node: Node, fn: Callable[[m.Clock], None]) -> None:
    """Serve `fn(clock)` as the node's tick."""
    node.serve(Service(tick=lambda tick: fn(tick.clock)))


RUNNING: list[threading.Thread] = []  # the run loops of the test under way


def run_in_thread(node: Node) -> threading.Thread:
    t = threading.Thread(target=node.run, daemon=True)
    t.start()
    RUNNING.append(t)
    return t


def feet(stamp: float) -> m.FootTargets:
    return m.FootTargets(
        stamp=stamp,
        tick=int(stamp * 50),
        feet=np.zeros((6, 3)),
        swing=np.zeros(6, bool),
        body_pose=np.zeros(4),
        phase=0.0,
        step_frequency_hz=0.0,
        step_index=0,
        state="walking",
        footing=np.zeros(6, np.uint8),
    )


def test_malformed_payload_is_counted_and_dropped(nodes: list[Node]) -> None:
    sub = make(nodes, "legs")
    pub = make(nodes, "planner")
    inp = sub.subscribe("control/feet")
    out = pub.publisher("control/feet")
    raw = pub.session.declare_publisher(pub.key("control/feet"))
    assert wait_until(lambda: (out.put(feet(0.1)), inp.latest is not None)[1])
    for junk in (
        b"\x00\x01garbage",
        m.Clock(stamp=1.0, tick=1, period_s=0.02, lockstep=True, sources={}).encode(),
    ):
        raw.put(junk)
    assert wait_until(lambda: sub.counters["decode_errors"] == 2)
    out.put(feet(0.5))
    assert wait_until(lambda: inp.latest.stamp == 0.5)
    assert sub.status().counters["decode_errors"] == 2


def test_far_future_stamps_are_counted_and_dropped_once_bus_time_is_known(
    nodes: list[Node],
) -> None:
    """A message stamped 1000 s ahead would be fresh and satisfy every lockstep wait for
    1000 s of bus time; one within FUTURE_WINDOW_S (a lockstep sensor) is taken."""
    sub = make(nodes, "legs")
    pub = make(nodes, "planner")
    inp = sub.subscribe("control/feet")
    out = pub.publisher("control/feet")
    assert wait_until(lambda: (out.put(feet(1000.0)), inp.latest is not None)[1])
    assert sub.counters["future_stamps"] == 0  # no bus time yet: nothing to compare with
    sub.bus_time = 2.0
    out.put(feet(2000.0))
    out.put(feet(2.0 + FUTURE_WINDOW_S - 0.1))
    assert wait_until(lambda: inp.latest.stamp == 2.0 + FUTURE_WINDOW_S - 0.1)
    # (a straggler of the 1000 s puts may land after bus time is known: counted too)
    assert sub.counters["future_stamps"] >= 1
    stamps = {msg.stamp for msg in inp._history}
    assert 2000.0 not in stamps and 1000.0 in stamps


def test_a_clock_far_ahead_of_the_highest_is_dropped_a_lower_one_is_a_new_epoch(
    nodes: list[Node],
) -> None:
    sub = make(nodes, "legs")
    pub = make(nodes, "sim")
    inp = sub.subscribe("clock")
    out = pub.publisher("clock")

    def clock(stamp: float) -> m.Clock:
        return m.Clock(stamp=stamp, tick=0, period_s=0.02, lockstep=False, sources={})

    assert wait_until(lambda: (out.put(clock(30.0)), inp.latest is not None)[1])
    for stamp in (4e9, 30.0 + FUTURE_WINDOW_S + 0.1, 0.0, 30.5):
        out.put(clock(stamp))
    assert wait_until(lambda: inp.latest.stamp == 30.5)
    assert sub.counters["future_stamps"] == 2
    assert 0.0 in {msg.stamp for msg in inp._history}  # a restarted sim's first tick
    # A node whose handler lags far behind its clock (height, busy with a depth frame) still
    # takes what is stamped near the clock that arrived: 1249 footholds were lost that way.
    sub.bus_time = 2.0
    feet_in = sub.subscribe("control/feet")
    feet_out = pub.publisher("control/feet")
    assert wait_until(lambda: (feet_out.put(feet(30.5)), feet_in.latest is not None)[1])
    assert sub.counters["future_stamps"] == 2


def test_sync_waits_only_while_the_publisher_is_alive(nodes: list[Node]) -> None:
    sub = make(nodes, "legs")
    inp = sub.subscribe("control/feet")
    t0 = time.monotonic()
    assert inp.wait_stamp(1.0, timeout_s=2.0) is None  # no planner alive: no wait
    assert time.monotonic() - t0 < 0.5
    pub = make(nodes, "planner")
    out = pub.publisher("control/feet")
    run_in_thread(pub)  # declares the liveliness token
    assert wait_until(lambda: "planner" in sub.alive)
    threading.Timer(0.3, lambda: out.put(feet(1.0))).start()
    t0 = time.monotonic()
    got = inp.wait_stamp(1.0, timeout_s=3.0)
    assert got is not None and got.stamp == 1.0 and 0.2 < time.monotonic() - t0 < 2.0
    t0 = time.monotonic()
    inp.wait_stamp(2.0, timeout_s=0.3)  # alive but silent: times out and counts it
    assert time.monotonic() - t0 >= 0.3 and sub.counters["sync_timeouts"] == 1
    pub.stop()
    assert wait_until(lambda: "planner" not in sub.alive)


def test_a_service_that_joins_a_running_chain_is_waited_for_after_two_clocks(
    nodes: list[Node],
) -> None:
    """A restarted planner never got the clock under way when it came back (nor a newer one,
    while legs wait for it): legs do not wait for it until it has been alive for two clocks,
    then they do (the chain stalled for the whole safety bound before)."""
    sub, sim = make(nodes, "legs"), make(nodes, "sim")
    clock_in, clock_out = sub.subscribe("clock"), sim.publisher("clock")
    feet_in = sub.subscribe("control/feet")
    run_in_thread(sim)
    assert wait_until(lambda: (clock_out.put(recorder_support.clock(0)), clock_in.latest)[1])
    planner = make(nodes, "planner")
    planner.publisher("control/feet")
    run_in_thread(planner)
    assert wait_until(lambda: "planner" in sub.alive)
    t0 = time.monotonic()
    assert feet_in.wait_stamp(0.0, timeout_s=20.0) is None  # joined: not waited for
    assert time.monotonic() - t0 < 5.0 and sub.counters["sync_timeouts"] == 0
    seen = clock_in.received
    for k in (1, 2):
        clock_out.put(recorder_support.clock(k))
    assert wait_until(lambda: clock_in.received == seen + 2)
    t0 = time.monotonic()
    assert feet_in.wait_stamp(0.04, timeout_s=0.3) is None  # in the chain: waited for
    assert time.monotonic() - t0 >= 0.3 and sub.counters["sync_timeouts"] == 1


def test_a_node_that_joins_a_running_chain_waits_on_none_of_its_first_two_ticks(
    nodes: list[Node],
) -> None:
    """A restarted guidance's first clock lists sensor samples published before its
    subscriptions reached the sim: waiting for them stalled the chain for the safety bound."""
    sub, sim, planner = make(nodes, "legs"), make(nodes, "sim"), make(nodes, "planner")
    clock_out = sim.publisher("clock")
    feet_in = sub.subscribe("control/feet")
    planner.publisher("control/feet")
    waited: list[float] = []

    def on_tick(clock: m.Clock) -> None:
        t0 = time.monotonic()
        feet_in.wait_stamp(clock.stamp, timeout_s=0.3)
        waited.append(time.monotonic() - t0)

    on_clock(sub, on_tick)
    for n in (sim, planner, sub):
        run_in_thread(n)
    assert wait_until(lambda: {"sim", "planner"} <= sub.alive and "legs" in sim.alive)
    assert wait_until(lambda: (clock_out.put(recorder_support.clock(5)), waited)[1])
    clock_out.put(recorder_support.clock(6))
    clock_out.put(recorder_support.clock(7))
    assert wait_until(lambda: len(waited) >= 3)
    assert waited[0] < 0.3 and waited[1] < 0.3 and waited[2] >= 0.3


def short_waits(nodes: list[Node], name: str) -> Node:
    """A node whose lockstep waits give up after 0.3 s (`timing.sync_timeout_s`)."""
    cfg = RobotConfig()
    cfg = dataclasses.replace(cfg, timing=dataclasses.replace(cfg.timing, sync_timeout_s=0.3))
    node = Node(name, cfg, BusOptions.from_env())
    nodes.append(node)
    return node


def listing_lps_at(tick: int, lps_tick: int) -> m.Clock:
    """The clock of `tick` listing the LPS sample of `lps_tick`."""
    c = recorder_support.clock(tick)
    return dataclasses.replace(c, sources={"sensors/lps": lps_tick * c.period_s})


def test_a_joined_node_does_not_wait_for_a_sensor_sample_older_than_its_settling(
    nodes: list[Node],
) -> None:
    """LPS comes at 8-16 Hz and a clock lists its latest sample: a guidance restarted just after
    one was published got, on its first waiting tick, a sample it never received and stalled
    the whole chain for `sync_timeout_s` (seen in `hexapod up` after a SIGKILL)."""
    sub, sim = short_waits(nodes, "guidance"), make(nodes, "sim")
    clock_out = sim.publisher("clock")
    lps = sub.subscribe("sensors/lps", Timing.THIS_TICK)
    got: dict[int, tuple[float, object]] = {}  # tick -> (s waited, its sample)

    def on_tick(tick: Tick) -> None:
        t0 = time.monotonic()
        sample = tick[lps]
        got[tick.clock.tick] = (time.monotonic() - t0, sample)

    sub.serve(Service(tick=on_tick))
    for n in (sim, sub):
        run_in_thread(n)
    assert wait_until(lambda: "sim" in sub.alive and "guidance" in sim.alive)
    assert wait_until(lambda: (clock_out.put(listing_lps_at(5, 3)), got)[1])
    for k in (6, 7, 8):  # ticks 6 and 7 settle; 8 still lists the sample of tick 3
        clock_out.put(listing_lps_at(k, 3))
    assert wait_until(lambda: 8 in got)
    assert got[8] == (pytest.approx(0.0, abs=0.1), None) and sub.counters["sync_timeouts"] == 0
    clock_out.put(listing_lps_at(9, 9))  # a sample published after settling: waited for
    assert wait_until(lambda: 9 in got)
    assert got[9][0] >= 0.3 and sub.counters["sync_timeouts"] == 1


def test_an_event_node_that_joins_a_running_chain_does_not_wait_for_an_older_sample(
    nodes: list[Node],
) -> None:
    """A height service restarted just before a touchdown got the request of a tick that listed
    a depth frame published before its subscription reached the sim: an event node had no
    settling (only a tick counted it), so it waited for the frame and the whole chain stalled
    for `sync_timeout_s` (seen in `hexapod up` after a SIGKILL)."""
    sub, sim, planner = short_waits(nodes, "height"), make(nodes, "sim"), make(nodes, "planner")
    clock_out, feet_out = sim.publisher("clock"), planner.publisher("control/feet")
    lps = sub.subscribe("sensors/lps", Timing.THIS_TICK)
    trigger = sub.subscribe("control/feet")
    got: dict[int, tuple[float, object]] = {}  # tick -> (s waited, its sample)

    def on_feet(msg: m.FootTargets, tick: Tick) -> None:
        t0 = time.monotonic()
        sample = tick[lps]
        got[tick.clock.tick] = (time.monotonic() - t0, sample)

    sub.serve(Service(on={trigger: on_feet}))
    for n in (sim, planner, sub):
        run_in_thread(n)
    assert wait_until(lambda: {"sim", "planner"} <= sub.alive and "height" in sim.alive)
    assert wait_until(lambda: (clock_out.put(listing_lps_at(5, 3)), sub.clock_input.latest)[1])
    for k in (6, 7, 8):  # settled by tick 7; 8 still lists the sample of tick 3
        clock_out.put(listing_lps_at(k, 3))
    assert wait_until(lambda: sub.clock_input.latest.tick == 8)
    assert wait_until(lambda: (feet_out.put(feet(8 * 0.02)), 8 in got)[1])
    assert got[8] == (pytest.approx(0.0, abs=0.1), None) and sub.counters["sync_timeouts"] == 0
    clock_out.put(listing_lps_at(9, 9))  # a sample published after settling: waited for
    assert wait_until(lambda: sub.clock_input.latest.tick == 9)
    feet_out.put(feet(9 * 0.02))
    assert wait_until(lambda: 9 in got)
    assert got[9][0] >= 0.3 and sub.counters["sync_timeouts"] == 1


def test_a_step_service_queues_no_clock_events(nodes: list[Node]) -> None:
    """A clock source's `step` loop handles no events: an event per clock it hears would queue
    up unread, 50 a second for the whole run."""
    sim, other = make(nodes, "sim"), make(nodes, "legs")
    sim.subscribe("cmd/joints", Timing.THIS_TICK)
    sim.serve(Service(step=lambda: time.sleep(0.01)))
    clock_out = other.publisher("clock")
    assert wait_until(lambda: (clock_out.put(recorder_support.clock(0)), sim.clock_input.latest)[1])
    for k in range(1, 21):
        clock_out.put(recorder_support.clock(k))
    assert wait_until(lambda: sim.clock_input.latest.tick == 20)
    assert sim._events.qsize() == 0


def test_a_stopping_node_stops_waiting(nodes: list[Node]) -> None:
    """A lockstep wait lasts while the publisher is alive; SIGTERM (node.stop) ends it, so a
    service stops within the supervisor's grace period even while its peer is silent."""
    sub, pub = make(nodes, "legs"), make(nodes, "planner")
    inp = sub.subscribe("control/feet")
    pub.publisher("control/feet")
    run_in_thread(pub)
    assert wait_until(lambda: "planner" in sub.alive)
    threading.Timer(0.2, sub.stop).start()
    t0 = time.monotonic()
    assert inp.wait_stamp(1.0, timeout_s=20.0) is None
    assert time.monotonic() - t0 < 5.0 and sub.counters["sync_timeouts"] == 0


def test_trigger_runs_on_main_thread_and_replay_is_not_actuated(nodes: list[Node]) -> None:
    sim = make(nodes, "sim")
    cmd = sim.subscribe("cmd/joints", actuating=True)
    seen: list[tuple[float, str]] = []
    sim.serve(
        Service(on={cmd: lambda msg, _: seen.append((msg.stamp, threading.current_thread().name))})
    )
    runner = run_in_thread(sim)
    legs = make(nodes, "legs")
    out = legs.publisher("cmd/joints")
    msg = m.JointCommand(stamp=0.0, tick=0, position=np.zeros(18))
    assert wait_until(lambda: (out.put(msg), bool(seen))[1])
    out.put(m.JointCommand(stamp=9.0, tick=450, position=np.ones(18)), attachment=REPLAY_ATTACHMENT)
    assert wait_until(lambda: sim.counters["replayed_ignored"] == 1)
    assert all(stamp == 0.0 for stamp, _ in seen)
    assert {name for _, name in seen} == {runner.name}


def test_status_is_published_about_once_a_second(nodes: list[Node]) -> None:
    node = make(nodes, "tilt")
    got: list[m.ServiceStatus] = []
    listener = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    try:
        listener.declare_subscriber(
            f"hexapod/{node.robot}/status/tilt",
            lambda s: got.append(m.decode(m.ServiceStatus, s.payload.to_bytes())),
        )
        run_in_thread(node)
        assert wait_until(lambda: len(got) >= 2, timeout_s=4.0)
        assert got[-1].service == "tilt" and got[-1].pid == os.getpid()
        assert "msgs_in" in got[-1].counters or got[-1].counters == {}
    finally:
        listener.close()


def test_a_starting_node_publishes_its_status_often(nodes: list[Node]) -> None:
    """Every STARTUP_STATUS_PERIOD_S at first: a sim waiting for it hears it soon after the
    node's session knows the sim's subscriptions, not up to a status period later."""
    node = make(nodes, "tilt")
    got: list[float] = []
    listener = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    try:
        listener.declare_subscriber(
            f"hexapod/{node.robot}/status/tilt", lambda _: got.append(time.monotonic())
        )
        t0 = time.monotonic()
        run_in_thread(node)
        assert wait_until(lambda: len(got) >= 5, timeout_s=4.0)
        assert got[4] - t0 < STARTUP_S  # at the steady period, five take 5 s
    finally:
        listener.close()


def test_a_clock_going_back_starts_a_new_epoch(nodes: list[Node]) -> None:
    """A restarted sim's clock starts again at 0: the inputs forget the old epoch's messages
    (else a wait for tick 0 returns the old run's last sample at once) and every
    `per_epoch` core is built anew before the new epoch's first tick is handled."""
    sub, sim = make(nodes, "legs"), make(nodes, "sim")
    clock_out, imu_out = sim.publisher("clock"), sim.publisher("sensors/imu")
    imu = sub.subscribe("sensors/imu")
    built: list[int] = []
    core = sub.per_epoch(lambda: built.append(len(built)) or len(built))
    seen: list[tuple[float, int, float | None]] = []

    def on_tick(clock: m.Clock) -> None:
        latest = imu.latest
        seen.append((clock.stamp, core.current, None if latest is None else latest.stamp))

    on_clock(sub, on_tick)
    run_in_thread(sub)
    run_in_thread(sim)
    assert wait_until(lambda: "legs" in sim.alive and "sim" in sub.alive)

    def tick(k: int) -> None:
        imu_out.put(imu_at(k * 0.02))
        clock_out.put(recorder_support.clock(k))

    assert wait_until(lambda: (tick(0), bool(seen))[1])  # until the subscriptions are routed
    for k in range(1, 6):
        tick(k)
    assert wait_until(lambda: seen[-1][0] == pytest.approx(0.1))
    assert seen[-1][1] == 1 and built == [0]
    clock_out.put(recorder_support.clock(0))  # the new sim's first tick, before its sensors
    assert wait_until(lambda: seen[-1][0] == 0.0)
    assert seen[-1][1] == 2 and built == [0, 1]  # built anew before the tick was handled
    assert seen[-1][2] is None or seen[-1][2] <= 0.0  # the old run's samples are forgotten
    assert sub.counters["clock_epochs"] == 1


def imu_at(stamp: float) -> m.Imu:
    return m.Imu(stamp=stamp, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))


def test_at_takes_the_highest_stamp_not_the_last_arrival(nodes: list[Node]) -> None:
    """A valid message stamped in the past that arrives after this tick's one (a careless or
    crafted publisher) hid it, and held the wait for this tick until the publisher's next
    message (which the waiting chain never asks for): the bus fuzz stalled the chain so."""
    sub = make(nodes, "legs")
    inp = sub.subscribe("control/feet")
    pub = make(nodes, "planner")
    out = pub.publisher("control/feet")
    run_in_thread(pub)  # alive: a wait for it lasts
    assert wait_until(lambda: "planner" in sub.alive)
    for stamp in (0.98, 1.0, 0.0):  # this tick's message, then a late one from long ago
        out.put(feet(stamp))
    assert wait_until(lambda: inp.received == 3)
    t0 = time.monotonic()
    got = inp.at(1.0, timeout_s=2.0)
    assert got is not None and got.stamp == 1.0
    assert time.monotonic() - t0 < 1.0 and sub.counters["sync_timeouts"] == 0


def test_one_clock_source_is_followed_until_it_leaves(nodes: list[Node]) -> None:
    """A clock from a second source (here a hand-made put at 0, as a careless neighbour or a
    fuzzer sends) started a new epoch in every controller and stalled the chain; now it is
    counted and dropped, and only when the followed source (the sim) leaves the bus does the
    next one (a restarted sim) take over, with a new epoch."""
    sub, sim = make(nodes, "legs"), make(nodes, "sim")
    seen: list[float] = []
    on_clock(sub, lambda clock: seen.append(clock.stamp))
    run_in_thread(sub)
    run_in_thread(sim)
    out = sim.publisher("clock")
    assert wait_until(lambda: "legs" in sim.alive and "sim" in sub.alive)
    assert wait_until(lambda: (out.put(recorder_support.clock(5)), bool(seen))[1])
    forger = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    try:
        key = sub.key("clock")
        assert wait_until(
            lambda: (
                forger.put(key, recorder_support.clock(0).encode()),
                sub.counters["foreign_clocks"] > 0,
            )[1]
        )
        out.put(recorder_support.clock(6))
        assert wait_until(lambda: seen[-1] == pytest.approx(0.12))
        assert 0.0 not in seen and sub.counters["clock_epochs"] == 0
        sim.stop()
        assert wait_until(lambda: "sim" not in sub.alive)
        restarted = make(nodes, "sim")
        new_out = restarted.publisher("clock")
        run_in_thread(restarted)
        assert wait_until(lambda: (new_out.put(recorder_support.clock(0)), 0.0 in seen)[1])
        assert sub.counters["clock_epochs"] == 1
    finally:
        forger.close()


def joints(stamp: float, q: float) -> m.JointCommand:
    return m.JointCommand(stamp=stamp, tick=0, position=np.full(18, q))


def test_commands_are_obeyed_from_the_locked_legs_alone(nodes: list[Node]) -> None:
    """Two `hexapod up` on one bus: each sim took both legs' commands. Now a `lock_on` input
    obeys only the process it locked on to (the first live publisher), counts any other's (and
    unattached puts) in `foreign_commands`, and locks on to the next only once that legs' token
    dropped (here the other publisher has none: a second legs would keep `alive/legs` up)."""
    sim = make(nodes, "sim")
    cmd = sim.subscribe("cmd/joints", lock_on=True)
    legs = make(nodes, "legs")
    out = legs.publisher("cmd/joints")
    run_in_thread(legs)
    other = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    try:
        pub, sn = other.declare_publisher(sim.key("cmd/joints")), iter(range(10**6))

        def put_other() -> None:
            pub.put(joints(0.0, 1.0).encode(), attachment=SEQUENCE.pack(12345, next(sn)))
            pub.put(joints(0.0, 1.0).encode())  # no publisher id at all

        assert wait_until(lambda: "legs" in sim.alive)
        assert wait_until(lambda: (out.put(joints(0.0, 0.0)), cmd.received > 0)[1])
        assert wait_until(lambda: (put_other(), sim.counters["foreign_commands"] >= 6)[1])
        assert cmd.latest.position[0] == 0.0 and sim.counters["command_locks"] == 1
        legs.stop()
        assert wait_until(lambda: "legs" not in sim.alive)
        assert wait_until(lambda: (put_other(), cmd.latest.position[0] == 1.0)[1])
        assert sim.counters["command_locks"] == 2
    finally:
        other.close()


def test_a_second_clock_source_refuses_to_run(nodes: list[Node]) -> None:
    """`COMPOSE_PROFILES=hw,sim` or a second `hexapod up` on one bus started two clock sources
    for one robot; now the second refuses (exit 2 from `service_main`), whatever its kind."""
    run_in_thread(make(nodes, "sim"))
    gateway = make(nodes, "hw_gateway")
    assert wait_until(lambda: "sim" in gateway.alive)
    with pytest.raises(ServiceFailure, match=r"clock source .* on this bus already \(sim\)") as e:
        gateway.run()
    assert e.value.code == 2 and alive_services(gateway.session, gateway.robot) == {"sim"}
