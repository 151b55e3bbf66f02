"""Core types <-> messages (onejoc_ros/nodes/conversions.py): exact round trips, NaN kept, bad input named."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onejoc_ros.mechanics import PartError, load_part, part_from_vertices
from onejoc_ros.nodes import conversions as cv
from onejoc_ros.planning.plan import FenceMotion, Plan, Primitive
from onejoc_ros.stack.description import resolve_config_path

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
maybe_nan = st.one_of(finite, st.just(float("nan")))


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_part_round_trip_keeps_outline_and_center_of_mass():
    part = load_part(resolve_config_path("parts/trapezoid.yaml"))
    msg = cv.part_to_msg(part)
    assert msg.has_center_of_mass and len(msg.vertices) == len(part.vertices)
    back = cv.part_from_msg(msg)
    assert back.name == part.name
    assert back.vertices.tolist() == part.vertices.tolist()
    assert back.center_of_mass.tolist() == part.center_of_mass.tolist()


def test_invalid_part_message_raises_part_error():
    msg = cv.part_to_msg(part_from_vertices([[0, 0], [0.05, 0], [0, 0.03]], name="t"))
    msg.vertices = msg.vertices[:2]
    with pytest.raises(PartError):
        cv.part_from_msg(msg)


@st.composite
def primitives(draw):
    motions = []
    for _ in range(draw(st.integers(0, 5))):
        if draw(st.booleans()):
            motions.append(FenceMotion.move(draw(finite), draw(maybe_nan), draw(st.booleans()), draw(st.text(max_size=8)),
                                            draw(st.one_of(st.just(math.nan), st.floats(0.01, 100.0)))))
        else:
            motions.append(FenceMotion.hold(draw(st.floats(0, 100)), draw(st.text(max_size=8))))
    names = draw(st.lists(st.sampled_from(["theta_plus", "theta_minus", "jog_angle", "tilt"]), unique=True))
    return Primitive(
        type=draw(st.sampled_from(["stable_push", "turn", "jog_in", "catch", "tilt", "push"])),
        parameters={n: draw(finite) for n in names}, motions=tuple(motions),
        edge_before=draw(maybe_nan), edge_after=draw(maybe_nan), radius_before=draw(maybe_nan),
        radius_after=draw(maybe_nan), edges_before=tuple(draw(st.lists(finite, max_size=4))),
        edges_after=tuple(draw(st.lists(finite, max_size=4))), start_time=draw(st.floats(0, 100)),
        duration=draw(st.floats(0, 100)))


@settings(max_examples=60, deadline=None)
@given(st.lists(primitives(), max_size=4), maybe_nan, maybe_nan, st.sampled_from(["sensor_based", "sensorless"]))
def test_plan_round_trip_is_exact(prims, goal_edge, goal_radius, mode):
    plan = Plan(mode=mode, part_name="p", primitives=tuple(prims), goal_edge=goal_edge, goal_radius=goal_radius,
                final_orientations=(0.5, 0.5 + math.pi), period=math.pi, notes=("a note",))
    msg = cv.plan_to_msg(plan)
    assert same(msg.duration, plan.duration)
    back = cv.plan_from_msg(msg)
    assert back.mode == plan.mode and back.part_name == "p" and back.notes == plan.notes
    assert back.final_orientations == plan.final_orientations and back.period == plan.period
    assert same(back.goal_edge, goal_edge) and same(back.goal_radius, goal_radius)
    assert len(back.primitives) == len(plan.primitives)
    for a, b in zip(plan.primitives, back.primitives):
        assert a.type == b.type and dict(a.parameters) == dict(b.parameters)
        assert a.edges_before == b.edges_before and a.edges_after == b.edges_after
        for f in ("edge_before", "edge_after", "radius_before", "radius_after", "start_time", "duration"):
            assert same(getattr(a, f), getattr(b, f)), f
        assert len(a.motions) == len(b.motions)
        for m, n in zip(a.motions, b.motions):
            assert (m.kind, m.carrying, m.label, m.duration) == (n.kind, n.carrying, n.label, n.duration)
            assert same(m.angle, n.angle) and same(m.speed, n.speed) and same(m.acceleration, n.acceleration)
    # the message's visited angles are the moves' targets
    for p, pm in zip(plan.primitives, msg.primitives):
        assert list(pm.fence_angles) == list(p.fence_angles)


def test_primitive_message_with_mismatched_parameters_is_refused():
    msg = cv.primitive_to_msg(Primitive("turn", {"theta_plus": 0.3}, ()))
    msg.parameter_values = [0.3, 0.4]
    with pytest.raises(ValueError, match="parameter names"):
        cv.primitive_from_msg(msg)


@given(st.floats(0, 1e6))
def test_time_round_trip_to_the_nanosecond(t):
    stamp = cv.seconds_to_time(t)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert abs(cv.time_to_seconds(stamp) - t) <= 1e-9 + 1e-15 * t


def test_negative_time_is_refused():
    with pytest.raises(ValueError):
        cv.seconds_to_time(-1.0)


def test_pose_round_trip_and_fence_joint_lookup():
    pose = cv.Pose2D(0.1, 0.02, -1.2, stamp=12.5, part_name="p", confidence=0.9, symmetry=math.pi)
    assert cv.pose_from_msg(cv.pose_to_msg(pose)) == pose
    from sensor_msgs.msg import JointState
    js = JointState(name=["other", "fence"], position=[1.0, 0.25], velocity=[0.0, -0.5])
    assert cv.fence_from_joint_state(js) == (0.25, -0.5)
    assert cv.fence_from_joint_state(JointState(name=["other"], position=[1.0])) is None
