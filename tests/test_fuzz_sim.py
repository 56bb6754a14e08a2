"""Property-based fuzzing of the simulator's inputs (issue 7): random scenes into `reset`,
random scene files into `load_scene`, random arrays into `step`.

Every call ends in success or a ValueError with a one-line message, never another exception
or a hang; after a successful step the world's state is finite. Bounded for the default suite
(derandomized, so CI sees the same examples).
"""

import copy
import functools
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from coopuq.sim import load_scene, parallel_env
from tests.time_limit import time_limit

FUZZ = settings(
    deadline=None,
    derandomize=True,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,  # tmp_path: one file, rewritten per example
    ],
)

# -- scenes from the schema: plausible ones, then mutated with every kind of bad value ---------

BAD_NUMBERS = st.sampled_from(
    [math.inf, -math.inf, math.nan, 1e308, -1e308, 1e-300, 0, -1.0, 10**400, True, "1", "1e3"]
)
BAD_CONTAINERS = st.one_of(
    st.none(),
    st.integers(-3, 5),
    st.text(max_size=3),
    st.dictionaries(st.sampled_from(["x", "start"]), st.integers(0, 3), max_size=2),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.lists(st.integers(0, 9), max_size=3), max_size=3),
)
BAD_VALUES = st.one_of(BAD_NUMBERS, BAD_CONTAINERS, st.floats(allow_nan=True, allow_infinity=True))


@st.composite
def plausible_scenes(draw):
    """Scenes a user could write: right types and ranges (some still overlap or collide)."""
    w, h = draw(st.floats(3.0, 12.0)), draw(st.floats(3.0, 12.0))

    def xy(margin=0.5):
        return [draw(st.floats(margin, w - margin)), draw(st.floats(margin, h - margin))]

    heading = draw(st.floats(-np.pi, np.pi))
    scene = {
        "arena": {"width": w, "height": h},
        "robots": [{"start": [*xy(), heading], "goal": xy()}],
    }
    if draw(st.booleans()):  # a triangle or a box
        corners = [xy(0.0) for _ in range(3)]
        (x, y), (dx, dy) = xy(0.0), (draw(st.floats(0.1, 2.0)), draw(st.floats(0.1, 2.0)))
        box = [[x, y], [min(x + dx, w), y], [min(x + dx, w), min(y + dy, h)], [x, min(y + dy, h)]]
        scene["obstacles"] = [draw(st.sampled_from([corners, box]))]
    peds = []
    for _ in range(draw(st.integers(0, 3))):
        p = {"start": xy()}
        if draw(st.booleans()):
            p["radius"] = draw(st.floats(0.1, 0.5))
        if draw(st.booleans()):
            p["speed"] = draw(st.floats(0.2, 2.5))
        if draw(st.booleans()):
            p["goals"] = [xy() for _ in range(draw(st.integers(1, 2)))]
        peds.append(p)
    if peds or draw(st.booleans()):
        scene["pedestrians"] = peds
    if draw(st.booleans()):
        scene["layout"] = draw(st.text(max_size=5))
    return scene


def _places(node, path=()):
    """Every path into a nested dict/list scene (the root excluded)."""
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for key, value in items:
        yield (*path, key)
        yield from _places(value, (*path, key))


@st.composite
def mutated(draw, scene):
    """The scene with one value replaced by a bad one, one key or item removed, or one added."""
    scene = copy.deepcopy(scene)
    path = draw(st.sampled_from(list(_places(scene))))
    parent = functools.reduce(lambda node, key: node[key], path[:-1], scene)
    action = draw(st.sampled_from(["replace", "replace", "remove", "add"]))
    if action == "replace":
        parent[path[-1]] = draw(BAD_VALUES)
    elif action == "remove":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[draw(st.sampled_from(["speeed", "walls", "goal", "radius"]))] = draw(BAD_VALUES)
    else:
        parent.append(draw(BAD_VALUES))
    return scene


PLAUSIBLE = plausible_scenes()
SCENES = st.one_of(
    PLAUSIBLE,
    PLAUSIBLE.flatmap(mutated),
    PLAUSIBLE.flatmap(mutated).flatmap(mutated),
    BAD_CONTAINERS,
)


def within(seconds: float):
    """Fail an example that runs longer than `seconds` (a hang) instead of stalling the suite."""
    return time_limit(seconds, "the example")


def assert_one_line(err: ValueError) -> None:
    message = str(err)
    assert message and "\n" not in message, repr(message)


def world_is_finite(env) -> bool:
    s = env.world_state()
    arrays = [s["robots"]["pose"], s["robots"]["velocity"]]
    arrays += [s["humans"]["position"], s["humans"]["velocity"], s["lidar"]["ranges"]]
    return all(np.all(np.isfinite(a)) for a in arrays)


@functools.cache
def one_robot_env():
    return parallel_env("test", num_robots=1)


@settings(FUZZ, max_examples=150)
@given(scene=SCENES)
def test_random_scenes_reset_or_are_refused_in_one_line(scene):
    env = one_robot_env()
    try:
        with within(10):
            env.reset(seed=0, options={"scene": scene})
    except ValueError as err:
        assert_one_line(err)
        return
    with within(10):
        for _ in range(3):  # the episode also runs: nothing in the scene fails later
            if not env.agents:
                break
            env.step({a: np.array([1.0, 0.5]) for a in env.agents})
    assert world_is_finite(env)


SCENE_TEXT = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200).map(str.encode),
    st.builds(
        lambda head, cut: head[:cut],
        st.just(b"arena: {width: 10, height: 10}\nrobots: [{start: [1, 1, 0], goal: [9, 9]}]\n"),
        st.integers(0, 80),
    ),
)


@settings(FUZZ, max_examples=200)
@given(content=SCENE_TEXT)
def test_random_scene_files_load_or_are_refused_in_one_line_naming_the_file(tmp_path, content):
    path = tmp_path / "scene.yaml"
    path.write_bytes(content)
    try:
        with within(10):
            load_scene(path)
    except ValueError as err:
        assert_one_line(err)
        assert str(err).startswith(f"{path}: ")


# -- actions -------------------------------------------------------------------------------

ELEMENTS = {
    "f": st.floats(allow_nan=True, allow_infinity=True, width=64),
    "c": st.complex_numbers(allow_nan=True, allow_infinity=True),
}
SHAPES = st.sampled_from([(2,), (2,), (2,), (), (0,), (1,), (3,), (1, 2), (2, 1), (2, 2)])
DTYPES = st.one_of(
    hnp.floating_dtypes(),
    hnp.integer_dtypes(),
    hnp.unsigned_integer_dtypes(),
    hnp.complex_number_dtypes(),
    hnp.boolean_dtypes(),
    hnp.unicode_string_dtypes(max_len=3),
)
ARRAYS = DTYPES.flatmap(lambda dtype: hnp.arrays(dtype, SHAPES))
HUGE = st.sampled_from([1.7e308, -1.7e308, 1e308, 3e38, -5e-324, 0.0])
ACTIONS = st.one_of(
    ARRAYS,
    ARRAYS,
    hnp.arrays(np.float64, (2,), elements=st.one_of(HUGE, ELEMENTS["f"])),
    st.lists(st.one_of(HUGE, ELEMENTS["f"], st.integers(), st.booleans()), max_size=3),
    st.lists(st.one_of(st.none(), st.text(max_size=2), HUGE), min_size=2, max_size=2).map(
        lambda v: np.array(v, dtype=object)
    ),
    st.lists(st.lists(HUGE, max_size=2), max_size=2),  # ragged sometimes
    st.one_of(st.none(), st.text(max_size=3), ELEMENTS["c"], st.dictionaries(st.text(), HUGE)),
)


@functools.cache
def three_robot_env():
    return parallel_env("test", num_pedestrians=[5, 5])


@settings(FUZZ, max_examples=300)
@given(actions=st.lists(ACTIONS, min_size=3, max_size=3))
def test_random_actions_step_or_are_refused_in_one_line(actions):
    env = three_robot_env()
    if env.world is None or not env.agents:
        env.reset(seed=0)
    before = env.world_state()["step"]
    try:
        with within(10):
            env.step(dict(zip(env.agents, actions, strict=False)))
    except ValueError as err:
        assert_one_line(err)
        assert env.world_state()["step"] == before  # refused before anything moved
        return
    assert env.world_state()["step"] == before + 1
    assert world_is_finite(env)
    speeds = np.hypot(*env.world_state()["robots"]["velocity"].T)
    assert np.all(speeds <= env.config.robot.max_speed + 1e-9)


def test_the_fuzzers_reach_both_outcomes():
    """A fuzzer whose every example is refused (or accepted) tests one branch only."""
    outcomes = {"scene ok": 0, "scene refused": 0, "step ok": 0, "step refused": 0}

    @settings(FUZZ, max_examples=60)
    @given(scene=SCENES, actions=st.lists(ACTIONS, min_size=3, max_size=3))
    def count(scene, actions):
        try:
            one_robot_env().reset(seed=0, options={"scene": scene})
            outcomes["scene ok"] += 1
        except ValueError:
            outcomes["scene refused"] += 1
        env = three_robot_env()
        if env.world is None or not env.agents:
            env.reset(seed=0)
        try:
            env.step(dict(zip(env.agents, actions, strict=False)))
            outcomes["step ok"] += 1
        except ValueError:
            outcomes["step refused"] += 1

    count()
    assert min(outcomes.values()) >= 3, outcomes
