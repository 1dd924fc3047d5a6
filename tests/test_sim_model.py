"""The generated URDF and its joint frames against shared.geometry, checked by pybullet."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.sim.model import joint_names, urdf_text
from services.sim.terrain import Terrain
from services.sim.world import World
from shared.config import RobotConfig, apply_overrides, as_dict, from_dict
from shared.geometry import body_fk, body_to_world, joint_limits

DEFAULT = RobotConfig()
# Another robot: a dropped femur axis, other limits and mounts, to catch sign slips.
OTHER = from_dict(
    apply_overrides(
        as_dict(DEFAULT),
        {
            "leg.coxa_drop_m": -0.015,
            "leg.tibia_m": 0.15,
            "joints.coxa_min_deg": -40.0,
            "joints.tibia_max_deg": 20.0,
            "body.hip_yaw_deg": [-30.0, -80.0, -150.0, 150.0, 80.0, 30.0],
        },
    )
)


@pytest.mark.parametrize("cfg", [DEFAULT, OTHER])
def test_urdf_has_18_revolute_joints_with_the_configured_limits(cfg: RobotConfig) -> None:
    robot = ET.fromstring(urdf_text(cfg))
    revolute = [j for j in robot.iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == joint_names()
    lo, hi = joint_limits(cfg)
    for j, a, b in zip(revolute, lo, hi, strict=True):
        limit = j.find("limit")
        assert float(limit.get("lower")) == pytest.approx(a, abs=1e-12)
        assert float(limit.get("upper")) == pytest.approx(b, abs=1e-12)
        assert float(limit.get("effort")) == cfg.servo.stall_torque_nm
        assert float(limit.get("velocity")) == pytest.approx(math.radians(cfg.servo.max_speed_dps))
    fixed = [j for j in robot.iter("joint") if j.get("type") == "fixed"]
    assert [j.find("child").get("link") for j in fixed] == [f"leg{i}_foot" for i in range(1, 7)]
    spheres = [float(s.get("radius")) for s in robot.iter("sphere")]
    assert spheres == [cfg.leg.foot_radius_m] * 12  # visual and collision of six feet
    base = next(link for link in robot.iter("link") if link.get("name") == "base")
    assert float(base.find("inertial/mass").get("value")) == cfg.body.mass_kg


@pytest.fixture(scope="module", params=[DEFAULT, OTHER], ids=["default", "other"])
def world(request: pytest.FixtureRequest):
    w = World(request.param, Terrain())
    yield w
    w.close()


joints_unit = st.lists(st.floats(0.0, 1.0), min_size=18, max_size=18)


@settings(max_examples=60, deadline=None)
@given(
    u=joints_unit,
    x=st.floats(-2, 2),
    y=st.floats(-2, 2),
    yaw=st.floats(-math.pi, math.pi),
)
def test_pybullet_feet_are_where_body_fk_puts_them(world: World, u, x, y, yaw) -> None:
    lo, hi = joint_limits(world.cfg)
    q = lo + np.array(u) * (hi - lo)
    position = np.array([x, y, 1.0])  # in the air, clear of the floor
    world.reset(position, yaw, q)
    tips, centres = world.feet()
    fk = body_to_world(position, np.array([0.0, 0.0, yaw]), body_fk(world.cfg, q))
    assert np.abs(tips - fk).max() < 1e-6
    # The sphere centres sit one foot radius back along the tibia: FK of a shorter tibia.
    leg = world.cfg.leg
    short = from_dict(
        apply_overrides(as_dict(world.cfg), {"leg.tibia_m": leg.tibia_m - leg.foot_radius_m})
    )
    inner = body_to_world(position, np.array([0.0, 0.0, yaw]), body_fk(short, q))
    assert np.abs(centres - inner).max() < 1e-6
