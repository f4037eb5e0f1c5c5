"""The `wheels` dynamics against a converged reference (`navjax.robot.reference`).

The reference is native MuJoCo on the same MJCF at 1 ms, implicitfast, Newton to 1e-10; the
production model (Euler at 0.04 s, 5 substeps) runs in native MuJoCo here, which MJX equals to
0.1 mm over 1 s (tests/test_physics.py; `benchmarks/mjx_levers.py` scores the MJX runs themselves).
Both run the same 8 sequences of 10 s of random commands with full-speed straights, turns, spins
in place and stops, and 6 constant commands for settled speeds.

The budget is 2 cm and 2 degrees after 10 s and speeds within 3 %. The production model meets
the speed budget and the median position and heading budgets; its worst sequence misses the
position and heading budgets (4.2 cm, 3.6 degrees measured). Those tests assert the measured
bounds, and `test_production_meets_the_whole_budget` is a strict xfail that says so; a 0.02 s
step (10 substeps) meets the whole budget.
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
    """Median over the sequences within the budget (0.9 cm, 1.3 degrees measured); the worst
    sequence misses it: 4.2 cm and 3.6 degrees measured, asserted here with a little margin."""
    assert production["position_m"]["median"] <= reference.BUDGET["position_m"]
    assert production["heading_deg"]["median"] <= reference.BUDGET["heading_deg"]
    assert production["position_m"]["max"] <= 0.045, production["position_m"]
    assert production["heading_deg"]["max"] <= 4.0, production["heading_deg"]


def test_production_sink(production):
    """At 0.04 s MuJoCo's safeguard doubles the tyre contact's time constant to 0.08 s: the tyres
    sink 0.6 mm (the reference's: 0.04 mm), 1.8 % of the wheel radius."""
    assert production["sink_m"]["max"] <= 1e-3, production["sink_m"]


@pytest.mark.xfail(strict=True, reason="the production step (Euler, 0.04 s) misses the 2 cm / 2 degree budget "
                                       "on its worst sequence (4.2 cm, 3.6 degrees); see docs/benchmarks.md")
def test_production_meets_the_whole_budget(production):
    assert all(reference.meets(production).values()), reference.meets(production)


def test_smaller_step_meets_the_budget(config, sequences, ref):
    """The lever that meets the whole budget: Euler at 0.02 s (10 substeps): 1.0 cm, 1.1 degrees,
    0.6 % measured."""
    fine = dataclasses.replace(config, physics_dt=0.02).validate()
    run, settled = _run(build_model(fine, lidar=False, scene=False), fine, sequences)
    scores = reference.budget(run, ref[0], settled, ref[1])
    assert all(reference.meets(scores).values()), {k: (v["median"], v["max"]) for k, v in scores.items()}
