"""The robot model: URDF text generated from the robot config, joint frames exactly per
`shared.geometry`, so pybullet's foot links sit where `shared.geometry.body_fk` puts them.

Per leg i (1..6): joint `leg<i>_coxa_joint` at the hip, yawed by `body.hip_yaw_deg`, about +z;
`leg<i>_femur_joint` at (L1, 0, L1z) in the coxa frame and `leg<i>_tibia_joint` at (L2, 0, 0) in
the femur frame, both about -y so that a positive angle lifts the link; a fixed
`leg<i>_foot_joint` at (L3, 0, 0) in the tibia frame. The foot link's frame is the foot tip (the
point the FK computes). Its collision sphere (radius `leg.foot_radius_m`) sits just inside the
tip, centred r back along the tibia, so the tip is the sphere's outermost point along the tibia
and, with a near-vertical tibia in stance, the point that touches the ground: the body then
stands at `gait.body_height_m` above the terrain, not r higher. The foot link's centre of mass
is the sphere's centre, so pybullet's link state gives both: the tip (link frame) and the
sphere centre (centre of mass).
"""

from __future__ import annotations

import math

from shared.config import RobotConfig
from shared.geometry import N_LEGS, hip_positions, hip_yaws

LEG_LINKS = ("coxa", "femur", "tibia")
# The foot takes this share of the leg mass, the three links the rest in proportion to length.
FOOT_MASS_SHARE = 0.1


def link_name(leg: int, part: str) -> str:
    """Name of a link of leg 1..6: part is coxa, femur, tibia or foot."""
    return f"leg{leg}_{part}"


def joint_name(leg: int, part: str) -> str:
    return f"{link_name(leg, part)}_joint"


def joint_names() -> list[str]:
    """The 18 actuated joints in bus order: legs 1..6 x (coxa, femur, tibia)."""
    return [joint_name(leg, part) for leg in range(1, N_LEGS + 1) for part in LEG_LINKS]


def _v(*xs: float) -> str:
    return " ".join(repr(float(x)) for x in xs)


def _box_inertial(mass: float, center: tuple[float, float, float], size: tuple[float, ...]) -> str:
    a, b, c = size
    return (
        f'<inertial><origin xyz="{_v(*center)}"/><mass value="{mass!r}"/>'
        f'<inertia ixx="{mass * (b * b + c * c) / 12!r}" iyy="{mass * (a * a + c * c) / 12!r}"'
        f' izz="{mass * (a * a + b * b) / 12!r}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def _box_link(name: str, mass: float, center: tuple[float, float, float], size: tuple) -> str:
    shape = f'<origin xyz="{_v(*center)}"/><geometry><box size="{_v(*size)}"/></geometry>'
    return (
        f'<link name="{name}">{_box_inertial(mass, center, size)}'
        f'<visual>{shape}<material name="grey"/></visual>'
        f"<collision>{shape}</collision></link>"
    )


def _foot_link(name: str, mass: float, radius: float) -> str:
    centre = f'<origin xyz="{_v(-radius, 0, 0)}"/>'
    shape = f'{centre}<geometry><sphere radius="{radius!r}"/></geometry>'
    inertia = 0.4 * mass * radius * radius
    return (
        f'<link name="{name}"><inertial>{centre}<mass value="{mass!r}"/>'
        f'<inertia ixx="{inertia!r}" iyy="{inertia!r}" izz="{inertia!r}" ixy="0" ixz="0"'
        f' iyz="0"/></inertial><visual>{shape}<material name="grey"/></visual>'
        f"<collision>{shape}</collision></link>"
    )


def _joint(
    name: str, kind: str, parent: str, child: str, xyz: tuple, yaw: float = 0.0, extra: str = ""
) -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_v(*xyz)}" rpy="{_v(0, 0, yaw)}"/>{extra}</joint>'
    )


def _leg(cfg: RobotConfig, leg: int, hip: tuple[float, float], yaw: float) -> list[str]:
    g, j, s = cfg.leg, cfg.joints, cfg.servo
    r = g.foot_radius_m
    width = 2 * r  # coxa and femur: as thick as the foot; the tibia half that, inside the foot
    lengths = (g.coxa_m, g.femur_m, g.tibia_m)
    link_mass = [(1 - FOOT_MASS_SHARE) * cfg.body.leg_mass_kg * n / sum(lengths) for n in lengths]
    tibia_len = g.tibia_m - r  # ends at the foot sphere's centre
    shapes = (
        ((g.coxa_m / 2, 0.0, g.coxa_drop_m / 2), (g.coxa_m, width, width + abs(g.coxa_drop_m))),
        ((g.femur_m / 2, 0.0, 0.0), (g.femur_m, width, width)),
        ((tibia_len / 2, 0.0, 0.0), (tibia_len, r, r)),
    )
    limits = {
        "coxa": (j.coxa_min_deg, j.coxa_max_deg),
        "femur": (j.femur_min_deg, j.femur_max_deg),
        "tibia": (j.tibia_min_deg, j.tibia_max_deg),
    }
    origins = {
        "coxa": ("base", (hip[0], hip[1], 0.0), yaw),
        "femur": (link_name(leg, "coxa"), (g.coxa_m, 0.0, g.coxa_drop_m), 0.0),
        "tibia": (link_name(leg, "femur"), (g.femur_m, 0.0, 0.0), 0.0),
    }
    # Coxa yaws about +z; femur and tibia turn about -y, so that a positive angle lifts.
    axes = {"coxa": "0 0 1", "femur": "0 -1 0", "tibia": "0 -1 0"}
    out = []
    for part, mass, (center, size) in zip(LEG_LINKS, link_mass, shapes, strict=True):
        parent, xyz, mount_yaw = origins[part]
        lo, hi = (math.radians(a) for a in limits[part])
        limit = (
            f'<axis xyz="{axes[part]}"/><limit lower="{lo!r}" upper="{hi!r}"'
            f' effort="{s.stall_torque_nm!r}" velocity="{math.radians(s.max_speed_dps)!r}"/>'
        )
        child = link_name(leg, part)
        out.append(_box_link(child, mass, center, size))
        out.append(_joint(joint_name(leg, part), "revolute", parent, child, xyz, mount_yaw, limit))
    out.append(_foot_link(link_name(leg, "foot"), FOOT_MASS_SHARE * cfg.body.leg_mass_kg, r))
    tibia, foot = link_name(leg, "tibia"), link_name(leg, "foot")
    out.append(_joint(joint_name(leg, "foot"), "fixed", tibia, foot, (g.tibia_m, 0.0, 0.0)))
    return out


def urdf_text(cfg: RobotConfig) -> str:
    """The URDF of the robot described by `cfg`. The base link's frame and centre of mass are
    the body origin, so pybullet's base pose is the body pose."""
    b = cfg.body
    parts = [
        f'<?xml version="1.0"?><robot name="{cfg.name}">',
        '<material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>',
        _box_link("base", b.mass_kg, (0.0, 0.0, 0.0), (b.length_m, b.width_m, b.thickness_m)),
    ]
    hips = hip_positions(cfg)
    for i, yaw in enumerate(hip_yaws(cfg)):
        parts += _leg(cfg, i + 1, (hips[i, 0], hips[i, 1]), float(yaw))
    parts.append("</robot>")
    return "\n".join(parts) + "\n"
