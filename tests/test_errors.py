"""Bad input gets one clear previs.ModelError naming what is wrong and where."""

from __future__ import annotations

import numpy as np
import pytest

import previs

P3 = np.array([[0.0, 0, 0], [1.5, 0, 0], [3.0, 0, 0]])


def model(**kw):
    args = dict(positions=P3, tau=0.01)
    args.update(kw)
    return previs.Model(args.pop("positions"), **args)


BAD = [
    (
        "positions shape",
        dict(positions=np.zeros((3, 2))),
        r"positions must have shape \(N, 3\), got \(3, 2\)",
    ),
    ("positions 1-d", dict(positions=[1.0, 2.0, 3.0]), r"positions must have shape \(N, 3\), got \(3,\)"),
    (
        "positions dtype",
        dict(positions=[["a", "b", "c"]]),
        r"positions must hold real numbers, got dtype <U1",
    ),
    ("positions complex", dict(positions=P3 + 1j), r"positions must hold real numbers, got complex"),
    ("positions ragged", dict(positions=[[0, 0, 0], [1, 2]]), r"positions cannot be read as an array"),
    (
        "position NaN",
        dict(positions=np.r_[P3[:2], [[0, np.nan, 0]]]),
        r"position of atom 2 is not finite \(NaN\)",
    ),
    (
        "position inf",
        dict(positions=np.r_[[[np.inf, 0, 0]], P3[1:]]),
        r"position of atom 0 is not finite \(inf\)",
    ),
    (
        "velocities shape",
        dict(velocities=np.zeros((2, 3))),
        r"velocities must have shape \(3, 3\), got \(2, 3\)",
    ),
    (
        "velocity NaN",
        dict(velocities=[[0, 0, 0], [0, 0, 0], [0, 0, np.nan]]),
        r"velocity of atom 2 is not finite",
    ),
    ("tau zero", dict(tau=0.0), r"tau is 0; it must be a finite number > 0"),
    ("tau negative", dict(tau=-1.0), r"tau is -1; it must be"),
    ("tau nan", dict(tau=float("nan")), r"tau is NaN"),
    ("tau text", dict(tau="fast"), r"tau must be a number, got 'fast'"),
    ("bond shape", dict(bonds=[[0, 1, 2]]), r"bonds must have shape \(N, 2\), got \(1, 3\)"),
    ("bond float", dict(bonds=[[0, 1.5]]), r"bonds must hold integer atom or component indices"),
    (
        "bond range",
        dict(bonds=[[0, 1], [1, 3]]),
        r"bond 1 names atom 3, but the model has 3 atoms \(0\.\.3\)",
    ),
    ("bond negative", dict(bonds=[[-1, 1]]), r"bond 0 names atom -1, but the model has 3 atoms"),
    ("self bond", dict(bonds=[[0, 1], [2, 2]]), r"bond 1 binds atom 2 to itself"),
    (
        "duplicate bond",
        dict(bonds=[[0, 1], [1, 2], [1, 0]]),
        r"bond 2 binds atoms 1 and 0, which bond 0 already binds",
    ),
    (
        "desired length",
        dict(bonds=[[0, 1]], desired=[1.0, 2.0]),
        r"desired must have shape \(1,\), got \(2,\)",
    ),
    (
        "desired negative",
        dict(bonds=[[0, 1], [1, 2]], desired=[1.0, -0.5]),
        r"desired distance of bond 1 is -0.5",
    ),
    ("desired nan", dict(bonds=[[0, 1]], desired=[np.nan]), r"desired distance of bond 0 is not finite"),
    ("damping range", dict(damping=[0.0, 1.5, 0.0]), r"damping of atom 1 is 1.5; it must be in \[0, 1\]"),
    ("damping negative", dict(damping=-0.1), r"damping of atom 0 is -0.1"),
    ("damping shape", dict(damping=[0.1, 0.2]), r"damping must have shape \(3,\), got \(2,\)"),
    ("gravity shape", dict(gravity=[0.0, -1.0]), r"gravity must have shape \(3,\), got \(2,\)"),
    ("gravity nan", dict(gravity=[0, 0, np.nan]), r"gravity of atom 0 is not finite"),
    ("held range", dict(held=[0, 5]), r"held names atom 5, but the model has 3 atoms"),
    (
        "held mask shape",
        dict(held=np.array([True, False])),
        r"held as a mask must have shape \(3,\), got \(2,\)",
    ),
    ("groups shape", dict(groups=[0, 1]), r"groups must have shape \(3,\), got \(2,\)"),
    ("group negative", dict(groups=[0, -1, 0]), r"atom 1 is in component -1"),
    (
        "group over n_groups",
        dict(groups=[0, 1, 2], n_groups=2),
        r"atom 2 is in component 2, but the model has 2",
    ),
    (
        "collide unknown",
        dict(groups=[0, 1, 1], collide=[(0, 3)]),
        r"a collide rule names component 3, but the model has 2",
    ),
    ("collide not pair", dict(collide=[5]), r"collide entry 0 must be a pair of component indices, got 5"),
    ("self gap zero", dict(self_collide={0: 0}), r"self-collision gap of component 0 is 0; it must be >= 1"),
    (
        "self gap twice",
        dict(collide=[(0, 0)], self_collide={0: 3}),
        r"self-collision of component 0 is given twice",
    ),
    (
        "self unknown",
        dict(self_collide={4: 2}),
        r"a self-collision rule names component 4, but the model has 1",
    ),
    (
        "coincident bond",
        dict(positions=[[0, 0, 0], [1, 1, 1], [1, 1, 1]], bonds=[[1, 2]]),
        r"atoms 1 and 2 bond but start at the same point \[1\.0, 1\.0, 1\.0\]",
    ),
    (
        "coincident collide",
        dict(positions=[[0, 0, 0], [5, 5, 5], [0, 0, 0]], collide=[(0, 0)]),
        r"atoms 0 and 2 may collide but start at the same point",
    ),
]


@pytest.mark.parametrize("kw,message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_model_input_is_named(kw, message):
    with pytest.raises(previs.ModelError, match=message):
        model(**kw)


def test_coincident_atoms_that_may_not_collide_are_fine():
    # Sparse matter: atoms that neither bond nor may collide overlap freely, even exactly.
    model(positions=[[0, 0, 0], [0, 0, 0], [3, 0, 0]], groups=[0, 1, 1], collide=[(1, 1)])


def test_too_large_tau_reports_the_largest_stable_value():
    n = 70
    pos = np.arange(n)[:, None] * [0.0, 0.25, 0.25]
    i, k = np.triu_indices(n, 1)
    bonds = np.stack([i, k], 1)  # the paper's rod: every atom bound to every other
    with pytest.raises(
        previs.StabilityError, match=r"tau = 0\.05 is too large .* largest stable tau is about 0\.0285"
    ) as e:
        previs.Model(pos, tau=0.05, bonds=bonds)
    assert 0.028 < e.value.max_tau < 0.0290  # 4 / lambda_max, lambda_max = 2 n for a straight rod
    s = previs.Model(pos, tau=0.01, bonds=bonds).stability()
    assert s["gershgorin_tau"] <= s["max_tau"]
    # The stable value really is the edge: a 1e-3 perturbation stays small just under it and
    # grows just over it (until the bonds' nonlinearity bounds it).
    kick = 1e-3 * np.sin(np.arange(3 * n)).reshape(n, 3)
    for tau, grows in ((0.98 * e.value.max_tau, False), (1.05 * e.value.max_tau, True)):
        w = previs.World(previs.Model(pos + kick, tau=tau, bonds=bonds, check_stability=False))
        w.step(2000)
        p = w.positions
        strain = np.abs(
            np.linalg.norm(p[k] - p[i], axis=1) / np.linalg.norm(pos[k] - pos[i], axis=1) - 1
        ).max()
        assert (strain > 0.05) == grows, f"tau {tau}: strain {strain}"


def test_world_input_errors():
    w = previs.World(model())
    with pytest.raises(previs.ModelError, match=r"atoms names atom 7, but the model has 3 atoms"):
        w.add_impulse([7], [0, 0, 1])
    with pytest.raises(previs.ModelError, match=r"impulse must have shape \(2, 3\)"):
        w.add_impulse([0, 1], np.zeros((3, 3)))
    with pytest.raises(previs.ModelError, match=r"positions of atom 1 is not finite"):
        w.positions = [[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]]
    with pytest.raises(previs.ModelError, match=r"rounds must be >= 0"):
        w.step(-1)
    with pytest.raises(previs.ModelError, match=r"threads must be >= 1"):
        previs.World(model(), threads=0)
    with pytest.raises(previs.ModelError, match=r"bond 0 binds atom 1 to itself"):
        w.set_bonds([[1, 1]])
    assert len(w.bonds) == 0  # a refused change leaves the bonds as they were


def test_runaway_stops_with_round_and_atoms_and_keeps_the_last_good_state():
    pos = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.1, 0.3, 0], [9.0, 9.0, 9.0]])
    m = previs.Model(pos, tau=3.0, bonds=[[0, 1], [1, 2]], desired=[1.5, 1.5], check_stability=False)
    w = previs.World(m)
    with pytest.raises(previs.RunawayError, match=r"round \d+ ran away: .* for atom\(s\) \[") as e:
        w.step(10_000)
    err = e.value
    assert w.round == err.round - 1
    assert set(err.atoms) <= {0, 1, 2} and err.atoms
    assert np.isfinite(w.positions).all() and np.isfinite(w.velocities).all()
    assert np.array_equal(w.positions[3], pos[3])
    with pytest.raises(previs.RunawayError):  # it stays stopped at the same round
        w.step(1)
    assert w.round == err.round - 1


def test_engine_errors_carry_their_fields_as_attributes():
    with pytest.raises(previs.ModelError) as e:
        model(bonds=[[0, 1], [1, 2], [1, 0]])
    assert (e.value.kind, e.value.bond, e.value.first, e.value.atoms) == ("duplicate_bond", 2, 0, [1, 0])
    assert e.value.atom is None and e.value.component is None
    with pytest.raises(previs.ModelError) as e:
        model(bonds=[[0, 1], [1, 7]])
    assert (e.value.kind, e.value.bond, e.value.atom, e.value.n_atoms) == ("atom_index", 1, 7, 3)
    with pytest.raises(previs.ModelError) as e:
        model(damping=[0.0, 2.0, 0.0])
    assert (e.value.kind, e.value.atom, e.value.value) == ("damping", 1, 2.0)
    with pytest.raises(previs.StabilityError) as e:
        model(tau=10.0, bonds=[[0, 1], [1, 2]])
    assert e.value.kind == "unstable" and e.value.atom in (0, 1, 2) and e.value.max_tau < 10.0
    with pytest.raises(previs.ModelError) as e:
        model(positions=[[0, 0, 0], [0, 0, 0], [3, 0, 0]], bonds=[[0, 1]])
    assert (e.value.kind, e.value.atoms, e.value.at) == ("coincident", [0, 1], [0.0, 0.0, 0.0])
    with pytest.raises(previs.ModelError) as e:  # found in Python, before the engine
        model(positions=np.zeros((3, 2)))
    assert (e.value.kind, e.value.atoms) == ("", [])


def test_a_scene_names_the_atoms_of_an_engine_error_from_its_fields():
    from previs import scene as S

    sc = previs.Scene(tau=0.01).add(
        S.ball("x", (9, 9, 9)), S.points("p", [[0, 0, 0], [0, 0, 0]], bonds="all")
    )
    with pytest.raises(previs.ModelError) as e:
        sc.build()
    assert str(e.value).endswith("(that is 'p' atom 0, 'p' atom 1)")
    assert (e.value.kind, e.value.atoms, e.value.components) == ("coincident", [1, 2], ["p"])
