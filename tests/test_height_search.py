"""The height search (eqs. 11-14) on depth images rendered analytically from the camera
model: flat floors, a 50 mm box, its shadow, holes, out-of-view and out-of-range footholds,
the choice of the newest snapshot, the first crossing from above, and the vectorised search
against both references: the same algorithm as plain Python loops, and the scalar early-exit
loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.height import search
from services.height.frames import (
    CameraMount,
    camera_to_body,
    tilt_rotation,
    world_to_snapshot_body,
)
from services.height.reference import terrain_heights_plain_loop, terrain_heights_scalar
from services.height.ring import SnapshotRing, Snapshots
from services.height.search import (
    MIXED_FACTOR,
    Heights,
    Sweep,
    may_see,
    mixed_pixel,
    snapshot_crossings,
    terrain_heights,
)
from services.height.synthetic import (
    Box,
    Intrinsics,
    box_on_floor,
    camera_rays_world,
    render_depth,
)
from shared.config import RobotConfig

CFG = RobotConfig()
MOUNT = CameraMount.from_config(CFG.camera)
INTR = Intrinsics(424, 240, 213.5, 213.5, 211.0, 117.0)
CANDIDATES = Sweep(-CFG.gait.body_height_m).heights()
BOX = box_on_floor(0.40, 0.0, 0.16, 0.20, 0.05)  # top from x 0.32 to 0.48, y -0.1 to 0.1


def snapshots(
    poses: list[np.ndarray],
    boxes: tuple[Box, ...] = (),
    mount: CameraMount = MOUNT,
    holes: list[np.ndarray] | None = None,
    attitudes: list[tuple[float, float]] | None = None,
) -> Snapshots:
    """A ring of rendered snapshots, oldest first; holes[i] (bool image) zeroes pixels;
    attitudes[i] (roll, pitch) tilts the body (level if None)."""
    ring = SnapshotRing()
    for i, pose in enumerate(poses):
        tilt = (0.0, 0.0) if attitudes is None else attitudes[i]
        depth = render_depth(pose, mount, INTR, boxes, CFG.camera.min_range_m, attitude=tilt)
        if holes is not None:
            depth[holes[i]] = 0
        ring.push(depth, 0.001, INTR.array, pose, float(i), attitude=tilt)
    return ring.view()


def query(world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount = MOUNT) -> Heights:
    return terrain_heights(np.asarray(world_xy, float), snaps, mount, CANDIDATES)


def floor_points(pose: np.ndarray, mount: CameraMount, pixels: np.ndarray) -> np.ndarray:
    """World (x, y) where the rays of pixels (N, 2) = (u, v) meet the floor z = 0."""
    origin, dirs = camera_rays_world(pose, mount, INTR)
    d = dirs[pixels[:, 1], pixels[:, 0]]
    return (origin + d * (-origin[2] / d[:, 2:3]))[:, :2]


GRID = np.array([(u, v) for u in (40, 120, 211, 300, 380) for v in range(20, 240, 30)])


def pixels_seeing_floor(snaps: Snapshots) -> np.ndarray:
    """Grid pixels whose floor depth is clear of the camera's range limits."""
    d = snaps.depth[0][GRID[:, 1], GRID[:, 0]] * 1e-3
    return GRID[(d > CFG.camera.min_range_m + 0.01) & (d < CFG.camera.max_range_m - 0.1)]


@pytest.mark.parametrize("body_height", [0.08, 0.10, 0.14])
@pytest.mark.parametrize("tilt_deg", [30.0, 45.0, 60.0])
def test_flat_floor_reads_zero_within_2_mm(body_height: float, tilt_deg: float) -> None:
    mount = dataclasses.replace(MOUNT, tilt_rad=np.radians(tilt_deg), left_imager_m=0.0175)
    pose = np.array([1.3, -0.4, body_height, 0.7])
    snaps = snapshots([pose], mount=mount)
    pixels = pixels_seeing_floor(snaps)
    assert len(pixels) >= 8
    got = query(floor_points(pose, mount, pixels), snaps, mount)
    assert got.valid.all()
    np.testing.assert_allclose(got.height, 0.0, atol=0.002)


def test_box_top_reads_50_mm_and_the_floor_beside_it_0() -> None:
    snaps = snapshots([np.array([0.0, 0.0, 0.10, 0.0])], (BOX,))
    top = [(x, y) for x in (0.35, 0.40, 0.45) for y in (-0.06, 0.0, 0.06)]
    beside = [(0.40, -0.20), (0.40, 0.20), (0.26, 0.0), (0.30, 0.15)]
    got = query(top + beside, snaps)
    assert got.valid.all()
    np.testing.assert_allclose(got.height[: len(top)], 0.05, atol=0.002)
    np.testing.assert_allclose(got.height[len(top) :], 0.0, atol=0.002)


@pytest.mark.parametrize(("roll_deg", "pitch_deg"), [(3.0, 0.0), (0.0, -4.0), (-2.5, 3.5)])
def test_a_tilted_body_reads_the_box_and_the_floor(roll_deg: float, pitch_deg: float) -> None:
    """The snapshot's roll and pitch turn the level candidates into the tilted body: the box
    top and the floor read right; taken as level, the same image reads them 0.5-2.5 cm off."""
    tilt = (np.radians(roll_deg), np.radians(pitch_deg))
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    xy = [(0.35, -0.05), (0.38, 0.05), (0.36, -0.16), (0.27, 0.1), (0.30, -0.12)]
    want = [0.05, 0.05, 0.0, 0.0, 0.0]
    snaps = snapshots([pose], (BOX,), attitudes=[tilt])
    got = query(xy, snaps)
    assert got.valid.all()
    np.testing.assert_allclose(got.height, want, atol=0.002)
    as_level = query(xy, dataclasses.replace(snaps, attitude=np.zeros((1, 2))))
    assert np.max(np.abs(np.where(as_level.valid, as_level.height, 1.0) - want)) > 0.005


def test_world_height_adds_the_snapshot_body_z() -> None:
    """Eq. 14: the same view from a body standing 0.2 m higher on a 0.2 m higher floor."""
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    snaps = snapshots([pose], (BOX,))
    lifted = dataclasses.replace(snaps, pose=snaps.pose + np.array([0.0, 0.0, 0.2, 0.0]))
    xy = [(0.40, 0.0), (0.26, 0.0)]
    np.testing.assert_allclose(query(xy, lifted).height, query(xy, snaps).height + 0.2)


@pytest.mark.parametrize("x", [0.482, 0.50, 0.56])
def test_a_foothold_in_the_shadow_of_the_box_is_unknown(x: float) -> None:
    """Behind the box as the camera sees it the first crossing from above is the grazing ray
    over its far top edge (49, 44, 26 mm here over a 0 mm floor): the measured depth jumps
    there from the edge to the floor behind, so it is a shadow's edge, not the surface."""
    got = query([(x, 0.0)], snapshots([np.array([0.0, 0.0, 0.10, 0.0])], (BOX,)))
    assert not got.valid[0] and got.height[0] == 0.0 and got.seq[0] == -1


RUBBLE_BOX = box_on_floor(0.60, -0.10, 0.10, 0.08, 0.03)  # 30 mm; far edge x 0.65, y -0.14..-0.06


@pytest.mark.parametrize("xy", [(0.652, -0.14), (0.656, -0.14), (0.656, -0.136)])
def test_just_past_a_box_off_the_centre_line_no_grazing_ray_is_read(
    xy: tuple[float, float], monkeypatch: pytest.MonkeyPatch
) -> None:
    """2-6 mm past a 30 mm box's far edge, off the camera's centre line, the first crossing
    from above is the grazing ray over the edge (27-28 mm over the 0 mm floor) with no jump a
    shadow's edge would show; its sample blends the top's pixels with the floor's far behind
    (`mixed_pixel`): unknown. The top still reads 30 mm."""
    snaps = snapshots([np.array([-0.1, 0.0, 0.12, 0.0])], (RUBBLE_BOX,))
    got = query([xy, (0.60, -0.10)], snaps)
    assert not got.valid[0] and got.valid[1] and abs(got.height[1] - 0.03) < 0.002
    monkeypatch.setattr(search, "MIXED_FACTOR", np.inf)  # without the test: the grazing ray
    assert query([xy], snaps).height[0] > 0.025


def test_a_mixed_pixel_spans_more_than_the_factor_times_a_level_surfaces_step() -> None:
    """The bound: measured^2 / (fy D) a pixel, D the camera over the candidate; at or below
    the camera's height any spread is a surface."""
    depth, d, fy = 0.4, 0.16, 213.5  # m, m, px
    level = depth * depth / (fy * d)
    h = MOUNT.origin[2] - d
    assert not mixed_pixel(MIXED_FACTOR * level * 0.99, depth, h, MOUNT.origin[2], fy)
    assert mixed_pixel(MIXED_FACTOR * level * 1.01, depth, h, MOUNT.origin[2], fy)
    assert not mixed_pixel(1.0, depth, MOUNT.origin[2], MOUNT.origin[2], fy)


def test_a_short_shadow_reads_its_grazing_ray_at_most_four_steps_high() -> None:
    """A 3 mm slab casts a 7 mm shadow: no bigger jump than a level surface's, so the
    crossing stands, an upper bound within 4 candidate steps (the bound of the docstring)."""
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    slab = box_on_floor(0.40, 0.0, 0.16, 0.20, 0.003)  # far edge at x 0.48
    got = query([(0.481, 0.0), (0.483, 0.0)], snapshots([pose], (slab,)))
    assert got.valid.all()
    assert np.all((got.height > 0.0) & (got.height <= 4 * Sweep(0.0).step_m))


def test_a_view_in_the_shadow_leaves_the_answer_to_an_older_view_that_saw_it() -> None:
    """The older snapshot looks down on the foothold from beyond the box, the newer one
    from behind it, where the foothold lies in the box's shadow: the older answers."""
    xy = [(0.56, 0.0)]
    ahead, behind = np.array([0.3, 0.0, 0.10, 0.0]), np.array([0.0, 0.0, 0.10, 0.0])
    got = query(xy, snapshots([ahead, behind], (BOX,)))
    assert got.valid[0] and got.seq[0] == 0 and abs(got.height[0]) < 0.002


def test_holes_at_the_foothold_make_it_unknown_holes_elsewhere_do_not() -> None:
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    xy = floor_points(pose, MOUNT, np.array([(211, 130)]))
    vv, uu = np.mgrid[0 : INTR.height, 0 : INTR.width]
    near = (uu - 211) ** 2 + (vv - 130) ** 2 <= 4**2
    far = (uu - 60) ** 2 + (vv - 60) ** 2 <= 20**2
    assert not query(xy, snapshots([pose], holes=[near])).valid[0]
    got = query(xy, snapshots([pose], holes=[far]))
    assert got.valid[0] and abs(got.height[0]) < 0.002


def test_out_of_view_and_out_of_range_are_unknown() -> None:
    snaps = snapshots([np.array([0.0, 0.0, 0.10, 0.0])])
    behind, aside, far_ahead, too_near = (-0.3, 0.0), (0.4, 1.5), (2.0, 0.0), (0.15, 0.0)
    got = query([behind, aside, far_ahead, too_near, (0.4, 0.0)], snaps)
    np.testing.assert_array_equal(got.valid, [False, False, False, False, True])
    np.testing.assert_array_equal(got.height[:4], 0.0)
    np.testing.assert_array_equal(got.seq[:4], -1)


def test_terrain_outside_the_sweep_is_unknown() -> None:
    """Body 0.3 m above the floor: the floor lies below every candidate (no crossing)."""
    got = query([(0.6, 0.0)], snapshots([np.array([0.0, 0.0, 0.30, 0.0])]))
    assert not got.valid[0] and got.height[0] == 0.0


def test_empty_ring_or_no_footholds() -> None:
    assert not query([(0.4, 0.0)], SnapshotRing().view()).valid.any()
    assert len(query(np.zeros((0, 2)), snapshots([np.array([0.0, 0.0, 0.1, 0.0])])).valid) == 0


def test_the_newest_snapshot_that_sees_the_foothold_wins() -> None:
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    xy = [(0.40, 0.0)]
    # the older view shows the floor, the newer the box: the newer one's 50 mm
    ring = SnapshotRing()
    for i, boxes in enumerate([(), (BOX,)]):
        ring.push(render_depth(pose, MOUNT, INTR, boxes), 0.001, INTR.array, pose, float(i))
    got = query(xy, ring.view())
    assert got.seq[0] == 1 and abs(got.height[0] - 0.05) < 0.002 and got.stamp[0] == 1.0
    # a hole in the newest view at the foothold: the older one answers
    holey = ring.view().depth[-1]
    holey[:] = 0
    got = query(xy, ring.view())
    assert got.seq[0] == 0 and abs(got.height[0]) < 0.002
    # the body walked past: the foothold is behind the newest camera, an older one saw it
    walk = [np.array([x, 0.0, 0.10, 0.0]) for x in (0.0, 0.1, 0.2, 0.3, 0.4)]
    got = query([(0.42, 0.05)], snapshots(walk, (BOX,)))  # nearer than the range from x >= 0.2
    assert got.seq[0] == 1 and abs(got.height[0] - 0.05) < 0.002


@pytest.fixture(scope="module", params=["default mount", "tilted 30 deg, offset imager"])
def walk(request: pytest.FixtureRequest) -> tuple[Snapshots, CameraMount]:
    """Six snapshots along a curving walk among boxes, with speckle holes, the body tilted."""
    mount = MOUNT
    if request.param != "default mount":
        mount = dataclasses.replace(MOUNT, tilt_rad=np.radians(30), left_imager_m=-0.02)
    rng = np.random.default_rng(7)
    poses = [np.array([0.1 * k, 0.02 * k, 0.10 + 0.005 * k, 0.08 * k]) for k in range(6)]
    tilts = [(0.03 * np.sin(k), 0.04 * np.cos(k)) for k in range(6)]  # up to 2.3 deg
    holes = [rng.random((INTR.height, INTR.width)) < 0.02 for _ in poses]
    boxes = (
        box_on_floor(0.6, 0.1, 0.2, 0.3, 0.05),
        box_on_floor(0.9, 0.4, 0.3, 0.2, 0.08),
        Box((0.8, -0.1, 0.06), (0.1, 0.1, 0.04)),  # floating: two surfaces on one line
    )
    return snapshots(poses, boxes, mount, holes, tilts), mount


REFERENCES = {"plain loop": terrain_heights_plain_loop, "scalar loop": terrain_heights_scalar}


def assert_references_agree(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount = MOUNT, refs: tuple = ()
) -> Heights:
    """Both references (or those named) give the vectorised result: the same validity and
    snapshot choice, heights within 1e-9 m. Returns the vectorised result."""
    xy = np.asarray(world_xy, float).reshape(-1, 2)
    fast = terrain_heights(xy, snaps, mount, CANDIDATES)
    for name in refs or REFERENCES:
        ref = REFERENCES[name](xy, snaps, mount, CANDIDATES)
        np.testing.assert_array_equal(ref.valid, fast.valid, err_msg=name)
        np.testing.assert_array_equal(ref.seq, fast.seq, err_msg=name)
        np.testing.assert_array_equal(ref.stamp, fast.stamp, err_msg=name)
        np.testing.assert_allclose(ref.height, fast.height, rtol=0, atol=1e-9, err_msg=name)
    return fast


def scene_flat_floor() -> tuple[np.ndarray, Snapshots, CameraMount]:
    mount = dataclasses.replace(MOUNT, tilt_rad=np.radians(30.0), left_imager_m=0.0175)
    pose = np.array([1.3, -0.4, 0.10, 0.7])
    snaps = snapshots([pose], mount=mount)
    return floor_points(pose, mount, pixels_seeing_floor(snaps)[::3]), snaps, mount


def scene_box() -> tuple[np.ndarray, Snapshots, CameraMount]:
    xy = [(0.35, -0.06), (0.40, 0.0), (0.45, 0.06), (0.40, -0.20), (0.26, 0.0), (0.56, 0.0)]
    return np.array(xy), snapshots([np.array([0.0, 0.0, 0.10, 0.0])], (BOX,)), MOUNT


def scene_holes() -> tuple[np.ndarray, Snapshots, CameraMount]:
    pose = np.array([0.0, 0.0, 0.10, 0.0])
    xy = floor_points(pose, MOUNT, np.array([(211, 130), (60, 60), (300, 180)]))
    vv, uu = np.mgrid[0 : INTR.height, 0 : INTR.width]
    near = (uu - 211) ** 2 + (vv - 130) ** 2 <= 4**2
    far = (uu - 60) ** 2 + (vv - 60) ** 2 <= 20**2
    return xy, snapshots([pose, pose], holes=[far, near]), MOUNT


def scene_out_of_view() -> tuple[np.ndarray, Snapshots, CameraMount]:
    xy = [(-0.3, 0.0), (0.4, 1.5), (2.0, 0.0), (0.15, 0.0), (0.4, 0.0)]
    poses = [np.array([0.0, 0.0, 0.30, 0.0]), np.array([0.0, 0.0, 0.10, 0.0])]
    return np.array(xy), snapshots(poses), MOUNT  # the older, 0.3 m high: outside the sweep


def scene_walk_past() -> tuple[np.ndarray, Snapshots, CameraMount]:
    walk = [np.array([x, 0.0, 0.10, 0.0]) for x in (0.0, 0.1, 0.2, 0.3, 0.4)]
    return np.array([(0.42, 0.05), (0.6, 0.0), (0.3, -0.1)]), snapshots(walk, (BOX,)), MOUNT


@pytest.mark.parametrize(
    "make",
    [scene_flat_floor, scene_box, scene_holes, scene_out_of_view, scene_walk_past],
    ids=lambda f: f.__name__.removeprefix("scene_"),
)
def test_both_references_equal_the_vectorised_search(make) -> None:
    xy, snaps, mount = make()
    got = assert_references_agree(xy, snaps, mount)
    assert len(got.valid) >= 3
    if make is scene_out_of_view:
        np.testing.assert_array_equal(got.valid, [False, False, False, False, True])
    if make is scene_holes:
        np.testing.assert_array_equal(got.valid, [True, True, True])
        np.testing.assert_array_equal(got.seq, [0, 1, 1])  # the newest has a hole at the first
    if make is scene_walk_past:
        assert got.seq[0] == 1


def test_the_plain_loop_evaluates_every_candidate(monkeypatch: pytest.MonkeyPatch) -> None:
    """No early exit: every snapshot x foothold x candidate is sampled, as in the vectorised
    search (which samples them all in one call)."""
    import services.height.reference as reference

    xy, snaps, mount = scene_walk_past()
    calls = []
    sample = reference.sample_bilinear
    monkeypatch.setattr(reference, "sample_bilinear", lambda *a: calls.append(a[3]) or sample(*a))
    reference.terrain_heights_plain_loop(xy, snaps, mount, CANDIDATES)
    assert len(calls) == len(snaps) * len(xy) * len(CANDIDATES)


def test_both_references_on_a_grid_over_the_walk(walk: tuple[Snapshots, CameraMount]) -> None:
    snaps, mount = walk
    xs, ys = np.meshgrid(np.linspace(-0.2, 1.4, 7), np.linspace(-0.6, 0.8, 6))
    got = assert_references_agree(np.column_stack([xs.ravel(), ys.ravel()]), snaps, mount)
    assert 0.1 < got.valid.mean() < 0.9 and len(set(got.seq[got.valid].tolist())) >= 3


FEET = st.lists(st.tuples(st.floats(-0.2, 1.4), st.floats(-0.6, 0.8)), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(FEET)
def test_vectorised_search_equals_the_scalar_loop(
    walk: tuple[Snapshots, CameraMount], feet: list[tuple[float, float]]
) -> None:
    snaps, mount = walk
    assert_references_agree(np.array(feet), snaps, mount, ("scalar loop",))


@settings(max_examples=12, deadline=None)  # ~15 ms per foothold: kept small
@given(st.lists(st.tuples(st.floats(-0.2, 1.4), st.floats(-0.6, 0.8)), min_size=1, max_size=2))
def test_vectorised_search_equals_the_plain_loop(
    walk: tuple[Snapshots, CameraMount], feet: list[tuple[float, float]]
) -> None:
    snaps, mount = walk
    assert_references_agree(np.array(feet), snaps, mount, ("plain loop",))


def test_the_walk_fixture_exercises_both_outcomes(walk: tuple[Snapshots, CameraMount]) -> None:
    """The equality tests above mean something only if the scene yields known and unknown
    footholds and more than one snapshot."""
    snaps, mount = walk
    xs, ys = np.meshgrid(np.linspace(-0.2, 1.4, 17), np.linspace(-0.6, 0.8, 15))
    got = terrain_heights(np.column_stack([xs.ravel(), ys.ravel()]), snaps, mount, CANDIDATES)
    assert 0.2 < got.valid.mean() < 0.9
    assert len(set(got.seq[got.valid].tolist())) >= 4
    assert got.height.max() > 0.07


def every_snapshot(world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount) -> Heights:
    """The search without its shortcuts: every snapshot asked for every foothold, the newest
    with a crossing taken (what `crossing_heights` did before it went newest first)."""
    xy = world_to_snapshot_body(world_xy[None], snaps.pose[:, None])
    tilt = tilt_rotation(snaps.attitude)
    crossing = np.zeros((len(snaps), len(world_xy), 3))
    found = np.zeros((len(snaps), len(world_xy)), bool)
    for s in range(len(snaps)):
        crossing[s], found[s] = snapshot_crossings(xy[s], tilt[s], snaps, s, mount, CANDIDATES)
    z_body = np.einsum("sj,sfj->sf", tilt[:, 2], camera_to_body(crossing, mount))
    newest = len(snaps) - 1 - np.argmax(found[::-1], axis=0)
    ok, feet = found.any(axis=0), np.arange(len(world_xy))
    z_world = z_body[newest, feet] + snaps.pose[newest, 2]
    return Heights(
        np.where(ok, z_world, 0.0),
        ok,
        np.where(ok, snaps.seq[newest], -1),
        np.where(ok, snaps.stamp[newest], 0.0),
    )


def test_newest_first_and_skipped_views_change_no_bit(walk: tuple[Snapshots, CameraMount]) -> None:
    """Over a grid reaching past every image border, the search equals asking every snapshot
    for every foothold to the bit, and a foothold `may_see` skips is found in no snapshot."""
    snaps, mount = walk
    xs, ys = np.meshgrid(np.linspace(-1.0, 2.5, 36), np.linspace(-1.5, 1.8, 34))
    xy = np.column_stack([xs.ravel(), ys.ravel()])
    got, want = terrain_heights(xy, snaps, mount, CANDIDATES), every_snapshot(xy, snaps, mount)
    for name in ("height", "valid", "seq", "stamp"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    level = world_to_snapshot_body(xy[None], snaps.pose[:, None])
    tilt = tilt_rotation(snaps.attitude)
    skipped = 0
    for s in range(len(snaps)):
        seen = may_see(level[s], tilt[s], snaps, s, mount, CANDIDATES)
        _, found = snapshot_crossings(level[s], tilt[s], snaps, s, mount, CANDIDATES)
        assert not (found & ~seen).any()
        skipped += int((~seen).sum())
    assert skipped > len(xy) and got.valid.any()  # both shortcuts were taken
