"""The planner's world body pose estimate (x, y, z, yaw), published with every FootTargets.

Legged odometry: a planted foot does not move in the world. Its world position is stored
when it touches down (the paper's drift correction, sec. 3.1.2: recomputed from the body pose
estimate and the planner's body-frame foot position, not taken from the prediction), and
while it supports, the body pose is the rigid 2-D transform that maps the support feet's
body-frame positions onto their world positions (a least-squares fit over the 3 or 6 planted
feet; exact when they move rigidly, as the planner moves them); z = mean(support world z -
support body z).

Corrections, complementary-filter style: each new valid LPS fix pulls x, y toward it and
each IMU sample pulls yaw toward the IMU yaw, with the time constant
guidance.lps_filter_tau_s; z is pulled with the longer LPS_Z_TAU_S. x, y and yaw are corrected
by moving the stored world positions of the planted feet rigidly with the pose (so the next
fit returns the corrected pose); z by an offset that the planner's foot heights never see (an
LPS jitter must not bounce the body).

Decision (z). The height service answers in the estimate's world (eq. 14 with the snapshot's
pose z) and the planner turns that back with the pose z of the request, so every change of
the z offset between a snapshot and its use lands on a foot's height. At 0.3 s the 5 mm LPS
noise moved it ~3 mm from one step to the next: a tripod landed that much high or low, the
body rocked between the tripods and the late tripod slipped. The odometry's z drifts only
when a foot lands off its planned height, but then (rubble) by up to 1-2 cm, and every
terrain height read meanwhile is off by as much. LPS_Z_TAU_S = 1 s halves the step-to-step
noise (1.2 mm) and still takes such a drift out within a step or two (measured: flat
foothold error rms 3.8 -> 3.2 mm, rubble terrain height error rms 6.4 -> 5.6 mm; 3 s: 3.0
and 8.0).

Initial pose (decision): the mean of the valid fixes of the first INITIAL_AVERAGE_S, taken
standing (`StandingFixes`; the planner node's setting): one fix is off by the LPS noise (the
sim's first one by 13 mm), and the first step's footholds are predicted from it.

Latency: in the sim a fix (and an IMU sample) published before clock k measures the body
after the targets of tick k-1, so the estimate trails the body by about one tick of motion
(v dt: 2 mm at 0.1 m/s, below the LPS noise); no compensation is attempted.

      world                 odometry: pose = fit(body xy of support -> world xy of support)
        ^   o    o          LPS/IMU:  pose' = pose + k (measurement - pose)
        |     []            planted feet: world' = pose' . pose^-1 . world
        |   o    o
        +-------->          Initialised from the mean of the first fixes and the IMU yaw.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.planner.plane import move_rigidly, to_world
from shared.geometry import N_LEGS, wrap_angle
from shared.messages import LpsFix

LPS_Z_TAU_S = 1.0  # s, z filter (see the module docstring)
INITIAL_AVERAGE_S = 0.4  # s of fixes averaged for the initial pose: 5 at 10 Hz, noise / sqrt(5)


def fit_rigid_2d(body_xy: np.ndarray, world_xy: np.ndarray) -> np.ndarray:
    """Planar pose (x, y, yaw) that best maps (n, 2) body points onto world points, n >= 2
    (least squares; the 2-D Kabsch solution in closed form)."""
    pb, pw = body_xy - body_xy.mean(axis=0), world_xy - world_xy.mean(axis=0)
    yaw = np.arctan2(np.sum(pb[:, 0] * pw[:, 1] - pb[:, 1] * pw[:, 0]), np.sum(pb * pw))
    c, s = np.cos(yaw), np.sin(yaw)
    mb = body_xy.mean(axis=0)
    t = world_xy.mean(axis=0) - np.array([c * mb[0] - s * mb[1], s * mb[0] + c * mb[1]])
    return np.array([t[0], t[1], yaw])


@dataclass
class StandingFixes:
    """The valid LPS fixes of a robot standing before it first walks, averaged over
    `window_s` from the first one (a repeated fix counts once)."""

    window_s: float
    first: float | None = None
    last: float = -np.inf
    total: np.ndarray = field(default_factory=lambda: np.zeros(3))
    count: int = 0

    def add(self, fix: LpsFix) -> bool:
        """Take a valid fix; True once the window is over (then `mean` is the position)."""
        if fix.stamp > self.last:
            self.first = fix.stamp if self.first is None else self.first
            self.last = fix.stamp
            self.total = self.total + fix.position
            self.count += 1
        return fix.stamp - self.first >= self.window_s - 1e-9

    @property
    def mean(self) -> np.ndarray:
        return self.total / self.count


def filter_gain(dt: float, tau: float) -> float:
    """Complementary-filter gain of one measurement dt apart: 1 - exp(-dt / tau)."""
    return 1.0 if tau <= 0.0 else float(1.0 - np.exp(-dt / tau))


class PoseEstimator:
    """World positions of the feet and the LPS z offset; the pose follows from the feet."""

    def __init__(self) -> None:
        self.world_xy = np.zeros((N_LEGS, 2))
        self.z_offset = 0.0  # estimate z - planner (odometry) z

    def initialise(self, pose: np.ndarray, feet_xy: np.ndarray) -> None:
        """All feet planted at `feet_xy` (body) under the planar pose (x, y, yaw)."""
        self.world_xy = to_world(pose, feet_xy)
        self.z_offset = 0.0

    def pose(self, feet_body: np.ndarray, support: np.ndarray, support_z: np.ndarray) -> np.ndarray:
        """(x, y, z, yaw) from the support feet (boolean mask): their body positions (6, 3),
        stored world xy and planner-frame world heights `support_z` (6,)."""
        x, y, yaw = fit_rigid_2d(feet_body[support, :2], self.world_xy[support])
        z = float(np.mean(support_z[support] - feet_body[support, 2])) + self.z_offset
        return np.array([x, y, z, yaw])

    def place(self, legs: np.ndarray, feet_body: np.ndarray, pose: np.ndarray) -> None:
        """Drift correction: feet touching down are where the pose puts them (index array)."""
        self.world_xy[legs] = to_world(pose[[0, 1, 3]], feet_body[legs, :2])

    def correct(self, pose: np.ndarray, target: np.ndarray) -> None:
        """Move the estimate from `pose` to `target` (both x, y, z, yaw)."""
        self.world_xy = move_rigidly(self.world_xy, pose[[0, 1, 3]], target[[0, 1, 3]])
        self.z_offset += target[2] - pose[2]

    def correct_lps(
        self, pose: np.ndarray, position: np.ndarray, gain: float, gain_z: float
    ) -> None:
        """Pull x, y (with `gain`) and z (with `gain_z`) toward an LPS fix of the body origin."""
        target = pose.copy()
        target[:3] += np.array([gain, gain, gain_z]) * (np.asarray(position) - pose[:3])
        self.correct(pose, target)

    def correct_yaw(self, pose: np.ndarray, yaw: float, gain: float) -> None:
        """Pull yaw toward the IMU yaw (the short way round)."""
        target = pose.copy()
        target[3] += gain * wrap_angle(yaw - pose[3])
        self.correct(pose, target)
