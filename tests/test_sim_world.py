"""The pybullet world: standing, servos, contacts and the rendered depth camera."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
import pytest

from services.sim import sensors
from services.sim.stepper import start_height
from services.sim.terrain import build_terrain, terrain_height
from services.sim.truth import ContactTracker, classify_contacts
from services.sim.world import CONTACT_SLOP_M, World
from shared.config import RobotConfig, apply_overrides, as_dict, from_dict
from shared.geometry import body_ik, neutral_feet, rot_rpy

CFG = RobotConfig()
STANCE, _ = body_ik(CFG, neutral_feet(CFG))


def standing_world(cfg: RobotConfig = CFG, terrain_entries: list | None = None) -> World:
    terrain = build_terrain(terrain_entries or [])
    w = World(cfg, terrain)
    stance, _ = body_ik(cfg, neutral_feet(cfg))
    w.reset(np.array([0.2, -0.1, start_height(cfg, terrain, 0.2, -0.1, 0.5)]), 0.5, stance)
    return w


def test_standing_in_the_neutral_pose_holds_the_body_height() -> None:
    w = standing_world()
    tracker = ContactTracker()
    try:
        heights, tilts, events = [], [], []
        for _ in range(round(2.0 * CFG.timing.control_rate_hz)):
            w.set_targets(STANCE)
            w.step()
            b = w.body()
            heights.append(b.position[2])
            tilts.append(np.abs(b.rpy[:2]).max())
            tips, _ = w.feet()
            events.append(tracker.update(classify_contacts(w.contacts()), tips[:, 2]))
        assert np.abs(np.array(heights) - CFG.gait.body_height_m).max() < 0.005
        assert max(tilts) < math.radians(0.5)
        assert all(e == ([], []) for e in events)  # no step and no collision while standing
        lc = classify_contacts(w.contacts())
        assert lc.support.all() and not lc.body
        weight = (CFG.body.mass_kg + 6 * CFG.body.leg_mass_kg) * CFG.sim.gravity_mps2
        assert lc.force.sum() == pytest.approx(weight, rel=0.02)
        tips, centres = w.feet()
        assert np.abs(tips[:, 2]).max() < 0.002  # the tips are the contact points
        # the feet rest on the floor, sunk at most the contact slop (plus 0.5 mm of load)
        assert np.all(centres[:, 2] > CFG.leg.foot_radius_m - CONTACT_SLOP_M - 0.0005)
    finally:
        w.close()


def test_start_pose_clears_the_highest_terrain_under_the_feet() -> None:
    step = {"type": "box", "center_m": [0.35, -0.25, 0.02], "size_m": [0.2, 0.2, 0.04]}
    terrain = build_terrain([step])
    z = start_height(CFG, terrain, 0.2, -0.1, 0.5)
    assert z == pytest.approx(0.04 + CFG.gait.body_height_m)
    assert float(terrain_height(terrain, 0.2, -0.1)) == 0.0  # not under the body origin


@pytest.mark.parametrize("rate_hz", [50.0, 100.0])
def test_the_servo_time_constant_holds_at_any_control_rate(rate_hz: float) -> None:
    """A small coxa step (no speed limit, in the air) closes 1 - 1/e of the error in one
    sim.servo_time_constant_s, at any control rate: pybullet's position gain is per physics
    step, a fixed one made the servo twice as stiff at 100 Hz (88 % closed; stance legs fought
    and the footholds were twice as far off)."""
    timing = dataclasses.replace(CFG.timing, control_rate_hz=rate_hz)
    cfg = dataclasses.replace(CFG, timing=timing)
    w = World(cfg, build_terrain([]))
    try:
        w.reset(np.array([0.0, 0.0, 1.0]), 0.0, STANCE)
        step = 0.05  # rad: 1.25 rad/s at first, far below the servo speed
        target = STANCE.copy()
        target[0::3] += step
        w.set_targets(target)
        for _ in range(round(cfg.sim.servo_time_constant_s * rate_hz)):
            w.step()
        closed = (w.joint_states().position - STANCE)[0::3] / step
        assert closed == pytest.approx(np.full(6, 1.0 - math.exp(-1.0)), abs=0.03)
    finally:
        w.close()


def test_servos_are_limited_to_their_speed() -> None:
    w = standing_world()
    try:
        target = STANCE.copy()
        target[0::3] += 1.0  # every coxa 57 deg away
        w.set_targets(target)
        top = 0.0
        for _ in range(15):
            w.step()
            top = max(top, np.abs(w.joint_states().velocity[0::3]).max())
        limit = math.radians(CFG.servo.max_speed_dps)
        assert 0.9 * limit < top < 1.02 * limit
    finally:
        w.close()


def test_rendered_floor_depth_is_the_analytic_plane_depth() -> None:
    """Off-centre principal point, fx != fy, a rolled and pitched camera: every pixel's depth
    of the floor TinyRenderer draws is the perpendicular depth of the floor along that pixel's
    pinhole ray."""
    overrides = {"camera.cx_px": 180.0, "camera.cy_px": 100.0, "camera.fx_px": 200.0}
    cfg = from_dict(apply_overrides(as_dict(CFG), {**overrides, "camera.fy_px": 230.0}))
    cam = cfg.camera
    w = World(cfg, build_terrain([]), floor_slab=True)
    try:
        w.reset(np.array([10.0, 10.0, 0.3]), 0.0, STANCE)  # the robot out of view
        body = rot_rpy(0.3, -0.2, 0.4)
        eye, rot = sensors.camera_pose(cam, np.array([0.3, -0.2, 0.25]), body)
        z16 = sensors.depth_to_z16(w.render_depth(eye, rot), cam.min_range_m, cam.max_range_m)
    finally:
        w.close()
    v, u = np.mgrid[0 : cam.height_px, 0 : cam.width_px]
    ray = np.stack([(u - cam.cx_px) / cam.fx_px, (v - cam.cy_px) / cam.fy_px, np.ones(u.shape)], -1)
    down = (ray @ rot.T)[..., 2]
    depth = np.where(down < 0, -eye[2] / np.minimum(down, -1e-12), np.inf)  # ray z is 1
    valid = (depth >= cam.min_range_m) & (depth <= cam.max_range_m)
    assert valid.mean() > 0.5 and (~valid).sum() > 1000  # both kinds of pixels are there
    edge = np.abs(depth - cam.max_range_m) < 0.01  # where rounding may fall either side
    assert np.abs(z16[valid & ~edge] / 1000.0 - depth[valid & ~edge]).max() < 0.001
    assert np.all(z16[~valid & ~edge] == 0)


BOX_AHEAD = {"type": "box", "center_m": [0.55, -0.05, 0.03], "size_m": [0.1, 0.2, 0.06]}
# The float32 depth buffer resolves ~1e-5 of the depth at 3 m (a depth's share of a Z16 mm).
DEPTH_BUFFER_REL = 3e-5


def _floor_pair(terrain_entries: list, robot_in_view: bool) -> tuple[np.ndarray, ...]:
    """One camera pose rendered with TinyRenderer's floor and with the computed one: (theirs,
    ours, the floor's own depth). A standing robot's camera, or one rolled and pitched up to the
    sky with the robot out of view."""
    cam = CFG.camera
    images = []
    for slab in (True, False):
        terrain = build_terrain(terrain_entries)
        w = World(CFG, terrain, floor_slab=slab)
        try:
            if robot_in_view:
                w.reset(
                    np.array([0.0, 0.0, start_height(CFG, terrain, 0.0, 0.0, 0.0)]), 0.0, STANCE
                )
                eye, rot = sensors.camera_pose(cam, w.body().position, w.body().rotation)
            else:
                w.reset(np.array([10.0, 10.0, 0.3]), 0.0, STANCE)
                eye, rot = sensors.camera_pose(
                    cam, np.array([0.3, -0.2, 0.25]), rot_rpy(0.3, -0.6, 0.4)
                )
            images.append(w.render_depth(eye, rot))
        finally:
            w.close()
    far = sensors.clip_planes(cam)[1]
    return *images, sensors.floor_depth(sensors.pixel_rays(cam), eye, rot, far)


@pytest.mark.parametrize(
    ("terrain", "robot_in_view", "occluded"),
    [([], False, (0, 0)), ([], True, (4000, 12000)), ([BOX_AHEAD], True, (4000, 20000))],
    ids=["flat-sky", "legs", "legs-and-box"],
)
def test_the_computed_floor_is_tinyrenderers_own(
    terrain: list, robot_in_view: bool, occluded: tuple[int, int]
) -> None:
    """The render worker's floor is computed, not drawn: every pixel reads what TinyRenderer
    renders with the floor drawn, to its depth buffer's resolution: the floor, the sky (the far
    plane) and the legs and the box in front of the floor (how many pixels they hide: `occluded`
    (min, max))."""
    theirs, ours, floor = _floor_pair(terrain, robot_in_view)
    assert ours.dtype == theirs.dtype == np.float32
    assert np.all(np.abs(ours - theirs) <= DEPTH_BUFFER_REL * theirs)
    far = sensors.clip_planes(CFG.camera)[1]
    sky = floor == np.float32(far)  # the floor's rays that miss it within the far plane
    assert (np.count_nonzero(sky) > 5000) == (not robot_in_view)
    assert occluded[0] <= np.count_nonzero(ours < floor - 0.01) <= occluded[1]


def test_the_render_world_does_not_draw_the_floor() -> None:
    """TinyRenderer skips the transparent floor (its fill was most of a frame's CPU): with the
    robot out of view, a flat world renders nothing but the far plane."""
    w = World(CFG, build_terrain([]))
    try:
        w.reset(np.array([10.0, 10.0, 0.3]), 0.0, STANCE)
        eye, rot = sensors.camera_pose(CFG.camera, np.array([0.0, 0.0, 0.2]), np.eye(3))
        far = sensors.clip_planes(CFG.camera)[1]
        assert np.all(w._rendered_depth(eye, rot) > 0.99 * far)
        assert np.mean(w.render_depth(eye, rot) < CFG.camera.max_range_m) > 0.9  # the floor's
    finally:
        w.close()


def test_the_floor_depth_is_the_ray_plane_crossing() -> None:
    """Per pixel, eye + depth R (x, y, 1) lies on z = 0, and a ray level or rising reads far."""
    cam = CFG.camera
    rays = sensors.pixel_rays(cam)
    eye, rot = sensors.camera_pose(cam, np.array([0.0, 0.0, 0.2]), rot_rpy(0.0, -0.5, 0.0))
    depth = sensors.floor_depth(rays, eye, rot, far=50.0)
    x, y = np.meshgrid(*rays)
    world_z = eye[2] + depth * (np.stack([x, y, np.ones_like(x)], -1) @ rot.T)[..., 2]
    hit = depth < 50.0
    assert 0.2 < hit.mean() < 0.8  # the horizon crosses the image
    assert np.abs(world_z[hit]).max() < 1e-6 * depth[hit].max()
    assert np.all(world_z[~hit] > 0.0)  # above the floor up to the far plane


def test_rendered_terrain_is_where_the_true_height_says() -> None:
    """Back-project a rendered frame of a heightfield and a ramp: the points lie on the true
    terrain height except on faces seen edge-on (steps)."""
    heights = np.random.default_rng(5).uniform(0.0, 0.1, (12, 15)).tolist()
    entries = [
        {"type": "heightfield", "origin_m": [0.0, -0.5], "cell_m": 0.1, "heights_m": heights},
        {
            "type": "ramp",
            "start_x_m": 0.2,
            "length_m": 0.5,
            "width_m": 1.0,
            "angle_deg": 20,
            "top_m": 0.1,
            "y_m": 1.0,
        },
    ]
    terrain = build_terrain(entries)
    cam = CFG.camera
    w = World(CFG, terrain)
    try:
        w.reset(np.array([10.0, 10.0, 0.3]), 0.0, STANCE)
        frames = [
            sensors.camera_pose(cam, np.array(pos), np.eye(3))
            for pos in ([0.2, 0.0, 0.5], [0.0, 1.0, 0.4])
        ]
        depths = [w.render_depth(eye, rot) for eye, rot in frames]
    finally:
        w.close()
    v, u = np.mgrid[0 : cam.height_px, 0 : cam.width_px]
    ray = np.stack([(u - cam.cx_px) / cam.fx_px, (v - cam.cy_px) / cam.fy_px, np.ones(u.shape)], -1)
    for (eye, rot), z in zip(frames, depths, strict=True):
        pts = eye + z[..., None] * (ray @ rot.T)
        err = np.abs(pts[..., 2] - terrain_height(terrain, pts[..., 0], pts[..., 1]))
        assert np.median(err) < 1e-4 and np.mean(err < 0.001) > 0.95


def test_pose_robot_puts_the_body_and_every_joint_where_asked() -> None:
    w = World(CFG, build_terrain([]))
    try:
        joints = STANCE + np.linspace(-0.2, 0.2, 18)
        orientation = np.array(p.getQuaternionFromEuler([0.1, -0.2, 0.3]))
        w.pose_robot(np.array([0.4, -0.3, 0.2]), orientation, joints)
        position, got = w.base_pose()
        assert np.allclose(position, [0.4, -0.3, 0.2]) and np.allclose(got, orientation)
        assert np.allclose(w.joint_states().position, joints)
    finally:
        w.close()


def test_physics_is_deterministic() -> None:
    def run() -> np.ndarray:
        w = standing_world()
        try:
            out = []
            for k in range(50):
                w.set_targets(STANCE + 0.3 * math.sin(0.3 * k) * np.tile([1.0, 0.5, -0.5], 6))
                w.step()
                b = w.body()
                out.append(np.concatenate([b.position, b.rpy, w.joint_states().position]))
            return np.array(out)
        finally:
            w.close()

    a, b = run(), run()
    assert np.array_equal(a, b) and np.abs(a[-1, :2] - a[0, :2]).max() > 1e-5  # it moved (m)
