"""Controllers, sensors, drivers, grasping and events on small hand-made models."""

import numpy as np
import pytest

import previs
from previs.control import (
    BondStrain,
    CentreOfMass,
    Contacts,
    Grip,
    Keyframes,
    Orientation,
    Positions,
    Touching,
    Velocities,
    at,
    drive,
    pairs_within,
    tear,
    weld,
    when,
)
from previs.control.mlp import MLP, random_search


def free_atoms(n=1, spacing=5.0, tau=0.1, **kw):
    pos = np.c_[np.arange(n) * spacing, np.zeros(n), np.zeros(n)]
    m = previs.Model(pos, tau=tau, **kw)
    return previs.Simulation(previs.World(m), {"a": np.arange(n)})


def test_impulses_apply_in_the_round_the_controller_runs_and_every_k_batches_rounds():
    sim = free_atoms()
    steps = []
    real = sim.world.step
    sim.world.step = lambda k: steps.append(k) or real(k)
    sim.add_controller(lambda s: (0.1, 0, 0), "a", every=5)
    sim.run(10)
    assert steps == [5, 5]  # one engine call per controller call
    assert sim.world.velocities[0, 0] == pytest.approx(0.2)  # pushed at rounds 0 and 5
    assert sim.world.positions[0, 0] == pytest.approx(0.1 * (5 * 0.1 + 5 * 0.2))


def test_controllers_compose_and_an_object_is_reset_before_its_first_step():
    sim = free_atoms(2)

    class Pusher:
        def __init__(self):
            self.resets, self.steps = 0, 0

        def reset(self, s):
            self.resets += 1

        def step(self, s):
            self.steps += 1
            s.impulse[:] = (0, 0.01, 0)  # write into the buffer, return None

    p = Pusher()
    sim.add_controller(p, "a", every=1)
    sim.add_controller(lambda s: [(0.01, 0, 0), (0, 0, 0)], [0, 1], every=1)
    sim.run(10)
    v = sim.world.velocities
    assert np.allclose(v[0], [0.1, 0.1, 0]) and np.allclose(v[1], [0, 0.1, 0])
    assert (p.resets, p.steps) == (1, 10)
    sim.reset()
    sim.run(1)
    assert (p.resets, p.steps) == (2, 11)


def test_readings_are_read_only_views():
    sim = free_atoms(3)
    seen = {}

    def look(s):
        seen.update(s.readings)
        with pytest.raises(ValueError):
            s["pos"][0, 0] = 1.0
        with pytest.raises(ValueError):
            s.frame.positions[0, 0] = 1.0
        assert s.com.shape == (3,) and s.vel.shape == (3, 3)

    senses = {"pos": Positions("a"), "vel": Velocities([0, 1, 2]), "com": CentreOfMass("a"),
              "ends": Positions(("a", [0, -1]))}  # fmt: skip
    sim.add_controller(look, senses=senses)
    sim.run(1)
    assert np.allclose(seen["com"], [5, 0, 0]) and np.allclose(seen["ends"][:, 0], [0, 10])


def test_a_controller_that_raises_names_itself_and_the_round_and_keeps_what_was_recorded(tmp_path, request):
    sim = free_atoms()
    out = tmp_path / "frames.txt"

    class Recorder:
        def __init__(self):
            self.f = open(out, "w")  # noqa: SIM115
            self.flushed = False

        def __call__(self, sim):
            self.f.write(f"{sim.world.round} {sim.world.positions[0, 0]}\n")

        def flush(self):
            self.flushed = True
            self.f.flush()

    rec = Recorder()
    request.addfinalizer(rec.f.close)
    sim.add_hook(rec, every=1, name="recorder")

    def brittle(s):
        if s.round == 7:
            return 1 / 0
        return None

    sim.add_controller(brittle, "a", every=1)
    with pytest.raises(previs.ControllerError) as e:
        sim.run(20)
    msg = str(e.value)
    assert "'brittle'" in msg and "round 7" in msg and "ZeroDivisionError" in msg
    assert "return 1 / 0" in msg  # the user's own line, from their traceback
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    assert e.value.round == 7 and e.value.name == "brittle"
    assert sim.world.round == 7
    assert rec.flushed and len(out.read_text().splitlines()) == 7  # rounds 0..6 kept


def test_bad_impulses_are_reported_with_the_expected_shape():
    sim = free_atoms(2)
    sim.add_controller(lambda s: np.zeros((3, 3)), "a", name="wrong")
    with pytest.raises(previs.ControllerError, match=r"'wrong'.*\(2, 3\)"):
        sim.run(1)


def test_orientation_recovers_a_rotation_and_contacts_name_the_touching_atoms():
    tri = np.array([[0, 0, 0], [4, 0, 0], [0, 3, 0], [0, 0, 2.0]])
    pos = np.vstack([tri, [[10.0, 0, 0], [11.5, 0, 0]]])
    m = previs.Model(pos, tau=0.1, groups=[0, 0, 0, 0, 1, 2], collide=[(1, 2)])
    sim = previs.Simulation(previs.World(m), {"body": np.arange(4), "x": [4], "y": [5]})
    c = sim.add_controller(lambda s: None, senses={"R": Orientation("body"), "touch": Contacts("y", "x"),
                                                   "t": Touching("x", "y")})  # fmt: skip
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    p = sim.world.positions
    p[:4] = (tri - tri.mean(0)) @ rot.T + [1, 2, 3]
    sim.world.positions = p
    f = sim.frame()
    assert np.allclose(c.sensors["R"].read(f), rot)
    assert c.sensors["touch"].read(f).tolist() == [[5, 4]]
    assert c.sensors["t"].read(f).tolist() == [True]


def test_bond_strain_is_a_touch_sensor():
    pos = [[0, 0, 0], [2, 0, 0], [4, 0, 0]]
    m = previs.Model(pos, tau=0.1, bonds=[[0, 1], [1, 2]])
    sim = previs.Simulation(previs.World(m), {"pad": [0, 1, 2]})
    s_all, s_one = BondStrain("pad"), BondStrain(bonds=[[2, 1]])
    s_all.bind(sim)
    s_one.bind(sim)
    p = sim.world.positions
    p[2, 0] = 5.0
    sim.world.positions = p
    assert np.allclose(s_all.read(sim.frame()), [0, 0.5])
    assert np.allclose(s_one.read(sim.frame()), [0.5])


def test_keyframes_interpolate():
    k = Keyframes([0, 10, 20], [[0, 0, 0], [10, 0, 0], [10, 10, 0]], interp="linear")
    assert np.allclose(k(5), [5, 0, 0]) and np.allclose(k(-1), [0, 0, 0]) and np.allclose(k(99), [10, 10, 0])
    s = Keyframes([0, 10], [[0, 0, 0], [10, 0, 0]])  # smooth
    assert np.allclose(s(5), [5, 0, 0]) and s(1)[0] < 1.0
    c = Keyframes([0, 10, 20], [[0, 0, 0], [10, 0, 0], [10, 10, 0]], interp="cubic")
    assert np.allclose(c(10), [10, 0, 0]) and c(15)[1] > 0
    with pytest.raises(previs.ModelError):
        Keyframes([0, 0], [[0, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize("every", [1, 5])
def test_a_held_atom_driven_by_velocity_hits_the_path_exactly(every):
    pos = [[0, 0, 0], [1.5, 0, 0]]
    m = previs.Model(pos, tau=0.1, held=[0], collide=[(0, 0)], bonds=[[0, 1]])
    sim = previs.Simulation(previs.World(m), {"hand": [0], "load": [1]})
    path = Keyframes([0, 50, 100], [[0, 0, 0], [3, 0, 0], [3, 4, 0]], interp="linear")
    d = drive(sim, "hand", path, every=every)
    for n in (50, 100):
        sim.run(n - sim.world.round)
        assert np.allclose(sim.world.positions[0], path(n), atol=1e-9)
    assert d.target.error < 1e-9
    assert sim.world.positions[1, 0] > 1.5  # the bonded atom was dragged along


def test_a_free_atom_driven_by_impulses_follows_the_path():
    sim = free_atoms()
    drive(sim, "a", lambda n: (0.01 * n, 0, 0), every=1)
    sim.run(100)
    assert sim.world.positions[0, 0] == pytest.approx(1.0, abs=1e-9)


def test_grip_release_weld_and_tear_while_running():
    pos = [[0, 0, 0], [1.9, 0, 0], [10, 0, 0], [11.5, 0, 0]]
    m = previs.Model(pos, tau=0.1, held=[0, 2, 3])  # w2 held: pulling w1 away stretches the weld
    sim = previs.Simulation(previs.World(m), {"hand": [0], "obj": [1], "w1": [2], "w2": [3]})
    assert pairs_within(sim, "hand", "obj", 2.0).tolist() == [[0, 1]]
    g = Grip(sim, "hand", "obj", reach=2.0)
    assert g.close() == 1 and g.closed and g.close() == 0
    assert len(weld(sim, "w1", "w2", reach=2.0)) == 1
    t = tear(sim, limit=1.5, between=("w1", "w2"), every=1)
    drive(sim, "hand", lambda n: (0.02 * n, 0, 0))
    drive(sim, "w1", lambda n: (-0.05 * n, 0, 0))
    sim.run(100)
    p = sim.world.positions
    assert p[1, 0] == pytest.approx(1.9 + 2.0, abs=0.1)  # carried by the grip
    assert t.torn and t.torn[0][1:] == (2, 3) and len(sim.world.bonds) == 1  # the weld tore
    assert g.open() == 1 and len(sim.world.bonds) == 0


def test_events_fire_at_their_round_and_when_their_condition_first_holds():
    sim = free_atoms(tau=1.0, velocities=[[0.1, 0, 0]])
    steps, fired = [], []
    real = sim.world.step
    sim.world.step = lambda k: steps.append(k) or real(k)
    at(sim, 30, lambda sim: fired.append(("at", sim.world.round)))
    w = when(
        sim, lambda sim: sim.world.positions[0, 0] > 5, lambda sim: fired.append(("when", sim.world.round))
    )
    sim.run(100)
    assert ("at", 30) in fired and w.fired == [60] and fired.count(("when", 60)) == 1
    assert len(steps) == 10  # the 'at' event falls on a round the 'when' check runs anyway


def test_mlp_weights_round_trip_and_random_search_never_gets_worse(tmp_path):
    net = MLP((4, 5, 2), seed=1, scale=0.5)
    x = np.array([0.1, -0.2, 0.3, 0.4])
    net.save(tmp_path / "w.json")
    back = MLP.load(tmp_path / "w.json")
    assert np.allclose(back(x), net(x)) and np.allclose(net.with_params(net.params())(x), net(x))
    best, hist = random_search(lambda p: -np.sum((p - 1) ** 2), np.zeros(3), iterations=30)
    assert all(b >= a for a, b in zip(hist, hist[1:])) and hist[-1] > hist[0] + 2


def test_mlp_through_pytorch_gives_the_same_outputs():
    torch = pytest.importorskip("torch")
    net = MLP((4, 5, 2), seed=2, scale=0.5)
    x = np.random.default_rng(0).normal(size=(3, 4))
    with torch.no_grad():
        y = net.torch()(torch.from_numpy(x)).numpy()
    assert np.allclose(y, net(x))
