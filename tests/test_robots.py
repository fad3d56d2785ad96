"""The robots of scenes/robotics, loaded from their scene files with their [[controller]] tables:
each test checks an outcome that emerges from the atoms."""

from pathlib import Path

import pytest

from previs import scenefile
from previs.control import robots
from previs.control.mlp import MLP, MLPSteering

ROOT = Path(__file__).resolve().parent.parent
ROBOTICS = ROOT / "scenes" / "robotics"


def load(name):
    sim = scenefile.load(ROBOTICS / name).simulation()
    return sim, {h.name: h.fn.target for h in sim.hooks if hasattr(h.fn, "target")}


def test_gripper_lifts_a_thread_that_sags_and_swings_and_puts_it_down_elsewhere():
    sim, ctl = load("gripper.toml")
    g = ctl["gripper"]
    th, fl = sim.atoms("thread"), sim.atoms("finger_l")
    sag, lag = [], []
    while sim.world.round < 3800:
        sim.run(50)
        p = sim.world.positions
        if g.phase == "lift":
            sag.append(p[th[len(th) // 2], 2] - p[th[[0, -1]], 2].mean())
            lag.append(p[th, 0].mean() - p[fl, 0].mean())
    (r_grip, grip), (r_release, release) = g.log
    assert grip.startswith("grip") and r_grip < 400 and release == "release"
    assert max(sag) > 5  # the ends hang well below the gripped middle
    assert max(lag) - min(lag) > 5  # it trails, then swings past the fingers when the carry stops
    p = sim.world.positions[th]
    assert p[:, 0].mean() > 15 and p[:, 2].max() < 6  # carried 20 radii, back on the floor


@pytest.fixture(scope="module")
def arrivals():
    out = {}
    for floor in ("held", "elastic", "friction"):
        sim, ctl = load(f"wheeled-{floor}.toml")
        dip = 0.0
        while sim.world.round < 3000 and ctl["steer"].arrived is None:
            sim.run(200)
            dip = max(dip, -sim.world.positions[sim.atoms("floor"), 2].min())
        out[floor] = (ctl["steer"].arrived, dip)
    return out


def test_wheeled_robot_steers_to_its_goal_on_a_rigid_and_on_a_caving_floor(arrivals):
    (held_at, held_dip), (soft_at, soft_dip) = arrivals["held"], arrivals["elastic"]
    assert held_at is not None and soft_at is not None  # both reach the goal from a wrong heading
    assert held_dip == 0 and soft_dip > 0.5  # the elastic floor caves in under the robot


def test_wheeled_robot_grips_by_friction_at_its_tyres_as_well_as_with_the_tyres_controller(arrivals):
    # wheeled-friction.toml: no Tyres controller, Coulomb friction between wheels and floor
    # instead; it arrives within 10 % of the Tyres version's rounds (2080 against 1960).
    (tyres_at, _), (friction_at, _) = arrivals["held"], arrivals["friction"]
    assert friction_at is not None and friction_at < 1.1 * tyres_at


def test_a_flat_tyre_makes_the_robot_veer():
    yaw, side = {}, {}
    for flat in (None, "wheel_l"):
        sim = robots.wheeled_simulation("held", flat=flat)
        c = robots.attach_drive(sim, robots.WheelMotor(0.15, 0.15))
        y0 = sim.world.positions[sim.atoms("chassis"), 1].mean()
        sim.run(1600)
        yaw[flat] = robots.heading(c.sensors["R"].read(sim.frame()))
        side[flat] = sim.world.positions[sim.atoms("chassis"), 1].mean() - y0
    assert abs(yaw[None]) < 0.05 and abs(side[None]) < 0.5  # good tyres: straight on
    assert abs(yaw["wheel_l"]) > 0.4 and abs(side["wheel_l"]) > 1.5


def test_the_trained_mlp_steers_the_robot_to_the_goal_and_the_untrained_one_does_not(monkeypatch):
    monkeypatch.chdir(ROOT)  # the scene names its weights file relative to the project
    sim, ctl = load("mlp-robot.toml")
    while sim.world.round < 2400 and ctl["mlp"].arrived is None:
        sim.run(200)
    assert ctl["mlp"].arrived is not None

    sim = robots.wheeled_simulation("held", yaw=0.6)
    untrained = MLPSteering(MLP((4, 4, 2), seed=0, scale=0.1), (58.0, 17.0))
    robots.attach_drive(sim, untrained)
    sim.run(2400)
    assert untrained.arrived is None and untrained.closest > 15
