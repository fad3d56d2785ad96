"""Components and scenes: the shapes, bond rules and rules a designer writes, and what they build."""

import math

import numpy as np
import pytest

import previs
from previs import scene as S


def test_rod_binds_every_pair_and_thread_only_neighbours():
    rod = S.rod("r", 70, step=(0, 0.25, 0.25))
    thread = S.thread("t", 70)
    assert len(rod.local_bonds()[0]) == 70 * 69 // 2
    b = thread.local_bonds()[0]
    assert len(b) == 69 and np.all(b[:, 1] - b[:, 0] == 1)
    # the paper's strings: neighbours sqrt(0.125) apart, so five neighbours overlap (d < 2)
    p = rod.positions()
    assert np.isclose(np.linalg.norm(p[1] - p[0]), math.sqrt(0.125))
    assert np.linalg.norm(p[5] - p[0]) < 2 < np.linalg.norm(p[6] - p[0])


def test_chain_reach_and_cyclic_ring_bonds_match_the_paper():
    assert len(S.string("s", 10, bonds=S.chain(3)).local_bonds()[0]) == 9 + 8 + 7
    # inelastic ring: each atom bound to i-9..i+9 (mod 20): 18 neighbours; elastic: 8
    for k, per_atom in ((9, 18), (4, 8)):
        b = S.ring("r", 20, 4.0, bonds=S.chain(k, cyclic=True)).local_bonds()[0]
        assert len(b) == 20 * per_atom // 2
        assert np.all(np.bincount(b.ravel(), minlength=20) == per_atom)


def test_ring_positions_are_the_papers():
    r = S.ring("r", 20, 4.0, (-4.3, 6.0, 0.0)).positions()
    i = np.arange(20)
    want = np.stack([4 * np.cos(i * np.pi / 10) - 4.3, 6 + 4 * np.sin(i * np.pi / 10), 0 * i], 1)
    assert np.allclose(r, want, atol=1e-12, rtol=0)


def test_plane_index_spacing_and_within_bonds_are_the_papers():
    s = S.plane("s", 25, 1.0)
    p = s.positions()
    assert p.shape == (625, 3)
    # atom (x, y) at index 25 y + x, aligned along x and y around the origin
    assert np.allclose(p[25 * 3 + 5], [5 - 12, 3 - 12, 0])
    b = s.local_bonds()[0]
    deg = np.bincount(b.ravel(), minlength=625)
    assert deg[25 * 12 + 12] == 8 and deg[0] == 3  # interior: 8 neighbours, corner: 3
    assert len(b) == 2352


def test_tilted_plane_rises_per_step_and_keeps_the_papers_distances():
    s = S.plane("s", 17, (2.6, 2.0), u=(1, 0, 0), v=(0, 0, 1), up=(0, 1, 0), rise=0.1)
    p = s.positions().reshape(17, 17, 3)  # [y, x]
    assert np.allclose(p[0, 1] - p[0, 0], [2.6, 0.1, 0])
    assert np.allclose(p[1, 0] - p[0, 0], [0, 0, 2.0])
    d = np.linalg.norm(p[3, 5] - p[1, 2])
    assert np.isclose(d, math.sqrt(6.76 * 9 + 0.01 * 9 + 4 * 4))
    assert len(s.local_bonds()[0]) == 0  # 0 < d < 2: none with this spacing
    tilted = S.plane("t", 5, 1.0, tilt=30).positions()
    assert np.isclose(tilted[1, 2] - tilted[0, 2], math.tan(math.radians(30)))
    with pytest.raises(previs.SceneError, match="tilt .* or rise"):
        S.plane("t", 5, tilt=3, rise=0.1).positions()


def test_block_and_points_and_ball():
    b = S.block("b", (3, 2, 2), 1.0, center=(1, 1, 1))
    p = b.positions()
    assert p.shape == (12, 3) and np.allclose(p.mean(0), [1, 1, 1])
    assert np.allclose(p[1] - p[0], [1, 0, 0]) and np.allclose(p[3] - p[0], [0, 1, 0])
    bonds = b.local_bonds()[0]
    assert len(bonds) == 12 * 11 // 2 - 16  # every pair but the 16 two steps apart along x (d >= 2)
    d = np.linalg.norm(p[bonds[:, 1]] - p[bonds[:, 0]], axis=1)
    assert np.all(d < 2)
    assert S.ball("x", (1, 2, 3)).positions().tolist() == [[1, 2, 3]]
    pts = S.points("p", [[0, 0, 0], [1, 0, 0], [5, 0, 0]], bonds=S.pairs([[0, 2]], desired=3.0))
    assert pts.local_bonds()[0].tolist() == [[0, 2]] and pts.local_bonds()[1].tolist() == [3.0]


def test_block_within_bonds_exclude_far_pairs():
    p = S.block("b", 3).positions()
    b = S.block("b", 3).local_bonds()[0]
    d = np.linalg.norm(p[b[:, 1]] - p[b[:, 0]], axis=1)
    assert d.max() < 2 and len(b) == 158


def test_bond_rules_union_without_duplicates_and_desired_default_is_initial_distance():
    c = S.string("s", 6, bonds=[S.chain(1), S.chain(2), S.pairs([[0, 5]], desired=1.5)])
    b, r = c.local_bonds()
    assert len(b) == 5 + 4 + 1 and len({tuple(x) for x in b.tolist()}) == len(b)
    sc = previs.Scene(tau=0.01).add(c)
    m = sc.build().model
    p = m.positions
    d = np.linalg.norm(p[m.bonds[:, 1]] - p[m.bonds[:, 0]], axis=1)
    k = [tuple(x) for x in m.bonds.tolist()].index((0, 5))
    assert m.desired[k] == 1.5
    others = np.arange(len(d)) != k
    assert np.array_equal(m.desired[others], d[others])


def test_scene_builds_names_groups_rules_and_per_component_forces():
    sc = previs.Scene(tau=0.01)
    sc.add(
        S.rod("a", 10, velocity=(0.5, 0, 0), self_collide=8),
        S.plane("floor", 4, 2.0, (0, 0, -5), held=True, damping=0.1, bonds="none"),
        S.ball("b", (0, 0, 5), gravity=(0, 0, -0.01), held=False),
    )
    sc.collide("a", "floor").collide("b", "floor")
    model, names = sc.build()
    assert list(names) == ["a", "floor", "b"]
    assert names["floor"].tolist() == list(range(10, 26)) and names["b"].tolist() == [26]
    assert model.groups.tolist() == [0] * 10 + [1] * 16 + [2]
    assert np.all(model.velocities[:10] == [0.5, 0, 0]) and np.all(model.velocities[10:] == 0)
    assert model.held[10:26].all() and not model.held[:10].any() and not model.held[26]
    assert np.all(model.damping[10:26] == 0.1) and model.gravity[26, 2] == -0.01
    assert model.may_collide(0, 10) and model.may_collide(26, 12) and not model.may_collide(0, 26)
    assert model.may_collide(0, 8) and not model.may_collide(0, 7)  # the paper's |i - k| >= 8
    assert not model.may_collide(10, 11)
    sim = sc.simulation()
    assert isinstance(sim, previs.Simulation) and sim.atoms("b").tolist() == [26]


def test_replacing_a_component_keeps_every_rule_that_names_it():
    def strings(kind_b):
        sc = previs.Scene(tau=0.01)
        sc.add(S.rod("a", 20, (-3, 0, 0), self_collide=8), kind_b("b", 20, (3, 0, 0), self_collide=8))
        return sc.collide("a", "b").glue("a", "b", [[0, 0]])

    sc = strings(S.rod)
    sc.replace(S.thread("b", 20, (3, 0, 0), self_collide=8))
    m = sc.build().model
    want = strings(S.thread).build().model
    assert np.array_equal(m.bonds, want.bonds) and m.n_bonds == 190 + 19 + 1
    assert m.may_collide(0, 25) and m.may_collide(20, 28) and not m.may_collide(20, 27)
    # a different size is fine too; rules follow the name
    sc.replace(S.ball("b", (3, 0, 0)))
    m = sc.build().model
    assert m.n_atoms == 21 and m.may_collide(0, 20)
    with pytest.raises(previs.SceneError, match="no component named 'c' to replace"):
        sc.replace(S.ball("c"))
    with pytest.raises(previs.SceneError, match="already in the scene"):
        sc.add(S.ball("a"))


def test_glue_binds_two_components():
    sc = previs.Scene(tau=0.01).add(S.ball("a", (0, 0, 0)), S.ball("b", (1.5, 0, 0)), S.ball("c", (9, 0, 0)))
    sc.glue("a", "b", within=2.0).glue("b", "c", [[0, 0]], desired=2.0)
    m = sc.build().model
    assert m.bonds.tolist() == [[0, 1], [1, 2]] and m.desired.tolist() == [1.5, 2.0]
    sc.glue("a", "c", [[0, 3]])
    with pytest.raises(previs.SceneError, match=r"glue 'a'-'c': pair 0 names atom 3 of 'c'"):
        sc.build()


def test_errors_name_the_component_or_rule():
    sc = previs.Scene(tau=0.01).add(S.ball("a"))
    sc.collide("a", "ghost")
    with pytest.raises(previs.SceneError, match="collide 'a'-'ghost': no component named 'ghost'"):
        sc.build()
    sc = previs.Scene(tau=0.01).add(S.points("p", [[0, 0, 0], [0, 0, 0]], bonds="all"))
    with pytest.raises(previs.ModelError, match=r"\(that is 'p' atom 0, 'p' atom 1\)"):
        sc.build()
    sc = previs.Scene(tau=1.0).add(S.ball("x", (9, 9, 9)), S.rod("stiff", 10))
    with pytest.raises(previs.StabilityError, match="'stiff' atom") as e:
        sc.build()
    assert e.value.max_tau < 1.0
    assert issubclass(previs.SceneError, previs.ModelError)
    with pytest.raises(previs.SceneError, match="component 'b'"):
        S.string("b", 0)
    with pytest.raises(previs.SceneError, match="name"):
        S.ball("has space")
    with pytest.raises(previs.SceneError, match="held names atom 5"):
        previs.Scene(tau=0.01).add(S.string("s", 3, held=[5])).build()
    sc = previs.Scene(tau=0.01).add(S.string("s", 20, self_collide=8)).collide("s")
    with pytest.raises(previs.SceneError, match="self_collide"):
        sc.build()


def test_rotate_turns_a_component_about_its_centroid():
    r = S.ring("r", 20, 4.0, (-4.3, 6, 0))
    t = r.copy(rotate=((1, 0, 0), 90.0))
    a, b = r.positions(), t.positions()
    assert np.allclose(a.mean(0), b.mean(0))
    assert np.allclose(np.abs(b[:, 2] - b[:, 2].mean()), np.abs(a[:, 1] - a[:, 1].mean()), atol=1e-12)
    assert np.allclose(b[:, 1], a[:, 1].mean())


def test_remove_drops_the_rules_naming_it():
    sc = previs.Scene(tau=0.01).add(S.ball("a"), S.ball("b", (3, 0, 0)), S.ball("c", (6, 0, 0)))
    sc.collide_all().glue("a", "b", [[0, 0]])
    sc.remove("b")
    assert sc.collisions == [("a", "c")] and sc.glue_rules == []
    assert sc.build().model.n_atoms == 2


def test_the_readme_scene_example_runs():
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = next(
        b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "from previs import Scene" in b
    )
    ns: dict = {}
    exec(code.replace("sim.run(4000)", "sim.run(20)"), ns)
    assert ns["sim"].world.round == 20 and ns["model"].n_bonds == 70 * 69 // 2 + 69


def test_editing_a_component_or_a_copied_scene():
    sc = previs.Scene(tau=0.01).add(S.string("s", 10))
    other = sc.copy()
    sc["s"].params["n"] = 12
    sc["s"].offset = (0, 0, 5)
    m = sc.build().model
    assert m.n_atoms == 12 and m.positions[0, 2] == 5
    assert other.build().model.n_atoms == 10


def _brute(pos, d):
    i, k = np.triu_indices(len(pos), 1)
    dd = np.linalg.norm(pos[k] - pos[i], axis=1)
    sel = (dd > 0) & (dd < d)
    return np.stack([i[sel], k[sel]], 1)


def test_within_pairs_equal_brute_force_including_ties_and_coincident_atoms():
    rng = np.random.default_rng(7)
    for trial in range(12):
        n = int(rng.integers(2, 300))
        pos = rng.uniform(-6, 6, (n, 3)) * rng.uniform(0.2, 2)
        if trial % 3 == 0:
            pos = np.round(pos)  # exact distances 1, 2, sqrt 2 ... and atoms on the same point
        d = float(rng.choice([2.0, rng.uniform(0.5, 3)]))
        assert np.array_equal(S.pairs_within(pos, d), _brute(pos, d))


def test_chain_pairs_equal_the_index_gap_rule():
    for n in (1, 2, 5, 20):
        for k in (1, 2, 9, 25):
            for cyclic in (False, True):
                i, j = np.triu_indices(n, 1)
                gap = np.minimum(j - i, n - (j - i)) if cyclic else j - i
                want = np.stack([i[gap <= k], j[gap <= k]], 1)
                assert np.array_equal(S.chain_pairs(n, k, cyclic).reshape(-1, 2), want)
