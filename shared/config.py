r"""The robot config: one YAML file, the single source of truth for geometry, limits, gains and
the camera mount (DEVELOPERS.md, design point 6).

Every key states its unit in its name (`_m`, `_deg`, `_hz`, `_s`, ...) and in `docs/config.md`.
The schema below is the definition: each section is a frozen dataclass, each field carries its
unit, range and meaning. `load_config` checks a YAML file against it and raises `ConfigError`
naming the key and the expected range for any missing, unknown or out-of-range value.

Frames (used everywhere in the project):

        +x (forward)                 legs, seen from above: leg 1 straight ahead, numbered
          ^                          clockwise at 60 deg (the paper's alpha, "the clockwise
          |                          rotation relative to leg 1", eqs. 2-4; sec. 4 names leg 1
  +y <----o  body frame, z up        the front leg, 2 front right, 3 back right, 6 front left):
   (left)                                     1
                                         6 /     \ 2
                                          |       |
                                         5 \     / 3
                                              4
  The default robot is that hexagonal one (ref. [8]); config/phantomx.yaml is a rectangular
  PhantomX-like body numbered the same way round (1 front right, 2 middle right, ..., 6 front left).
  Tripod A = legs 1, 3, 5; tripod B = legs 2, 4, 6. The world frame is ENU (x east, y north,
  z up); yaw is counter-clockwise from world +x.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from shared.keys import ROBOT_ID_PATTERN
from shared.safeyaml import YamlError, key_name, load_yaml, load_yaml_file, short_repr
from shared.scenario import Scenario

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "config" / "robot.yaml"
# A serial port: an absolute device path without spaces, or "" (the device is not used).
PORT_PATTERN = r"(/\S+)?"
# First line of a run config file (`write_run_config`): it holds its scenario's overrides.
RUN_CONFIG_HEADER = "# hexapod run config: robot config + scenario overrides + --set, resolved"


class ConfigError(ValueError):
    """A config value is missing, unknown, of the wrong type or out of range."""


def _f(default: Any, unit: str, lo: float | None, hi: float | None, doc: str) -> Any:
    """A field with its unit, inclusive range [lo, hi] and meaning."""
    return field(default=default, metadata={"unit": unit, "min": lo, "max": hi, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    """A text field that is one of `choices`."""
    return field(default=default, metadata={"unit": "-", "choices": choices, "doc": doc})


def _port(default: str, doc: str) -> Any:
    """A serial port path field: absolute, or empty for no such device."""
    return field(
        default=default,
        metadata={
            "unit": "-",
            "pattern": PORT_PATTERN,
            "expect": "an absolute device path such as /dev/ttyACM0, or '' (no such device)",
            "doc": doc,
        },
    )


def _v(default: list[float], unit: str, lo: float, hi: float, n: int, doc: str) -> Any:
    """A fixed-length list field of numbers, each within [lo, hi]."""
    return field(
        default_factory=lambda: list(default),
        metadata={"unit": unit, "min": lo, "max": hi, "len": n, "doc": doc},
    )


@dataclass(frozen=True)
class LegGeometry:
    """Link lengths of one leg (all six legs are alike)."""

    coxa_m: float = _f(0.0532, "m", 0.005, 0.5, "coxa length, hip yaw axis to femur pitch axis")
    coxa_drop_m: float = _f(0.0, "m", -0.2, 0.2, "femur axis height above the hip (L1z)")
    femur_m: float = _f(0.1019, "m", 0.01, 0.5, "femur length, femur axis to tibia axis")
    tibia_m: float = _f(0.1474, "m", 0.01, 0.5, "tibia length, tibia axis to foot tip")
    foot_radius_m: float = _f(0.01, "m", 0.001, 0.05, "radius of the spherical foot tip")


@dataclass(frozen=True)
class BodyGeometry:
    """Body and hip mounts. Hips are listed for legs 1..6 (see the module docstring)."""

    length_m: float = _f(0.25, "m", 0.05, 1.0, "body box length along x")
    width_m: float = _f(0.2165, "m", 0.05, 1.0, "body box width along y")
    thickness_m: float = _f(0.04, "m", 0.005, 0.3, "body box thickness along z")
    mass_kg: float = _f(2.0, "kg", 0.1, 50.0, "body mass without legs")
    leg_mass_kg: float = _f(0.07, "kg", 0.001, 5.0, "mass of one leg, shared over its links")
    hip_x_m: list[float] = _v(
        [0.125, 0.0625, -0.0625, -0.125, -0.0625, 0.0625], "m", -1.0, 1.0, 6, "hip x, legs 1..6"
    )
    hip_y_m: list[float] = _v(
        [0.0, -0.10825, -0.10825, 0.0, 0.10825, 0.10825], "m", -1.0, 1.0, 6, "hip y, legs 1..6"
    )
    hip_yaw_deg: list[float] = _v(
        [0.0, -60.0, -120.0, 180.0, 120.0, 60.0],
        "deg",
        -180.0,
        180.0,
        6,
        "mount yaw of each coxa, counter-clockwise from body +x",
    )


@dataclass(frozen=True)
class JointLimits:
    """Joint angle limits. Angles: coxa about +z; femur and tibia positive upwards."""

    coxa_min_deg: float = _f(-75.0, "deg", -180.0, 0.0, "coxa lower limit")
    coxa_max_deg: float = _f(75.0, "deg", 0.0, 180.0, "coxa upper limit")
    femur_min_deg: float = _f(-90.0, "deg", -180.0, 0.0, "femur lower limit")
    femur_max_deg: float = _f(90.0, "deg", 0.0, 180.0, "femur upper limit")
    tibia_min_deg: float = _f(-150.0, "deg", -180.0, 0.0, "tibia lower limit (knee bent down)")
    tibia_max_deg: float = _f(0.0, "deg", -90.0, 180.0, "tibia upper limit (leg straight)")


@dataclass(frozen=True)
class Servo:
    """Servo capability, applied by the simulator and the hardware gateway alike."""

    stall_torque_nm: float = _f(1.5, "N m", 0.05, 50.0, "servo stall torque (AX-12A)")
    max_speed_dps: float = _f(354.0, "deg/s", 10.0, 3600.0, "no-load speed (59 rpm)")
    pulse_center_us: float = _f(
        1500.0, "us", 500.0, 2500.0, "PWM pulse at the servo's centre (hardware.joint_offset_deg)"
    )
    pulse_per_rad_us: float = _f(636.6, "us/rad", 50.0, 2000.0, "PWM pulse change per rad")
    pulse_min_us: float = _f(500.0, "us", 100.0, 3000.0, "shortest pulse ever sent")
    pulse_max_us: float = _f(2500.0, "us", 100.0, 3000.0, "longest pulse ever sent")


@dataclass(frozen=True)
class Gait:
    """Tripod gait of the foot trajectory planner (paper eqs. 1-5)."""

    step_size_m: float = _f(0.10, "m", 0.01, 0.3, "S_s, stride length of the fastest foot")
    step_height_m: float = _f(0.04, "m", 0.005, 0.2, "S_h, swing apex above the support plane")
    body_height_m: float = _f(0.14, "m", 0.03, 0.4, "H, body centre above the support plane")
    foot_reach_m: float = _f(
        0.16, "m", 0.05, 0.6, "horizontal distance from hip to the neutral foot position"
    )
    # The caps follow from servo.max_speed_dps (hexapod/workspace.py, `hexapod config --check`):
    # at the full step the joint speeds grow with f, peak 555 deg/s per Hz (crab 90 deg), so
    # 354 deg/s allow 0.64 Hz; 0.6 Hz, and the speeds that need no more: 2 f S_s, and a spin
    # whose outermost foot (0.26 m) goes as fast.
    max_step_frequency_hz: float = _f(
        0.6, "Hz", 0.1, 5.0, "stride frequency limit (what the servos can follow: config --check)"
    )
    # Above guidance.min_speed_mps / (2 S_s) = 0.15 Hz on purpose: the approach to the last
    # waypoint walks shorter steps (30 mm at 0.03 m/s) rather than 3.3 s ones (decisions D7).
    min_step_frequency_hz: float = _f(
        0.5, "Hz", 0.05, 5.0, "slowest stride: below 2 f S_s the step shrinks instead"
    )
    max_speed_mps: float = _f(0.12, "m/s", 0.01, 2.0, "commanded speed limit (<= 2 f_max S_s)")
    max_yaw_rate_dps: float = _f(25.0, "deg/s", 1.0, 180.0, "commanded yaw rate limit")
    accel_mps2: float = _f(0.2, "m/s^2", 0.01, 5.0, "speed ramp for a smooth start")
    halt_decel_mps2: float = _f(
        2.0, "m/s^2", 0.01, 10.0, "speed ramp down on a zero or stale command (a quick halt)"
    )
    halt_hold_s: float = _f(
        5.0,
        "s",
        0.0,
        600.0,
        "a halt holds the feet where they are (tripod stance) this long, then settles on six",
    )
    max_step_up_m: float = _f(0.08, "m", 0.0, 0.3, "highest terrain step the planner accepts")
    # The camera never saw the ground under and around the standing robot; the first steps land
    # there (services/planner/README.md, "Never step blind"). 0.7 m: the neutral feet (<= 0.29
    # m out), and the first two footholds of a front leg straight ahead of the camera, which its
    # own leg hides (the hexagonal robot's leg 1: 0.41 and 0.60 m out).
    flat_start_radius_m: float = _f(
        0.7, "m", 0.0, 5.0, "declared flat: unmeasured ground this near the start pose (0 = none)"
    )
    blind_footholds: str = _choice(
        "hold",
        ("hold", "step"),
        "a foothold neither measured nor declared flat: hold (do not take the step) "
        "or step (onto the last support height, or a drop's lower side beyond one, counted blind)",
    )
    # The planner's heights are in the frame the legs tilt against (services.planner.heights);
    # taking the tilt command over into them brings that frame back to level, so tilt is left
    # with what the planner does not know. Body tilt error while it does: ~ rate x command /
    # tilt.ki (0.4 deg for an 8 deg command).
    tilt_takeover_per_s: float = _f(
        0.25, "1/s", 0.0, 5.0, "rate at which the foot heights take over the tilt command"
    )


@dataclass(frozen=True)
class Camera:
    """Depth camera mount and model (paper eq. 12, Fig. 6)."""

    # The hexagon's leg 1 stands right in front of the camera: mounted 0.1 m up and its depth
    # origin 0.05 m left of the centre plane, the camera sees past that leg to its footholds
    # and to the rear legs' on the same line (docs/decisions.md D30).
    height_m: float = _f(0.1, "m", 0.0, 1.0, "H_cam: camera optical centre above the body origin")
    forward_m: float = _f(0.17, "m", -0.5, 1.0, "L: camera optical centre ahead of the body origin")
    tilt_deg: float = _f(45.0, "deg", 0.0, 90.0, "theta_cam: downward tilt from horizontal")
    left_imager_m: float = _f(
        0.05, "m", -0.1, 0.1, "L_I: depth origin (the left imager) left of the body centre plane"
    )
    width_px: int = _f(424, "px", 16, 1920, "image width")
    height_px: int = _f(240, "px", 16, 1080, "image height")
    fx_px: float = _f(213.5, "px", 10.0, 5000.0, "focal length x")
    fy_px: float = _f(213.5, "px", 10.0, 5000.0, "focal length y")
    cx_px: float = _f(211.0, "px", 0.0, 1920.0, "principal point x")
    cy_px: float = _f(117.0, "px", 0.0, 1080.0, "principal point y")
    min_range_m: float = _f(0.17, "m", 0.01, 5.0, "nearest valid depth (closer reads 0)")
    max_range_m: float = _f(3.0, "m", 0.1, 20.0, "farthest valid depth (farther reads 0)")
    rate_hz: float = _f(10.0, "Hz", 0.5, 90.0, "depth frames per second")
    baseline_m: float = _f(0.05, "m", 0.01, 0.3, "stereo baseline B for the noise model")
    noise_subpixel: float = _f(0.0, "px", 0.0, 1.0, "disparity RMS; 0.08 like a D435, 0 = off")
    median_filter_px: int = _f(
        0, "px", 0, 7, "height service's median kernel on every depth image (odd, 0 = off)"
    )
    # The paper's 6 see where the rear legs land walking ahead; a turn in place lands them on
    # ground seen on the way in, up to 14 touchdowns back at a 90 deg corner (D30).
    snapshots: int = _f(14, "1", 1, 24, "height service: depth snapshots kept (the paper's 6)")
    fill_holes: bool = field(
        default=False,
        metadata={
            "unit": "-",
            "doc": "height service: each 0 pixel takes its farthest neighbour, every depth image",
        },
    )


@dataclass(frozen=True)
class Timing:
    """Rates and maximum input ages (design point 7)."""

    control_rate_hz: float = _f(50.0, "Hz", 10.0, 500.0, "control tick rate (the clock)")
    physics_substeps: int = _f(5, "1", 1, 50, "physics steps per control tick")
    lps_rate_hz: float = _f(10.0, "Hz", 1.0, 50.0, "LPS fix rate (Marvelmind-like)")
    # Lockstep waits last as long as the publisher is alive (liveliness), so load never changes
    # a result; these bound only a frozen-but-alive peer (a SIGSTOPped one goes in ~2 s).
    lockstep_timeout_s: float = _f(
        30.0, "s", 0.01, 600.0, "sim's longest wait for the command of an alive legs service"
    )
    sync_timeout_s: float = _f(
        30.0, "s", 0.01, 600.0, "a controller's longest wait for an alive publisher's input"
    )
    max_age_imu_s: float = _f(0.1, "s", 0.005, 5.0, "IMU older than this is stale")
    # Marvelmind sends 8-16 Hz (the sim 10 Hz): 0.25 s tolerates one lost fix at 10 Hz and
    # above; more is a dropout, and the robot halts (gait.halt_*) within 0.5 s of its last fix.
    max_age_lps_s: float = _f(
        0.25, "s", 0.05, 10.0, "LPS fix older than this is stale (2 periods at 8 Hz: stop)"
    )
    max_age_command_s: float = _f(0.2, "s", 0.01, 5.0, "motion/tilt command max age")
    max_age_feet_s: float = _f(0.1, "s", 0.01, 5.0, "foot targets max age (legs hold after)")
    max_age_joints_s: float = _f(0.1, "s", 0.01, 5.0, "joint command max age (sim/hw hold after)")
    max_age_depth_s: float = _f(0.5, "s", 0.05, 10.0, "depth image max age for a snapshot")
    # Every tick's control/mode cost each reader (5 of them) a delivery for no news; below half
    # of the shortest max age it is read at, a repeat is never stale.
    mode_period_s: float = _f(
        0.05, "s", 0.0, 1.0, "legs repeat an unchanged control/mode this often (0: every tick)"
    )


@dataclass(frozen=True)
class TiltGains:
    """Body tilt controller (paper section 3.4)."""

    # The planner already levels the body on known terrain; tilt rejects what it misses (a foot
    # landing off its planned height, servo sag). Measured in pybullet (ramp, side-slope) against
    # 0.3 / 2.0: body roll/pitch rms 0.49/0.48 -> 0.21/0.32 deg on the ramp, 0.58/0.56 ->
    # 0.40/0.49 deg on the side slope; above kp ~0.8 the P term's jumps scuff lifting feet.
    kp: float = _f(0.5, "rad/rad", 0.0, 10.0, "proportional gain on the attitude error")
    ki: float = _f(5.0, "1/s", 0.0, 100.0, "integral gain (rad of command per rad s of error)")
    max_deg: float = _f(15.0, "deg", 0.0, 45.0, "roll/pitch command saturation")
    deadband_deg: float = _f(0.2, "deg", 0.0, 5.0, "errors below this are ignored")
    stale_hold_s: float = _f(0.5, "s", 0.0, 10.0, "hold the last command this long on stale IMU")
    ease_rate_dps: float = _f(5.0, "deg/s", 0.1, 100.0, "then ease to zero at this rate")


@dataclass(frozen=True)
class GuidanceGains:
    """Waypoint guidance (paper section 3.3)."""

    cruise_speed_mps: float = _f(0.1, "m/s", 0.01, 2.0, "speed along the track")
    k_cross_track: float = _f(3.0, "rad/m", 0.0, 100.0, "heading correction per m cross-track")
    max_intercept_deg: float = _f(45.0, "deg", 0.0, 90.0, "saturation of that correction")
    k_heading: float = _f(1.0, "1/s", 0.0, 20.0, "yaw rate per rad of heading error")
    slow_radius_m: float = _f(0.2, "m", 0.0, 5.0, "slow down within this of the last waypoint")
    min_speed_mps: float = _f(0.03, "m/s", 0.0, 1.0, "slowest approach speed")
    lps_filter_tau_s: float = _f(0.3, "s", 0.0, 5.0, "low-pass time constant of LPS position")
    walk_mode: str = _choice(
        "turn",
        ("crab", "turn"),
        "turn (the paper's): face the track; crab: hold yaw, walk at a crab angle",
    )
    turn_in_place_deg: float = _f(
        10.0, "deg", 0.0, 180.0, "heading error beyond which the robot stops and turns in place"
    )
    heading_tolerance_deg: float = _f(
        5.0, "deg", 0.5, 45.0, "turning in place ends within this of the heading wanted"
    )


@dataclass(frozen=True)
class SimSettings:
    """Simulator physics and sensor noise."""

    gravity_mps2: float = _f(9.81, "m/s^2", 0.0, 20.0, "gravity")
    foot_friction: float = _f(1.0, "1", 0.0, 5.0, "lateral friction of the feet")
    ground_friction: float = _f(1.0, "1", 0.0, 5.0, "lateral friction of the terrain")
    servo_time_constant_s: float = _f(
        0.04,
        "s",
        0.001,
        1.0,
        "time constant of the simulated servo's position loop (shorter: stiffer, legs fight)",
    )
    imu_noise_deg: float = _f(0.05, "deg", 0.0, 10.0, "IMU roll/pitch/yaw noise (1 sigma)")
    gyro_noise_dps: float = _f(0.1, "deg/s", 0.0, 50.0, "gyro noise (1 sigma)")
    lps_noise_m: float = _f(0.005, "m", 0.0, 0.5, "LPS position noise (1 sigma)")
    seed: int = _f(1, "1", 0, 2**31 - 1, "noise seed")


@dataclass(frozen=True)
class Hardware:
    """The real robot's devices, read by services/hw_gateway only (the sim ignores them)."""

    teensy_port: str = _port(
        "/dev/hexapod-teensy",
        "Teensy serial port (udev name of docker/udev/99-hexapod.rules; '': no servos)",
    )
    hedgehog_port: str = _port(
        "/dev/hexapod-hedgehog",
        "Marvelmind hedgehog serial port (udev name; '': no LPS or IMU)",
    )
    servo_baud: int = _f(115200, "baud", 9600, 4000000, "Teensy link (its USB serial ignores it)")
    lps_baud: int = _f(500000, "baud", 9600, 4000000, "Marvelmind UART (USB CDC ignores it)")
    servo_direction: list[float] = _v(
        [1.0] * 18,
        "1",
        -1.0,
        1.0,
        18,
        "+1 or -1 per joint (legs 1..6 x coxa, femur, tibia): sign of pulse change per rad",
    )
    servo_trim_us: list[float] = _v(
        [0.0] * 18, "us", -500.0, 500.0, 18, "per-joint pulse trim added at the centre (fine)"
    )
    # The servos turn +-90 deg about their centre; the tibia stands at about -110 deg and
    # swings over [-150, -55]: its centre is set at -75 deg, the middle of its joint limits.
    joint_offset_deg: list[float] = _v(
        [0.0, 0.0, -75.0] * 6,
        "deg",
        -180.0,
        180.0,
        18,
        "joint angle at the servo's centre pulse, per joint (`hexapod calibrate` sets it)",
    )
    servo_pulse_min_us: list[float] = _v(
        [500.0] * 18, "us", 100.0, 3000.0, 18, "per-joint shortest pulse (within servo's range)"
    )
    servo_pulse_max_us: list[float] = _v(
        [2500.0] * 18, "us", 100.0, 3000.0, 18, "per-joint longest pulse (within servo's range)"
    )
    imu_accel_mps2_per_count: float = _f(
        0.00980665, "m/s^2", 1e-6, 1.0, "Marvelmind raw accel per count (1 mg assumed; calibrate)"
    )
    imu_gyro_dps_per_count: float = _f(
        0.0175, "deg/s", 1e-6, 10.0, "Marvelmind raw gyro per count (assumed; calibrate)"
    )
    # The gateway's RealSense filters (realsense.py), in order: decimation, the threshold to
    # camera.min_range_m..max_range_m (always), spatial, temporal (librealsense's defaults).
    depth_decimation: int = _f(1, "1", 1, 8, "RealSense decimation filter factor (1 = off)")
    depth_spatial_filter: bool = field(
        default=False,
        metadata={"unit": "-", "doc": "RealSense spatial filter: magnitude 2, alpha 0.5, delta 20"},
    )
    depth_temporal_filter: bool = field(
        default=False,
        metadata={
            "unit": "-",
            "doc": "RealSense temporal filter: alpha 0.4, delta 20, persistence 3",
        },
    )


@dataclass(frozen=True)
class LifecycleSettings:
    """The operator's life cycle (shared/lifecycle.py): power-up, arming, standing, sitting."""

    power_up: str = _choice(
        "ready",
        ("ready", "disarmed"),
        "the sim's start: standing and armed, or seated and disarmed (on hardware "
        "the robot always powers up disarmed)",
    )
    arm_speed_dps: float = _f(30.0, "deg/s", 1.0, 180.0, "joint speed while arming (to seated)")
    seat_height_m: float = _f(
        0.05, "m", 0.01, 0.4, "body origin above the feet when seated (the stance, body lowered)"
    )
    stand_up_s: float = _f(3.0, "s", 0.5, 30.0, "seated to standing, and standing to seated")
    max_age_operator_s: float = _f(
        2.0, "s", 0.1, 60.0, "an arm or walk stamped longer ago (bus time) is refused"
    )


@dataclass(frozen=True)
class RobotConfig:
    """The whole robot config file."""

    name: str = field(
        default="hx1",
        metadata={
            "unit": "-",
            "pattern": ROBOT_ID_PATTERN,
            "expect": "1-32 characters of A-Z a-z 0-9 _ -",
            "doc": "robot id in the key space (1-32 of A-Z a-z 0-9 _ -)",
        },
    )
    leg: LegGeometry = field(default_factory=LegGeometry)
    body: BodyGeometry = field(default_factory=BodyGeometry)
    joints: JointLimits = field(default_factory=JointLimits)
    servo: Servo = field(default_factory=Servo)
    gait: Gait = field(default_factory=Gait)
    camera: Camera = field(default_factory=Camera)
    timing: Timing = field(default_factory=Timing)
    tilt: TiltGains = field(default_factory=TiltGains)
    guidance: GuidanceGains = field(default_factory=GuidanceGains)
    sim: SimSettings = field(default_factory=SimSettings)
    hardware: Hardware = field(default_factory=Hardware)
    lifecycle: LifecycleSettings = field(default_factory=LifecycleSettings)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.timing.control_rate_hz


def _is_section(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _check_value(path: str, value: Any, tp: Any, meta: typing.Mapping[str, Any]) -> Any:
    """Check one leaf value against its declared type and range; return it normalised."""
    unit = meta.get("unit", "")
    lo, hi = meta.get("min"), meta.get("max")
    rng = f"[{lo}, {hi}] {unit}".strip()
    origin = typing.get_origin(tp)
    if origin in (list, types.GenericAlias) or tp is list or origin is list:
        n = meta["len"]
        if not isinstance(value, list) or len(value) != n:
            raise ConfigError(
                f"{path}: expected a list of {n} numbers in {rng}, got {short_repr(value)}"
            )
        return [_check_value(f"{path}[{i}]", v, float, meta) for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {short_repr(value)}")
        return value
    if tp is str:
        choices, pattern = meta.get("choices"), meta.get("pattern")
        if (
            not isinstance(value, str)
            or (choices and value not in choices)
            or (pattern and not re.fullmatch(pattern, value))
        ):
            want = f"one of {list(choices)}" if choices else "a string"
            want += f" matching {pattern}" if pattern else ""
            want = meta.get("expect", want)  # a pattern's reading, where the field gives one
            raise ConfigError(f"{path}: expected {want}, got {short_repr(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer in {rng}, got {short_repr(value)}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{path}: expected a number in {rng}, got {short_repr(value)}")
    if (
        not math.isfinite(value)
        or (lo is not None and value < lo)
        or (hi is not None and value > hi)
    ):
        raise ConfigError(f"{path}: {short_repr(value)} is out of range, expected {rng}")
    return tp(value)


def _build(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'top level'}: expected a mapping, got {short_repr(data)}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(key_name(k) for k in data if k not in known)
    if unknown:
        where = f"{path}." if path else ""
        raise ConfigError(f"unknown key {where}{unknown[0]} (known: {', '.join(sorted(known))})")
    kwargs = {}
    for name, f in known.items():
        key = f"{path}.{name}" if path else name
        tp = hints[name]
        if name not in data:
            raise ConfigError(f"missing key {key} ({f.metadata.get('doc', 'section')})")
        if _is_section(tp):
            kwargs[name] = _build(tp, data[name], key)
        else:
            kwargs[name] = _check_value(key, data[name], tp, f.metadata)
    return cls(**kwargs)


def _check_relations(cfg: RobotConfig) -> None:
    """Checks across keys that a per-key range cannot express."""
    j, s, leg = cfg.joints, cfg.servo, cfg.leg
    if s.pulse_min_us >= s.pulse_max_us:
        raise ConfigError("servo.pulse_min_us must be below servo.pulse_max_us")
    hw = cfg.hardware
    if any(d not in (-1.0, 1.0) for d in hw.servo_direction):
        raise ConfigError("hardware.servo_direction: expected +1 or -1 for each joint")
    for i, (lo, hi) in enumerate(zip(hw.servo_pulse_min_us, hw.servo_pulse_max_us, strict=True)):
        if not s.pulse_min_us <= lo < hi <= s.pulse_max_us:
            raise ConfigError(
                f"hardware.servo_pulse_min_us[{i}], servo_pulse_max_us[{i}]: {lo}-{hi} us must be"
                f" an increasing range within servo.pulse_min_us-pulse_max_us"
                f" {s.pulse_min_us}-{s.pulse_max_us} us"
            )
    if cfg.gait.min_step_frequency_hz > cfg.gait.max_step_frequency_hz:
        raise ConfigError("gait.min_step_frequency_hz must not exceed gait.max_step_frequency_hz")
    t = cfg.timing
    if 2.0 * t.mode_period_s > min(t.max_age_command_s, t.max_age_joints_s):
        raise ConfigError(
            f"timing.mode_period_s: {t.mode_period_s} s must be at most half of"
            f" timing.max_age_command_s and max_age_joints_s (the ages control/mode is read at)"
        )
    if cfg.camera.median_filter_px not in (0, 3, 5, 7):
        raise ConfigError("camera.median_filter_px: expected one of 0, 3, 5, 7")
    reach = leg.femur_m + leg.tibia_m
    if cfg.gait.body_height_m >= reach:
        raise ConfigError(
            f"gait.body_height_m: {cfg.gait.body_height_m} m must be below femur_m + tibia_m"
            f" = {reach:.3f} m"
        )
    for name in ("coxa", "femur", "tibia"):
        if getattr(j, f"{name}_min_deg") >= getattr(j, f"{name}_max_deg"):
            raise ConfigError(f"joints.{name}_min_deg must be below joints.{name}_max_deg")


def as_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain data (what the YAML file holds)."""
    return dataclasses.asdict(cfg)


def from_dict(data: dict[str, Any]) -> RobotConfig:
    """Build and check a config from plain data."""
    cfg = _build(RobotConfig, data, "")
    _check_relations(cfg)
    return cfg


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Return a copy of `data` with dotted-key overrides (`{"gait.step_size_m": 0.08}`) set."""
    if not isinstance(data, dict):
        raise ConfigError(f"top level: expected a mapping, got {short_repr(data)}")
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        if not isinstance(dotted, str):
            raise ConfigError(f"override {short_repr(dotted)}: expected a dotted key")
        name = key_name(dotted, 60)
        node = out
        parts = dotted.split(".")
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"override {name}: no section {key_name(part)}")
            node = node[part]
        if parts[-1] not in node:
            raise ConfigError(f"override {name}: unknown key")
        node[parts[-1]] = value
    return out


def config_from_text(text: str, where: str) -> RobotConfig:
    """Check a config held as YAML text (e.g. a log's metadata), as untrusted input."""
    try:
        return from_dict(load_yaml(text, where))
    except YamlError as exc:
        raise ConfigError(str(exc)) from None
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _config_path(path: str | Path | None) -> Path:
    return Path(path or DEFAULT_CONFIG_PATH)


def load_config(
    path: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> RobotConfig:
    """Load and check the robot config (default `config/robot.yaml`; the entry points pass
    `$HEXAPOD_CONFIG` as the `--config` default);
    a ConfigError (one line naming the file) for any problem of the file or the overrides."""
    path = _config_path(path)
    try:
        data = load_yaml_file(path)
    except YamlError as exc:
        raise ConfigError(f"config {exc}") from None
    try:
        if overrides:
            data = apply_overrides(data, overrides)
        return from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"config {path}: {exc}") from None


def is_run_config(path: str | Path | None) -> bool:
    """Whether the config file at `path` (`load_config`'s default if None) is a run config,
    written by `write_run_config` (False for a file that cannot be read: loading it says why)."""
    try:
        with _config_path(path).open(encoding="utf-8", errors="replace") as f:
            return f.readline().rstrip("\n") == RUN_CONFIG_HEADER
    except OSError:
        return False


def resolve_run_config(
    path: str | Path | None, scenario: Scenario | None, overrides: dict[str, Any] | None = None
) -> RobotConfig:
    """The one config of a run: the robot config file (`load_config`'s default if None), the
    scenario's `config:` overrides, then `overrides` (`--set`), the later winning. A run config
    file already holds its scenario's overrides: they are not applied again, so resolving a
    written run config with its own scenario gives it back."""
    from_scenario = {} if scenario is None or is_run_config(path) else scenario.config
    return load_config(path, {**from_scenario, **(overrides or {})})


def write_run_config(cfg: RobotConfig, path: str | Path) -> Path:
    """Write `cfg` as a run config file that `load_config` reads back to an equal config;
    atomically (a process starting meanwhile reads the old file or the new one, whole)."""
    path = Path(path)
    text = RUN_CONFIG_HEADER + "\n" + yaml.safe_dump(as_dict(cfg), sort_keys=False)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def describe(cls: type = RobotConfig, prefix: str = "") -> list[tuple[str, str, str, str, str]]:
    """Rows (key, type, default, range, meaning) for the config documentation."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = hints[f.name]
        if _is_section(tp):
            rows += describe(tp, key + ".")
            continue
        m = f.metadata
        default = f.default_factory() if f.default is dataclasses.MISSING else f.default
        if "choices" in m:
            rng = " | ".join(m["choices"])
        elif m.get("min") is not None:
            rng = f"[{m['min']}, {m['max']}] {m['unit']}"
        else:
            rng = m.get("unit", "")
        name = getattr(tp, "__name__", str(tp))
        rows.append((key, name, repr(default), rng, m.get("doc", "")))
    return rows


def default_yaml() -> str:
    """The default config as commented YAML: each key with its unit, range and meaning."""
    lines = [
        "# Robot config: the single source of truth (shared/config.py defines the schema).",
        "# Every key states its unit; `hexapod config --check FILE` validates a file.",
        "# The paper's hexagonal robot (ref. [8]): leg 1 ahead, legs clockwise at 60 deg; where",
        "# each value comes from (paper, ref. [8], tuned): docs/decisions.md D26. The rectangular",
        "# robot: config/phantomx.yaml.",
        "",
    ]

    def walk(cls: type, obj: Any, indent: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            v = getattr(obj, f.name)
            if _is_section(hints[f.name]):
                lines.append(f"{indent}{f.name}:  # {(hints[f.name].__doc__ or '').strip()}")
                walk(hints[f.name], v, indent + "  ")
                continue
            m = f.metadata
            rng = f" [{m['min']}, {m['max']}]" if m.get("min") is not None else ""
            rendered = yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("...")
            lines.append(
                f"{indent}{f.name}: {rendered.strip()}  # {m.get('unit', '')}{rng}: "
                f"{m.get('doc', '')}"
            )

    walk(RobotConfig, RobotConfig(), "")
    return "\n".join(lines) + "\n"
