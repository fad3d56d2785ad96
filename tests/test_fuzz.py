"""Fuzzing: generated scene files and Model arguments give a scene, or one previs error, never a
traceback from deep inside, an abort or a bomb; code a scene names is never imported untrusted.

Sizes are drawn small or hostile (past the limits), never in between, so every case is quick.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import previs
from previs import scenefile
from previs.trust import Trust

SCENE_CASES = 1500
MODEL_CASES = 2000

INTS = st.sampled_from([-(2**70), -(2**63), -1, 0, 1, 2, 3, 5, 2**31, 2**63, 2**70, 10**9])
FLOATS = st.sampled_from([-1.5, 0.0, 1e-300, 0.25, 0.5, 1.0, 2.0, 1e9, 1e308, math.inf, -math.inf, math.nan])
STRS = st.sampled_from(
    ["", "a", "b", "é", "all", "chain", "within", "none", "pairs", "x" * 300, "a b", "\u0000"]
)
SCALARS = st.one_of(INTS, FLOATS, STRS, st.booleans())
VALUES = st.recursive(
    SCALARS, lambda v: st.lists(v, max_size=4) | st.dictionaries(STRS, v, max_size=3), max_leaves=8
)
VEC = st.lists(st.one_of(INTS, FLOATS), min_size=0, max_size=4)
SHAPES = st.sampled_from(["string", "plane", "ring", "ball", "block", "points", "cube", None])
COMPONENT_KEYS = [
    "n", "start", "step", "spacing", "center", "u", "v", "radius", "at", "positions", "velocity", "damping",
    "gravity", "held", "self_collide", "rotate", "offset", "bonds", "tilt", "rise", "phase", "size",
]  # fmt: skip
OBJECTS = st.sampled_from(
    [
        "os:system",
        "timeit:timeit",
        "previs.control.robots:GoalSteering",
        "previs:nothing",
        "no_such_mod:x",
        ":",
        "",
    ]
)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


@st.composite
def scene_texts(draw) -> str:
    lines = []
    for key, val in (("tau", st.one_of(FLOATS, INTS)), ("rounds", INTS), ("name", STRS), ("collide", VALUES)):
        if draw(st.booleans()):
            lines.append(f"{key} = {toml_value(draw(val))}")
    for _ in range(draw(st.integers(0, 3))):
        lines.append("[[component]]")
        lines.append(f"name = {toml_value(draw(st.one_of(STRS, INTS)))}")
        shape = draw(SHAPES)
        if shape is not None:
            lines.append(f"shape = {json.dumps(shape)}")
        for k in draw(st.lists(st.sampled_from(COMPONENT_KEYS), max_size=5, unique=True)):
            v = draw(st.one_of(VEC, INTS, FLOATS, VALUES)) if k != "bonds" else draw(VALUES | STRS)
            if k == "n":
                v = draw(st.one_of(INTS, st.lists(INTS, min_size=2, max_size=3)))
            lines.append(f"{json.dumps(k)} = {toml_value(v)}")
    for _ in range(draw(st.integers(0, 1))):
        lines.append("[[controller]]")
        lines.append(f"object = {json.dumps(draw(OBJECTS))}")
        if draw(st.booleans()):
            lines.append(f"params = {toml_value(draw(st.dictionaries(STRS, SCALARS, max_size=2)))}")
    return "\n".join(lines) + "\n"


def one_message(e: previs.PrevisError) -> None:
    msg = str(e)
    assert msg and "Traceback" not in msg
    if isinstance(e, previs.SceneFileError):  # every problem, one line each, with file and key
        assert all(p[0] == "fuzz.toml" and p[3] for p in e.problems)


@settings(max_examples=SCENE_CASES, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(scene_texts())
def test_generated_scene_files_load_or_say_what_is_wrong(text):
    before = set(sys.modules)
    try:
        scene = scenefile.loads(text, "fuzz.toml", trust=Trust(audit=True))
        assert scene.build().model.n_atoms >= 0
    except previs.PrevisError as e:
        one_message(e)
    assert not {"timeit", "no_such_mod"} & (set(sys.modules) - before)  # nothing untrusted imported


MODEL_FUZZ = textwrap.dedent(
    f"""
    import math, sys, time
    import numpy as np
    from hypothesis import HealthCheck, given, settings, strategies as st
    import previs

    INTS = st.sampled_from([-(2**70), -(2**63), -1, 0, 1, 2, 3, 2**31, 2**40, 2**63 - 1, 2**63, 2**70])
    NUMS = st.one_of(INTS, st.sampled_from([0.5, -0.0, 1e308, 1e10, math.inf, math.nan]))
    ARR = st.one_of(INTS, NUMS, st.lists(INTS, max_size=4), st.lists(st.lists(NUMS, max_size=3), max_size=3),
                    st.just(None), st.sampled_from(["x", b"y", object]))
    KW = st.fixed_dictionaries({{}}, optional={{
        "velocities": ARR, "bonds": ARR, "desired": ARR, "groups": ARR, "n_groups": st.one_of(INTS, NUMS),
        "collide": st.lists(st.lists(INTS, max_size=3), max_size=2),
        "self_collide": st.dictionaries(INTS, INTS, max_size=2),
        "damping": ARR, "gravity": ARR, "held": ARR, "tau": NUMS,
    }})
    cases = 0

    POS = st.one_of(ARR, st.just([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0]]))
    SETTINGS = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None)

    @settings(max_examples={MODEL_CASES}, **SETTINGS)
    @given(KW, POS, st.one_of(st.none(), INTS))
    def fuzz(kw, positions, threads):
        global cases
        cases += 1
        kw.setdefault("tau", 0.01)
        try:
            m = previs.Model(positions, **kw)
            w = previs.World(m, threads=threads)
            w.step(1)
        except previs.PrevisError as e:
            assert str(e)

    t = time.perf_counter()
    fuzz()
    print(f"ok {{cases}} cases in {{time.perf_counter() - t:.1f}} s")
    """
)


def test_generated_model_arguments_raise_previs_errors_and_never_abort():
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", MODEL_FUZZ], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"exit {r.returncode} (an abort is -6): {r.stdout[-3000:]}{r.stderr[-3000:]}"
    assert r.stdout.startswith(f"ok {MODEL_CASES} cases"), r.stdout
    assert time.perf_counter() - t < 240
