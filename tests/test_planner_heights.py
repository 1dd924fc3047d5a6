"""Height rules (sec. 3.1.3) and the body height."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.heights import (
    BodyHeight,
    body_height_target,
    foot_height_from_terrain,
    step_heights,
)
from shared.config import RobotConfig

G = RobotConfig().gait
S_H, MAX_UP = G.step_height_m, G.max_step_up_m

# (case, last support height, terrain at the foothold or None, rule)
RULES = [
    ("flat", 0.0, 0.0, "same"),
    ("step up", 0.0, 0.05, "up"),
    ("step up at the limit", 0.0, MAX_UP, "up"),
    ("step down", 0.05, 0.0, "down"),
    ("big step down is accepted", 0.1, 0.0, "down"),
    ("unknown", 0.02, None, "unknown"),
    ("too high is rejected", 0.0, MAX_UP + 0.005, "unknown"),
]


@pytest.mark.parametrize(("case", "lift", "terrain", "rule"), RULES, ids=[r[0] for r in RULES])
def test_height_rules(case: str, lift: float, terrain: float | None, rule: str) -> None:
    h = step_heights(lift, terrain, G)
    assert h.lift_z == lift
    if rule == "unknown":  # keep the last support height of that leg
        assert not h.known
        assert (h.start_z, h.end_z) == (lift, lift)
    else:
        assert h.known
        assert h.end_z == terrain  # only the end (touchdown) height follows the terrain
    if rule == "up":  # the start is raised to the end height at once
        assert h.start_z == h.end_z > lift
    if rule == "down":  # the start is kept until the step ends
        assert h.start_z == lift > h.end_z
    # the step height is raised by the observed rise: S_h above the higher end
    assert h.apex_z == pytest.approx(max(lift, h.end_z) + S_H)
    assert h.apex_z - lift == pytest.approx(S_H + max(0.0, h.end_z - lift))


def test_terrain_height_goes_through_the_body_frame() -> None:
    """World (estimate frame) terrain -> body frame with the pose z -> planner frame."""
    pose_z, body_z = 0.135, 0.12  # the estimate sits 15 mm above the planner's own frame
    z = foot_height_from_terrain(0.04, pose_z, body_z)
    assert z - body_z == pytest.approx(0.04 - pose_z)  # the same body-frame height


def test_body_target_is_clearance_above_the_mean_support_height() -> None:
    ground = np.array([0.0, 0.05, 0.0, 0.0, 0.05, 0.02])
    assert body_height_target(ground, G) == pytest.approx(ground.mean() + G.body_height_m)


def test_body_height_moves_smoothly_and_never_jumps() -> None:
    body = BodyHeight(0.10, 0.13)
    s = np.linspace(0.0, 1.0, 201)
    z = np.array([body.at(x) for x in s])
    assert z[0] == 0.10 and z[-1] == pytest.approx(0.13)
    assert np.all(np.diff(z) >= 0)
    assert np.max(np.abs(np.diff(z))) < 0.03 * 2 / 200  # bounded slope (min-jerk peak 1.875)
    # a new target half way continues from where the body is
    mid = body.retargeted(0.5, 0.09)
    assert mid.at(0.5) == pytest.approx(body.at(0.5))
    assert mid.at(1.0) == pytest.approx(0.09)
    assert mid.settled().at(0.0) == pytest.approx(0.09)
    # replanned before anything was published: same start, new end
    assert body.replanned(0.2).at(0.0) == 0.10 and body.replanned(0.2).at(1.0) == pytest.approx(0.2)
