"""Bounded motors, joints made of atoms, contact-force sensors and units (issue 24, the control part)."""

from __future__ import annotations

import numpy as np
import pytest

from previs import Model, SceneFileError, Simulation, World, scenefile
from previs import scene as S
from previs.control import ContactForce, ContactLog, Hinge, Keyframes, Motor, Slider, Tactile, drive
from previs.control.contacts import contact_impulses
from previs.control.sensors import Frame
from previs.errors import ModelError
from previs.trajectory import Trajectory, record
from previs.units import Units


def _ball(c, rad=3.0, sp=1.6):
    g = np.arange(-3, 4) * sp
    p = np.array([(x, y, z) for x in g for y in g for z in g if x * x + y * y + z * z <= rad * rad + 1e-9])
    return p + c


def _slam(max_force):
    """A free finger driven through a soft ball pressed against a held wall: path ends past the wall."""
    sc = S.Scene(tau=0.05, rounds=1500)
    sc.add(S.block("wall", (1, 5, 5), 1.8, (8.0, 0, 0), bonds="none", held=True))
    sc.add(S.points("ball", _ball((3.0, 0, 0)), bonds=S.within(2.5)))
    sc.add(S.block("finger", (2, 3, 3), 1.8, (-6, 0, 0), bonds="all"))
    sc.collide("finger", "ball")
    sc.collide("ball", "wall")
    sc.collide("finger", "wall")
    sim = sc.simulation()
    c = drive(sim, "finger", Keyframes([0, 100], [[0, 0, 0], [14, 0, 0]], "linear"), max_force=max_force)
    fa, ba = sim.atoms("finger"), sim.atoms("ball")
    closest, ahead = np.inf, True
    for _ in range(150):
        sim.run(10)
        p = sim.world.positions
        closest = min(closest, np.linalg.norm(p[fa][:, None] - p[ba][None], axis=2).min())
        ahead &= bool(p[fa][:, 0].max() < p[ba][:, 0].min())
    return c.target, closest, ahead


@pytest.mark.parametrize("limit", [0.05, 0.2])
def test_a_finger_slammed_shut_at_its_force_limit_stops_at_the_ball(limit):
    d, closest, ahead = _slam(limit)
    assert closest > 1.5  # atoms never closer than 1.5 radii: it pressed, it did not pass
    assert ahead  # the whole finger stayed on its side of the ball all along
    assert 0.99 * limit < d.peak_force <= limit * (1 + 1e-12)  # it pushed at its limit, never past


def test_an_unbounded_finger_slammed_shut_goes_through_the_ball():
    _, closest, ahead = _slam(None)
    assert closest < 1.0 and not ahead  # what the bound prevents: the "fingers inside"


def test_motors_never_exceed_their_limits_measured_by_the_momentum_they_give():
    """A free block in empty space: each round its momentum changes by exactly the motor's net
    force and its angular momentum by the motor's torque; both stay within the limits."""
    sc = S.Scene(tau=0.05)
    sc.add(S.block("body", (3, 2, 2), 1.6, (0, 0, 0), bonds="all"))
    sim = sc.simulation()
    turn = S._rotation((0, 0, 1), 90.0)
    m = Motor(position=[20.0, 0, 0], orientation=turn, max_force=0.03, max_torque=0.05)
    sim.add_controller(m, "body")
    atoms = sim.atoms("body")
    forces, torques = [], []
    for _ in range(400):
        p0, v0 = sim.world.positions[atoms], sim.world.velocities[atoms]
        sim.run(1)
        v1 = sim.world.velocities[atoms]
        forces.append(np.linalg.norm((v1 - v0).sum(axis=0)))
        x = p0.mean(axis=0)
        torques.append(np.linalg.norm(np.cross(p0 - x, v1 - v0).sum(axis=0)))
    forces, torques = np.array(forces), np.array(torques)
    assert forces.max() <= 0.03 * (1 + 1e-9) and torques.max() <= 0.05 * (1 + 1e-6)
    assert forces[:50].min() > 0.03 * 0.999  # far from its target it pushes at the limit
    assert m.peak_force <= 0.03 * (1 + 1e-12) and m.peak_torque <= 0.05 * (1 + 1e-12)
    assert np.linalg.norm(sim.world.positions[atoms].mean(axis=0) - [20, 0, 0]) < 20  # on its way


def test_a_motor_pushing_against_a_base_conserves_momentum():
    sc = S.Scene(tau=0.05)
    sc.add(S.block("arm", (2, 2, 2), 1.6, (0, 0, 0), bonds="all"))
    sc.add(S.block("base", (2, 2, 2), 1.6, (0, 0, -6), bonds="all"))
    sim = sc.simulation()
    sim.add_controller(Motor(velocity=[0, 0, 0.5], max_force=0.02, against="base"), "arm")
    sim.run(300)
    assert np.abs(sim.world.momentum()).max() < 1e-12
    assert sim.world.velocities[sim.atoms("arm")][:, 2].mean() > 0.3


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "much"])
def test_force_limits_must_be_positive_and_finite(bad):
    with pytest.raises(ModelError, match="max_force must be a"):
        Motor(velocity=[1, 0, 0], max_force=bad)
    with pytest.raises(ModelError, match="max_torque must be a"):
        Hinge("a", "b", [0, 1], max_torque=bad)


def test_a_bounded_driver_refuses_held_atoms():
    sc = S.Scene(tau=0.05)
    sc.add(S.block("hand", (2, 2, 2), 1.6, held=True))
    sim = sc.simulation()
    drive(sim, "hand", lambda n: [n * 0.01, 0, 0], max_force=0.1)
    with pytest.raises(Exception, match="max_force bounds the push on free atoms, but atom 0 is held"):
        sim.run(1)


def _two_links(parent_held=False):
    sc = S.Scene(tau=0.05)
    sc.add(S.block("base", (2, 2, 2), 1.6, (0, 0, 0), bonds="all", held=parent_held))
    sc.add(S.block("link", (5, 2, 2), 1.6, (5.6, 0, 0), bonds="all"))
    return sc.simulation()


def test_a_hinge_turns_its_child_about_its_axle_to_the_target_with_a_bounded_torque():
    sim = _two_links()
    h = Hinge("base", "link", [5, 7], angle=lambda n: min(n / 600, 1.0) * 0.8, max_torque=0.5)
    h.attach(sim)
    base, link = sim.atoms("base"), sim.atoms("link")

    def heading(p, atoms):  # the direction of some atoms from the axle, in the x-z plane
        d = p[atoms].mean(axis=0) - p[base[[5, 7]]].mean(axis=0)
        return np.arctan2(-d[2], d[0])

    p = sim.world.positions
    r0 = np.linalg.norm(p[link][:, None] - p[base[[5, 7]]][None], axis=2)
    turn0 = heading(p, link) - heading(p, base[[0, 2, 4, 6]])
    sim.run(1500)
    assert h.position == pytest.approx(0.8, abs=0.01) and abs(h.rate) < 1e-3
    assert h.peak_effort <= 0.5 + 1e-12
    p = sim.world.positions
    # the child keeps its distances to the axle's atoms: it can only turn about the axle
    r1 = np.linalg.norm(p[link][:, None] - p[base[[5, 7]]][None], axis=2)
    assert np.abs(r1 - r0).max() < 0.1
    # the angle is the geometric one: the link's turn about the axle relative to the base's
    assert heading(p, link) - heading(p, base[[0, 2, 4, 6]]) - turn0 == pytest.approx(0.8, abs=0.03)
    # free parent: the torques are equal and opposite, momentum is conserved
    assert np.abs(sim.world.momentum()).max() < 1e-9


def test_a_hinge_stops_at_its_limits():
    sim = _two_links(parent_held=True)
    h = Hinge("base", "link", [5, 7], rate=0.2, max_torque=0.3, angles=[-0.3, 0.4])
    h.attach(sim)
    seen = []
    for _ in range(60):
        sim.run(25)
        seen.append(h.position)
    assert max(seen) < 0.4 + 0.08 and seen[-1] == pytest.approx(0.4, abs=0.08)


def test_a_slider_moves_its_child_along_the_rail_only():
    sc = S.Scene(tau=0.05)
    sc.add(S.block("palm", (2, 6, 1), 1.6, (0, 0, 5), bonds="all"))
    sc.add(S.block("finger", (2, 1, 3), 1.6, (0, 3.2, 2.6), bonds="all"))
    sim = sc.simulation()
    sl = Slider(
        "palm",
        "finger",
        [0, 10],
        position=lambda n: -3.0 if n > 100 else 0.0,
        max_force=0.05,
        travel=[-2.5, 1.0],
    )
    sl.attach(sim)
    f, pa = sim.atoms("finger"), sim.atoms("palm")
    rel0 = sim.world.positions[f] - sim.world.positions[pa].mean(axis=0)
    sim.run(1500)
    assert sl.position == pytest.approx(-2.5, abs=0.1)  # pushed to -3, held at the stop
    assert sl.peak_effort <= 0.05 + 1e-12
    rel = sim.world.positions[f] - sim.world.positions[pa].mean(axis=0)
    moved = (rel - rel0).mean(axis=0)
    assert abs(moved[1]) > 2.0 and np.hypot(moved[0], moved[2]) < 0.25  # along the rail (y) only
    assert np.abs(sim.world.momentum()).max() < 1e-9


def test_joints_refuse_bad_components_and_atoms():
    with pytest.raises(ModelError, match="'link' cannot be joined to itself"):
        Hinge("link", "link", [0, 1])
    sim = _two_links()
    with pytest.raises(ModelError, match="'base' has 8 atoms; there is no atom 9 in it"):
        Hinge("base", "link", [1, 9]).attach(sim)


def test_contact_sensors_read_the_collision_law_and_predict_the_next_round():
    m = Model(
        [[0, 0, 0], [1.8, 0, 0], [0, 1.9, 0]],
        tau=0.1,
        velocities=[[0, 0.3, 0], [0, -0.1, 0], [0, 0, 0]],
        groups=[0, 1, 1],
        collide=[(0, 1)],
    )
    sim = Simulation(World(m), {"finger": np.array([0]), "ball": np.array([1, 2])})
    cf, tac = ContactForce("finger", "ball"), Tactile("ball", "finger")
    cf.bind(sim)
    tac.bind(sim)
    f = cf.read(sim.frame())
    n1, n2 = 4 / 1.8 - 1.8, 4 / 1.9 - 1.9
    assert f[0] == pytest.approx([-n1, -n2, 0])  # pushed away from both
    assert f[2, 0] == pytest.approx(n1 + n2) and f[2, 1] == 2
    assert f[2, 2] == pytest.approx(0.4)  # slip of the first pair: relative tangential speed
    assert np.array_equal(f[1], [0, 0, 0])  # no friction in the paper's model
    t = tac.read(sim.frame())
    assert t[:, 0] == pytest.approx([n1, n2])
    v0 = sim.world.velocities[0].copy()
    sim.world.step(1)
    assert sim.world.velocities[0] - v0 == pytest.approx(f[0] + f[1])  # what the round applied


def test_the_tangential_force_follows_the_friction_law_of_the_model():
    """With a friction table (Model.friction, from the friction work), the sensor gives Coulomb's
    law as docs/grasping.md states it: min(mu N, h w) against the slip, h = 1/(z_i + z_k)."""
    m = Model(
        [[0, 0, 0], [1.8, 0, 0]],
        tau=0.1,
        velocities=[[0, 0.3, 0], [0, -0.1, 0]],
        groups=[0, 1],
        collide=[(0, 1)],
    )

    class WithFriction:  # the model's table as the engine exposes it: friction(a, b)
        def __getattr__(self, k):
            return getattr(m, k)

        def friction(self, a, b):
            return 0.5 if {a, b} == {0, 1} else 0.0

    sim = Simulation(World(m), {"a": np.array([0]), "b": np.array([1])})
    fr = Frame(sim)
    from previs.control.contacts import friction_table

    c = contact_impulses(WithFriction(), friction_table(WithFriction()), fr)
    n = 4 / 1.8 - 1.8
    assert c["tangential"][0] == pytest.approx([0, -min(0.5 * n, 0.4 / 2), 0])
    c = contact_impulses(m, friction_table(m), fr)
    assert not c["tangential"].any()


def test_contact_forces_are_logged_in_the_trajectory_and_plotted(tmp_path):
    sc = S.Scene(tau=0.05)
    sc.add(S.block("floor", (4, 4, 1), 1.6, (0, 0, 0), bonds="none", held=True))
    sc.add(S.block("box", (2, 2, 2), 1.6, (0, 0, 2.6), bonds="all", gravity=(0, 0, -0.002), damping=0.05))
    sc.collide("box", "floor")
    sim = sc.simulation()
    ContactLog([["box", "floor"]], tactile=True).attach(sim)
    w = record(sim, tmp_path / "t.gsd", every=50, scene_text=scenefile.dumps(sc))
    sim.run(1500)
    w.close()
    with Trajectory(tmp_path / "t.gsd") as t:
        logs = t.logs()
    squeeze, kind = logs["contact/box:floor/squeeze"]
    assert kind == "force" and squeeze.shape == (31, 1)  # rounds 0, 50, ..., 1450 and the last, 1500
    assert squeeze[-1, 0] == pytest.approx(8 * 0.002, rel=0.02)  # at rest: it carries the box's weight
    assert logs["contact/box:floor/tactile"][0].shape == (31, 8)
    from previs import render
    from previs.view.source import open_source

    render.plot_diagnostics(open_source(tmp_path / "t.gsd"), tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000


UNITS = """
tau = 0.05
rounds = "0.5 s"

[units]
length = "2 mm"
time = "1 ms"
mass = "0.5 g"

[[component]]
name = "ball"
shape = "ball"
at = ["3 cm", 0, "1 cm"]
gravity = [0, 0, "-9.81 m/s^2"]
velocity = ["10 cm/s", 0, 0]
"""


def test_a_scene_states_its_units_and_values_with_units_become_atom_units():
    sc = scenefile.loads(UNITS)
    assert sc.rounds == 500
    c = sc.components["ball"]
    assert c.params["at"] == pytest.approx([15.0, 0, 5.0])
    # 9.81 m/s^2 is an impulse a T^2 / (L tau) per round; 10 cm/s a velocity v T / (L tau)
    assert c.gravity[2] == pytest.approx(-9.81 * 1e-6 / (0.002 * 0.05))
    assert np.asarray(c.velocity, float)[0] == pytest.approx(0.1 * 1e-3 / (0.002 * 0.05))
    u = sc.units
    assert u.show(0.02, "force") == "1 mN"  # a force's unit is M tau L / T^2 = 0.05 N here
    again = scenefile.loads(scenefile.dumps(sc))
    assert again.units.text == u.text and again.components["ball"].gravity == c.gravity


@pytest.mark.parametrize(
    ("change", "key", "says"),
    [
        ('at = ["3 cm", 0, "1 cm"]', "component[0].at", "'3 furlongz' has a unit pint does not know"),
        ('gravity = [0, 0, "-9.81 m/s^2"]', "component[0].gravity", "'-9.81 kg' is not an acceleration"),
        ('length = "2 mm"', "units.length", "[units] length must be a length > 0"),
    ],
)
def test_unknown_or_inconsistent_units_name_the_file_line_and_key(change, key, says):
    bad = {
        "at ": 'at = ["3 furlongz", 0, "1 cm"]',
        "gra": 'gravity = [0, 0, "-9.81 kg"]',
        "len": 'length = "2 s"',
    }
    text = UNITS.replace(change, bad[change[:3]])
    with pytest.raises(SceneFileError) as e:
        scenefile.loads(text, "units.toml")
    line = text.splitlines().index(bad[change[:3]]) + 1
    hits = [(f, at, msg) for f, at, k, msg in e.value.problems if k.startswith(key)]
    assert hits and hits[0][:2] == ("units.toml", line) and says in hits[0][2]


def test_values_with_units_need_a_units_table():
    text = UNITS.split("[units]")[0] + UNITS.split('mass = "0.5 g"')[1]
    with pytest.raises(SceneFileError, match="has units, but the scene has no \\[units\\] table"):
        scenefile.loads(text.replace('rounds = "0.5 s"', "rounds = 10"), "u.toml")


JOINTS = """
tau = 0.05
rounds = 10

[[component]]
name = "base"
shape = "block"
n = 2
spacing = 1.6
bonds = "all"
held = true

[[component]]
name = "link"
shape = "block"
n = [5, 2, 2]
spacing = 1.6
center = [5.6, 0, 0]
bonds = "all"

[[joint]]
type = "hinge"
parent = "base"
child = "link"
axle = [5, 7]
angle = { rounds = [0, 100], values = [0, "30 deg"] }
max_torque = 0.5

[[motor]]
atoms = ["link", [0, 1]]
velocity = [0, 0, 0]
max_force = 0.01

[units]
length = "1 cm"
"""


def test_joint_and_motor_tables_load_run_and_save():
    sc = scenefile.loads(JOINTS, "j.toml")
    assert sc.extras["joint"][0]["angle"]["values"] == pytest.approx([0, np.pi / 6])
    sim = sc.simulation()
    sim.run(10)
    assert "joint/hinge base-link/position" in sim.logs and "motor/motor 0/force" in sim.logs
    again = scenefile.loads(scenefile.dumps(sc))
    assert again.extras["joint"] == sc.extras["joint"] and again.extras["motor"] == sc.extras["motor"]


@pytest.mark.parametrize(
    ("old", "new", "key", "says"),
    [
        ('child = "link"', 'child = "base"', "joint[0].child", "'base' cannot be joined to itself"),
        ("axle = [5, 7]", "axle = [5, 8]", "joint[0].axle", "'base' has 8 atoms (0..7); there is no atom 8"),
        (
            "max_torque = 0.5",
            "max_torque = 0",
            "joint[0].max_torque",
            "max_torque must be a finite number > 0",
        ),
        ("max_force = 0.01", "max_force = -2", "motor[0].max_force", "max_force must be a finite number > 0"),
        ('atoms = ["link", [0, 1]]', 'atoms = ["link", [0, 20]]', "motor[0].atoms", "there is no atom 20"),
        ("axle = [5, 7]", "rail = [5, 7]", "joint[0].rail", "rail is a key of the slider"),
    ],
)
def test_bad_joint_and_motor_tables_name_the_file_line_and_key(old, new, key, says):
    text = JOINTS.replace(old, new)
    with pytest.raises(SceneFileError) as e:
        scenefile.loads(text, "j.toml")
    (file, line, k, msg), *_ = e.value.problems
    where = text.splitlines().index(new) + 1
    assert (file, line, k) == ("j.toml", where, key) and says in msg


def test_units_convert_out_of_atom_units():
    u = Units("2 mm", "1 ms", "0.5 g", tau=0.05)
    assert u.to(1.0, "length") == pytest.approx(0.002)
    assert u.to(1.0, "velocity") == pytest.approx(0.05 * 0.002 / 0.001)
    assert u.to(1.0, "torque") == pytest.approx(0.0005 * 0.05 * 0.002**2 / 1e-6)


def test_a_path_motor_of_a_scene_file_follows_its_keyframes_within_its_force_limit():
    text = JOINTS.split("[[joint]]")[0] + (
        '[[motor]]\nname = "push"\natoms = "link"\nlaw = "path"\n'
        "position = { rounds = [0, 200], values = [[0, 0, 0], [0, 0, 4]] }\nmax_force = 0.05\n"
    )
    sc = scenefile.loads(text, "p.toml")
    sim = sc.simulation()
    z0 = sim.world.positions[sim.atoms("link")][:, 2].mean()
    sim.run(600)  # it lags the path (bounded), then stops on its end without overshooting by more than 0.3
    d = next(h.fn.target for h in sim.hooks if h.name == "push")
    assert d.peak_force <= 0.05 * (1 + 1e-12) and sim.logs["motor/push/force"][0]() <= 0.05
    assert sim.world.positions[sim.atoms("link")][:, 2].mean() - z0 == pytest.approx(4.0, abs=0.01)
