"""The robot MJCF is the one source of the robot's geometry, for both dynamics.

- Another differential-drive MJCF (wheel radius 0.05 m, separation 0.30 m, written here by editing
  the XML text) drives at the differential-drive formula's speeds in `kinematic` and MJX `wheels`.
- A geometry override edits the model: it gives the same geometry as that file.
- A file without a named part, and an unknown override, are refused with one line naming it.
- A wheel built from the project installs the MJCF and loads the robot from the installed copy.
"""

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.config import RobotConfig
from navjax.env import make_env
from navjax.robot.model import RobotModelError, default_mjcf, geometry, max_wheel_speed

RADIUS, SEPARATION = 0.05, 0.30

# The MJX run compiles without most of XLA's optimisations (conftest): it runs 15 steps.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def _edited_robot(tmp_path, edit) -> str:
    tree = ET.parse(default_mjcf())
    edit(tree.getroot())
    path = tmp_path / "robot.xml"
    tree.write(path)
    return str(path)


def _big_wheels(root) -> None:
    """Wheel radius 0.05 m (geom size, axle height, caster reaching the floor), separation 0.30 m."""
    for default in root.iter("default"):
        if default.get("class") == "wheel":
            default.find("geom").set("size", str(RADIUS))
    for body in root.iter("body"):
        if body.get("name") == "base":
            body.set("pos", f"0 0 {RADIUS}")
        if body.get("name") in ("wheel_left", "wheel_right"):
            side = 1 if body.get("name") == "wheel_left" else -1
            body.set("pos", f"0 {side * SEPARATION / 2} 0")
    for geom in root.iter("geom"):
        if geom.get("name") == "caster":
            x, y, _ = geom.get("pos").split()
            geom.set("pos", f"{x} {y} {-RADIUS + float(geom.get('size'))}")


@pytest.fixture(scope="module")
def big_wheels_xml(tmp_path_factory):
    return _edited_robot(tmp_path_factory.mktemp("robot"), _big_wheels)


def test_geometry_is_read_from_the_file(big_wheels_xml):
    g = geometry(RobotConfig(mjcf=big_wheels_xml))
    assert g.wheel_radius == pytest.approx(RADIUS)
    assert g.wheel_separation == pytest.approx(SEPARATION)
    # The chassis box of the Burger file: 178 x 138 mm, centred 32 mm behind the axle.
    assert g.footprint_half == pytest.approx((0.089, 0.069))
    assert g.footprint_offset == pytest.approx(-0.032)
    assert g.lidar_height == pytest.approx(RADIUS + 0.138)  # the base rose with the axle
    default = geometry(RobotConfig())
    assert default.lidar_height == pytest.approx(0.171)  # LDS-01 scan plane of the Burger
    assert default.mass == pytest.approx(1.0, abs=0.05)


def test_override_regenerates_the_same_robot(big_wheels_xml):
    edited = geometry(make_env("empty", wheel_radius=RADIUS, wheel_separation=SEPARATION).config.robot)
    assert edited == geometry(RobotConfig(mjcf=big_wheels_xml))


@pytest.mark.parametrize("dynamics", ["kinematic", "wheels"])
def test_other_robot_drives_at_the_differential_drive_speeds(big_wheels_xml, dynamics):
    env = make_env("empty", robot=big_wheels_xml, dynamics=dynamics)
    assert geometry(env.config.robot).wheel_radius == pytest.approx(RADIUS)
    # Constant wheel speeds (left, right), rad/s: straight and a left curve.
    cases = np.array([[4.0, 4.0], [2.0, 4.0]])
    dyn = env.dynamics

    def run(wheels):
        state = dyn.init(jnp.zeros(3))

        def step(s, _):
            s = dyn.step(s, wheels)
            return s, dyn.velocity(s)

        _, velocity = jax.lax.scan(step, state, None, length=15)
        return velocity[-5:].mean(axis=0)  # after 2 s of spin-up

    measured = np.asarray(jax.jit(jax.vmap(run))(jnp.asarray(cases)))
    left, right = cases[:, 0], cases[:, 1]
    expected = np.stack([RADIUS * (right + left) / 2, RADIUS * (right - left) / SEPARATION], axis=-1)
    tolerance = 1e-5 if dynamics == "kinematic" else 0.05
    np.testing.assert_allclose(measured[:, 0], expected[:, 0], rtol=tolerance)
    np.testing.assert_allclose(measured[1, 1], expected[1, 1], rtol=tolerance)
    assert abs(measured[0, 1]) < 0.01


def _drop(tag, name):
    def edit(root):
        for parent in root.iter():
            for child in list(parent):
                if child.tag == tag and child.get("name") == name:
                    parent.remove(child)
    return edit


@pytest.mark.parametrize("tag, name, message", [
    ("site", "lidar", "missing site 'lidar'"),
    ("velocity", "wheel_right", "missing velocity actuator 'wheel_right'"),
    ("geom", "chassis", "missing box geom 'chassis'"),
])
def test_missing_part_is_named_in_one_line(tmp_path, tag, name, message):
    path = _edited_robot(tmp_path, _drop(tag, name))
    with pytest.raises(RobotModelError, match=message) as error:
        make_env("arena", robot=path)
    assert "\n" not in str(error.value)


def _slow_servos(root) -> None:
    for actuator in root.iter("velocity"):
        actuator.set("ctrlrange", "-5 5")


def test_bad_robot_input_is_refused(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        make_env("arena", robot="/no/such/robot.xml")
    with pytest.raises(ValueError, match="wheel_radius=-0.1; must be > 0"):
        make_env("arena", wheel_radius=-0.1)
    with pytest.raises(ValueError, match="'lidar_height' is not supported; allowed: wheel_radius"):
        geometry(RobotConfig(overrides=(("lidar_height", 0.2),)))
    with pytest.raises(TypeError, match="wheel_radius"):  # geometry is not a config field
        RobotConfig(wheel_radius=0.05)
    # Servos limited to 5 rad/s cannot give v_max = 0.22 m/s on 33 mm wheels (6.7 rad/s).
    slow = _edited_robot(tmp_path, _slow_servos)
    assert geometry(RobotConfig(mjcf=slow)).wheel_speed_limit == pytest.approx(5.0)
    with pytest.raises(ValueError, match="need wheel speed .* the robot's actuators allow 5.00"):
        make_env("arena", robot=slow)
    assert max_wheel_speed(make_env("arena", robot=slow, v_max=0.1, omega_max=0.5).config) < 5.0


def test_installed_wheel_ships_the_robot(tmp_path):
    """`pip wheel .` packs the MJCF; the unpacked wheel, imported outside the source tree, loads it."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), root],
                   check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("navjax-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        assert "navjax/assets/turtlebot3_burger.xml" in archive.namelist()
        archive.extractall(tmp_path / "site")
    probe = ("import navjax, navjax.robot.model as m; "
             "print(navjax.__file__); print(m.default_mjcf()); print(m.geometry(navjax.config.RobotConfig()).wheel_radius)")
    out = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, check=True, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(tmp_path / "site")}).stdout.split()
    site = str(tmp_path / "site")
    assert out[0].startswith(site) and out[1].startswith(site), out
    assert float(out[2]) == pytest.approx(0.033)
    assert "Failed to import warp" not in " ".join(out)
