"""The `wheels` dynamics against a converged reference (`navjax.robot.reference`).

The reference is native MuJoCo on the same MJCF at 1 ms, implicitfast, Newton to 1e-10; the
production model (Euler at 0.025 s, 8 substeps) runs in native MuJoCo here, which MJX equals to
0.1 mm over 1 s (tests/test_physics.py; `benchmarks/mjx_levers.py` scores the MJX runs themselves).
Both run the same 8 sequences of 10 s of random commands with full-speed straights, turns, spins
in place and stops, and 6 constant commands for settled speeds.

The budget is 2 cm and 2 degrees after 10 s and speeds within 3 %. The production model meets it
(1.8 cm and 1.6 degrees on the worst sequence); the 0.04 s step that was the default until
2026-12-24 misses it on its worst sequence (4.2 cm, 3.6 degrees), which shows the budget test
telling the two apart.
"""

import dataclasses

import numpy as np
import pytest

from navjax.env import make_env
from navjax.robot.model import max_wheel_speed
from navjax.robot import reference
from navjax.world.builder import build_model


@pytest.fixture(scope="module")
def config():
    return make_env("empty", dynamics="wheels").config


@pytest.fixture(scope="module")
def sequences(config):
    return reference.command_sequences(config), reference.constant_sequences(config)


def _run(model, config, sequences, **kw):
    random, constant = sequences
    return reference.rollout(model, config, random, **kw), reference.settled(reference.rollout(model, config, constant, **kw), config)


@pytest.fixture(scope="module")
def ref(config, sequences):
    return _run(reference.reference_model(config), config, sequences)


@pytest.fixture(scope="module")
def production(config, sequences, ref):
    run, settled = _run(build_model(config, lidar=False, scene=False), config, sequences)
    return reference.budget(run, ref[0], settled, ref[1])


def test_command_sequences_cover_turns_spins_and_stops(config, sequences):
    random, _ = sequences
    assert random.shape == (reference.SEQUENCES, int(round(reference.SECONDS / config.control_dt)), 2)
    assert random.shape[0] >= 8
    for sequence in random:
        for v, omega in reference._named_commands(config).values():
            assert np.any(np.all(np.isclose(sequence, reference.wheel_speeds(v, omega, config)), axis=1)), (v, omega)
    assert np.max(np.abs(random)) == pytest.approx(max_wheel_speed(config))


def test_reference_is_converged(config, sequences, ref):
    """Doubling the reference's step (2 ms) moves the poses after 10 s by under a millimetre and a
    tenth of a degree (0.6 mm, 0.06 degrees measured; halving it to 0.5 ms: 0.3 mm, 0.03 degrees,
    benchmarks/mjx_levers.py), so the 1 ms reference is within about 0.3 mm of the step-size limit."""
    coarse = reference.rollout(reference.reference_model(config, timestep=2e-3), config, sequences[0])
    scores = reference.budget(coarse, ref[0])
    assert scores["position_max_over_time_m"]["max"] < 1e-3, scores["position_max_over_time_m"]
    assert scores["heading_deg"]["max"] < 0.1, scores["heading_deg"]
    assert scores["path_length"]["max"] < 1e-3 and scores["turned"]["max"] < 1e-3
    # The contact at 1 ms keeps MuJoCo's default time constant (0.02 s): the tyres sink 0.04 mm.
    assert scores["reference_sink_m"]["max"] < 1e-4


def test_production_speed_within_budget(production):
    """Settled speed and yaw rate (0.9 % measured) and distance driven and angle turned under random
    commands (0.8 %) are within 3 % of the reference's."""
    for name in ("speed", "yaw_rate", "path_length", "turned"):
        assert production[name]["max"] <= reference.BUDGET["speed"], (name, production[name])


def test_production_pose_error_after_10s(production):
    """Within the budget on every sequence: 0.4 cm and 0.7 degrees in the median, 1.8 cm and 1.6
    degrees on the worst (measured in MJX, benchmarks/mjx_levers.py)."""
    assert production["position_m"]["median"] <= reference.BUDGET["position_m"] / 2
    assert production["heading_deg"]["median"] <= reference.BUDGET["heading_deg"] / 2
    assert production["position_m"]["max"] <= reference.BUDGET["position_m"], production["position_m"]
    assert production["heading_deg"]["max"] <= reference.BUDGET["heading_deg"], production["heading_deg"]


def test_production_sink(production):
    """At 0.025 s MuJoCo's safeguard raises the tyre contact's time constant from 0.02 s to 0.05 s:
    the tyres sink 0.24 mm (the reference's: 0.04 mm; 0.6 mm at 0.04 s)."""
    assert production["sink_m"]["max"] <= 5e-4, production["sink_m"]


def test_production_meets_the_whole_budget(production):
    assert all(reference.meets(production).values()), reference.meets(production)


def test_the_previous_coarser_step_misses_the_budget(config, sequences, ref):
    """Euler at 0.04 s (5 substeps, the default until 2026-12-24) misses the position and heading
    budgets on its worst sequence (4.2 cm, 3.6 degrees measured) while meeting the speed budget."""
    coarse = dataclasses.replace(config, physics_dt=0.04).validate()
    run, settled = _run(build_model(coarse, lidar=False, scene=False), coarse, sequences)
    met = reference.meets(reference.budget(run, ref[0], settled, ref[1]))
    assert not met["position_m"] and not met["heading_deg"], met
