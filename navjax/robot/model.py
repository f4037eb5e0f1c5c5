"""The robot's MJCF: the one source of its geometry, for both dynamics.

A differential-drive robot file must name these parts (the packaged TurtleBot3 Burger,
`assets/turtlebot3_burger.xml`, does):

- body `base`, whose frame sits at the midpoint of the wheel axle, x forward, on a free joint;
- hinge joints `wheel_left` and `wheel_right`, each on its own body holding the wheel geom (a
  sphere, cylinder or ellipsoid whose first size is the wheel radius), driven by
  `velocity` actuators of the same names;
- a box geom `chassis`: the footprint (its centre and half-extents in x and y);
- a site `lidar`: the scan origin, its height above the floor is the scan plane's.

Geoms whose names start with `caster` touch the floor too in the `wheels` dynamics.

`robot_spec(robot)` loads the file as an editable `MjSpec`, with the geometry overrides a
`RobotConfig` may carry applied by editing the model itself (so both dynamics see the same
robot), and `geometry(robot)` reads every number the environment needs from it.
`check_fits(config)` refuses, with one line, a config that asks more of the robot than its MJCF
can do (wheel speeds beyond its actuators', a maze whose corridors it does not fit through).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import math
from pathlib import Path

import mujoco
import numpy as np

from navjax.config import ROBOT_OVERRIDES, EnvConfig, RobotConfig

WHEELS = ("wheel_left", "wheel_right")
WHEEL_GEOMS = (mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_ELLIPSOID)


DEFAULT_ROBOT = "turtlebot3_burger.xml"


def default_mjcf() -> Path:
    """The packaged TurtleBot3 Burger MJCF.

    Installed, it is package data of `navjax.assets` (pyproject maps the top-level assets/ folder
    there). Imported straight from a source checkout (the current directory shadows the installed
    package), it is that checkout's assets/ folder."""
    try:
        return Path(str(importlib.resources.files("navjax.assets") / DEFAULT_ROBOT))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "assets" / DEFAULT_ROBOT


def mjcf_path(robot: RobotConfig) -> Path:
    path = Path(robot.mjcf).expanduser() if robot.mjcf else default_mjcf()
    if not path.is_file():
        raise ValueError(f"robot MJCF {str(path)!r} does not exist; pass the path of a differential-drive MJCF")
    return path


class RobotModelError(ValueError):
    """The robot MJCF lacks a part navjax needs or has it in an unusable form (one-line message)."""


def _require(found, what: str, path: Path):
    if found is None:
        raise RobotModelError(f"robot MJCF {path.name}: missing {what}")
    return found


def _wheel_body(spec: mujoco.MjSpec, name: str, path: Path):
    joint = _require(spec.joint(name), f"hinge joint {name!r}", path)
    if joint.type != mujoco.mjtJoint.mjJNT_HINGE:
        raise RobotModelError(f"robot MJCF {path.name}: joint {name!r} is not a hinge")
    return joint.parent


def _wheel_geom(body, path: Path):
    geoms = [g for g in body.geoms if g.type in WHEEL_GEOMS]
    return _require(geoms[0] if geoms else None, f"a sphere/cylinder wheel geom on body {body.name!r}", path)


def _check_parts(spec: mujoco.MjSpec, path: Path) -> None:
    base = _require(spec.body("base"), "body 'base'", path)
    if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in base.joints):
        raise RobotModelError(f"robot MJCF {path.name}: body 'base' has no free joint")
    for name in WHEELS:
        _wheel_geom(_wheel_body(spec, name, path), path)
        act = _require(spec.actuator(name), f"velocity actuator {name!r}", path)
        kv = act.gainprm[0]
        is_velocity = (act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.target == name
                       and act.biastype == mujoco.mjtBias.mjBIAS_AFFINE and kv > 0
                       and act.biasprm[1] == 0 and math.isclose(act.biasprm[2], -kv))
        if not is_velocity:
            raise RobotModelError(f"robot MJCF {path.name}: actuator {name!r} is not a velocity actuator on joint {name!r}")
    chassis = _require(spec.geom("chassis"), "box geom 'chassis' (the footprint)", path)
    if chassis.type != mujoco.mjtGeom.mjGEOM_BOX:
        raise RobotModelError(f"robot MJCF {path.name}: geom 'chassis' must be a box (the footprint)")
    _require(spec.site("lidar"), "site 'lidar' (the scan origin)", path)


def _apply_overrides(spec: mujoco.MjSpec, overrides: tuple[tuple[str, float], ...], path: Path) -> None:
    """Edit the model so that it has the overridden geometry (both dynamics are built from it)."""
    base = spec.body("base")
    wheel_bodies = [_wheel_body(spec, name, path) for name in WHEELS]
    for key, value in overrides:
        if key not in ROBOT_OVERRIDES:
            raise ValueError(f"robot override {key!r} is not supported; allowed: {', '.join(ROBOT_OVERRIDES)}")
        if key == "wheel_radius":
            if not value > 0:
                raise ValueError(f"wheel_radius={value}; must be > 0")
            for body in wheel_bodies:
                _wheel_geom(body, path).size[0] = value
            base.pos[2] = value  # the axle sits one radius above the floor
            for geom in base.geoms:  # casters keep touching the floor
                if geom.name.startswith("caster"):
                    geom.pos[2] = -value + geom.size[0]
        elif key == "wheel_separation":
            if not value > 0:
                raise ValueError(f"wheel_separation={value}; must be > 0")
            for body, side in zip(wheel_bodies, (1.0, -1.0)):
                body.pos[1] = side * value / 2
        elif key == "footprint_offset":
            # Move everything but the wheels along x, so the footprint centre lands at `value`.
            shift = value - spec.geom("chassis").pos[0]
            for item in list(base.geoms) + list(base.sites) + [b for b in base.bodies if b not in wheel_bodies]:
                item.pos[0] += shift


def robot_spec(robot: RobotConfig) -> mujoco.MjSpec:
    """The robot's MJCF as an editable spec, checked for the named parts, with overrides applied."""
    path = mjcf_path(robot)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as error:  # mujoco raises a bare ValueError with a multi-line message
        raise RobotModelError(f"robot MJCF {str(path)!r} does not parse: {str(error).splitlines()[0]}") from None
    _check_parts(spec, path)
    _apply_overrides(spec, robot.overrides, path)
    return spec


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """What the environment needs from the robot MJCF, all in the axle frame (x forward, y left)."""

    wheel_radius: float
    """Wheel radius r (m)."""
    wheel_separation: float
    """Distance L between the wheel centres (m)."""
    footprint_offset: float
    """x of the footprint (chassis box) centre (m)."""
    footprint_half: tuple[float, float]
    """Half-extents of the chassis box in x and y (m)."""
    lidar_offset: tuple[float, float, float]
    """Position of the `lidar` site relative to the axle midpoint (m)."""
    mass: float
    """Total mass of the robot (kg)."""
    wheel_speed_limit: float
    """Largest |wheel speed| the actuators accept (their ctrlrange, rad/s); inf when unlimited."""
    wheel_force_limit: float
    """Largest |actuator force| (forcerange); inf when unlimited."""

    @property
    def radius(self) -> float:
        """Collision disc radius around the footprint centre: the chassis box's half-diagonal (m)."""
        return math.hypot(*self.footprint_half)

    @property
    def lidar_height(self) -> float:
        """Height of the scan plane above the floor (m): the axle is one wheel radius up."""
        return self.wheel_radius + self.lidar_offset[2]


@functools.lru_cache(maxsize=32)
def geometry(robot: RobotConfig) -> RobotGeometry:
    """Read the geometry of `robot`'s MJCF (overrides applied) from the compiled model at rest."""
    path = mjcf_path(robot)
    spec = robot_spec(robot)
    # The wheel geom `_apply_overrides` edits (the first round geom of each wheel's body).
    radii = {float(_wheel_geom(spec.joint(name).parent, path).size[0]) for name in WHEELS}
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = model.body("base").id
    to_base = data.xmat[base].reshape(3, 3).T

    def local(point: np.ndarray) -> np.ndarray:
        return to_base @ (point - data.xpos[base])

    wheels = [local(data.xpos[model.jnt_bodyid[model.joint(name).id]]) for name in WHEELS]
    if len(radii) != 1:
        raise RobotModelError(f"robot MJCF {path.name}: the two wheels have different radii {sorted(radii)}")
    middle = (wheels[0] + wheels[1]) / 2
    if np.max(np.abs(middle)) > 1e-6 or abs(wheels[0][0] - wheels[1][0]) > 1e-6:
        raise RobotModelError(f"robot MJCF {path.name}: the wheel axle's midpoint must be the origin of body 'base' "
                              f"(it is at {np.round(middle, 4).tolist()})")
    chassis = model.geom("chassis").id
    actuators = [model.actuator(name).id for name in WHEELS]
    ctrl = [float(np.max(np.abs(model.actuator_ctrlrange[a]))) if model.actuator_ctrllimited[a] else math.inf
            for a in actuators]
    force = [float(np.max(np.abs(model.actuator_forcerange[a]))) if model.actuator_forcelimited[a] else math.inf
             for a in actuators]
    return RobotGeometry(
        wheel_radius=radii.pop(),
        wheel_separation=float(np.linalg.norm(wheels[0] - wheels[1])),
        footprint_offset=float(local(data.geom_xpos[chassis])[0]),
        footprint_half=tuple(float(s) for s in model.geom_size[chassis][:2]),
        lidar_offset=tuple(float(c) for c in local(data.site_xpos[model.site("lidar").id])),
        mass=float(model.body_subtreemass[base]),
        wheel_speed_limit=min(ctrl),
        wheel_force_limit=min(force),
    )


def max_wheel_speed(config: EnvConfig) -> float:
    """Largest |wheel speed| (rad/s) the command limits of `config` can ask for."""
    g, r = geometry(config.robot), config.robot
    return (max(abs(r.v_min), abs(r.v_max)) + r.omega_max * g.wheel_separation / 2) / g.wheel_radius


def check_fits(config: EnvConfig) -> EnvConfig:
    """`config`, or a one-line ValueError when its robot's MJCF cannot do what it asks."""
    g, r, w = geometry(config.robot), config.robot, config.world
    speed = max_wheel_speed(config)
    if speed > g.wheel_speed_limit:
        raise ValueError(f"v_max={r.v_max}, omega_max={r.omega_max} need wheel speed {speed:.2f} rad/s; "
                         f"the robot's actuators allow {g.wheel_speed_limit:.2f}")
    corridor = w.maze_cell - w.maze_wall_thickness
    if w.maze_cells and 2 * g.radius + 2 * w.start_clearance >= corridor:
        raise ValueError(f"maze corridors of {corridor:.3f} m do not fit the robot (radius {g.radius:.3f} m, "
                         f"start_clearance {w.start_clearance} m)")
    if w.maze_cells and w.maze_door and w.maze_door <= 2 * g.radius:
        raise ValueError(f"maze_door={w.maze_door} m is too narrow for the robot (diameter {2 * g.radius:.3f} m)")
    return config
