"""execution.plan_requests without ROS: a fake planner client and a fake wall clock (times are arguments).

Each stage of a request (send, accept, result) and its bound, the resends to a planner presumed gone (silence,
doubling; a new server of the action), plan_timeout from the first sending ending them, stale goals canceled.
"""
from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any, Callable

import pytest

from onejoc_ros.execution.core import Log, PlanRequest, PlanResult, Reason
from onejoc_ros.execution.geometry import Pose2D
from onejoc_ros.execution.plan_requests import NEW_SERVER_GRACE, Answer, PlanRequests

EPS = 1e-3


class FakeFuture:
    def __init__(self) -> None:
        self._done, self._value = False, None

    def done(self) -> bool:
        return self._done

    def result(self) -> Any:
        assert self._done, "result() of a future not done"
        return self._value

    def set(self, value: Any) -> None:
        self._done, self._value = True, value


@dataclass(eq=False)
class FakeHandle:
    accepted: bool
    result: FakeFuture | None = None


@dataclass
class Sent:
    request: PlanRequest
    future: FakeFuture
    on_feedback: Callable[[float], None]

    def accept(self) -> FakeHandle:
        handle = FakeHandle(True)
        self.future.set(handle)
        return handle


@dataclass
class FakeClient:
    action: str = "plan_feed"
    ready: bool = True
    count: int = 1
    sent: list[Sent] = field(default_factory=list)
    canceled: list[FakeHandle] = field(default_factory=list)

    def server_is_ready(self) -> bool:
        return self.ready

    def servers(self) -> int:
        return self.count

    def send(self, request: PlanRequest, on_feedback: Callable[[float], None]) -> FakeFuture:
        self.sent.append(Sent(request, FakeFuture(), on_feedback))
        return self.sent[-1].future

    def get_result(self, handle: FakeHandle) -> FakeFuture:
        handle.result = FakeFuture()
        return handle.result

    def cancel(self, handle: FakeHandle) -> None:
        self.canceled.append(handle)


def rig(plan_timeout: float = 30.0, silence: float = 600.0, kind: str = "feed"):
    client = FakeClient("plan_sensorless" if kind != "feed" else "plan_feed")
    plans = PlanRequests({kind: client}, plan_timeout, silence)
    request = PlanRequest(7, kind, start=Pose2D(0.0, 0.1, 0.2) if kind == "feed" else None)
    plans.add(request, 0.0)
    return plans, client


def results(out: list) -> list[PlanResult]:
    return [o for o in out if isinstance(o, PlanResult)]


def warnings(out: list) -> list[str]:
    return [o.text for o in out if isinstance(o, Log) and o.level == "warning"]


def run(plans: PlanRequests, t0: float, t1: float, dt: float = 0.05) -> list:
    """Step the requests from t0 to t1 (inclusive-ish) like the node's 20 Hz wall timer."""
    out, t = [], t0
    while t <= t1 + 1e-9:
        out += plans.step(t)
        t += dt
    return out


def test_sent_accepted_answered_gives_the_plan():
    plans, client = rig()
    assert plans.step(0.0) == [] and len(client.sent) == 1 and client.sent[0].request.id == 7
    handle = client.sent[0].accept()
    assert plans.step(0.5) == [] and handle.result is not None
    plan, part = object(), object()
    handle.result.set(Answer(plan, part))
    [answer] = plans.step(0.6)
    assert (answer.id, answer.plan, answer.part) == (7, plan, part) and not plans and 7 not in plans
    assert plans.step(1.0) == [] and len(client.sent) == 1 and client.canceled == []


@pytest.mark.parametrize("kind", ["feed", "sensorless", "combined"])
def test_rejected_and_failed_answers_carry_their_codes(kind):
    plans, client = rig(kind=kind)
    plans.step(0.0)
    client.sent[0].future.set(FakeHandle(False))
    [answer] = plans.step(0.1)
    assert answer.plan is None and answer.code is Reason.PLANNER_REJECTED
    assert answer.reason == f"the planner rejected the {client.action} goal"

    plans, client = rig(kind=kind)
    plans.step(0.0)
    handle = client.sent[0].accept()
    assert plans.step(0.1) == []
    handle.result.set(Answer(None, reason="no plan reaches edge 3"))
    [answer] = plans.step(0.2)
    assert answer.plan is None and answer.code is Reason.PLAN_FAILED
    assert answer.reason == f"planning failed ({client.action}): no plan reaches edge 3"


def test_each_stage_is_bounded_by_plan_timeout():
    rng = random.Random(13)
    for _ in range(5):
        timeout = rng.uniform(0.5, 40.0)
        start = rng.uniform(0.0, 5.0)
        # no server: unavailable once plan_timeout since the request came is up, not before
        plans, client = rig(timeout)
        client.ready = False
        assert plans.step(timeout - EPS) == []
        [answer] = plans.step(timeout + EPS)
        assert answer.code is Reason.PLANNER_UNAVAILABLE and answer.reason == "no planner: action plan_feed is not served"
        # sent at `start`, never accepted (silence longer than the timeout: no resend)
        plans, client = rig(timeout)
        client.ready = False
        plans.step(start / 2)
        client.ready = True
        plans.step(start)
        assert plans.step(start + timeout - EPS) == []
        [answer] = plans.step(start + timeout + EPS)
        assert answer.code is Reason.PLANNER_REJECTED and answer.reason == "the planner did not accept the plan_feed goal"
        assert len(client.sent) == 1
        # accepted at `start`, no result: the goal is canceled
        plans, client = rig(timeout)
        plans.step(0.0)
        handle = client.sent[0].accept()
        plans.step(start)
        assert plans.step(start + timeout - EPS) == [] and client.canceled == []
        [answer] = plans.step(start + timeout + EPS)
        assert answer.code is Reason.PLANNER_TIMEOUT and client.canceled == [handle]
        assert answer.reason == f"the planner took longer than {timeout:g} s (plan_feed)"


def test_silence_resends_with_doubling_waits():
    rng = random.Random(5)
    for _ in range(4):
        silence = rng.uniform(0.5, 3.0)
        plans, client = rig(plan_timeout=100 * silence, silence=silence)
        out = run(plans, 0.0, 0.0)
        sends = [0.0]
        t, dt = 0.0, 0.01
        while t < 15 * silence + 1:
            t += dt
            out += plans.step(t)
            if len(client.sent) > len(sends):
                sends.append(t)
        waits = [b - a for a, b in zip(sends, sends[1:])]
        assert len(waits) >= 3
        for k, wait in enumerate(waits):          # each resend waits twice as long as the one before
            assert silence * 2 ** k < wait <= silence * 2 ** k + dt + 1e-9
        texts = warnings(out)
        assert len(texts) == len(waits)
        for k, text in enumerate(texts):
            assert text.startswith("the planner did not accept the plan_feed goal for ")
            assert text.endswith(f"(killed or restarted?): sending it again (attempt {k + 2})")
        assert results(out) == [] and all(s.request.id == 7 for s in client.sent)


def test_feedback_keeps_an_accepted_request_alive_and_its_silence_cancels_the_goal():
    plans, client = rig(plan_timeout=100.0, silence=2.0)
    plans.step(0.0)
    handle = client.sent[0].accept()
    plans.step(0.1)
    for t in (1.5, 3.0, 4.5):                      # feedback every 1.5 s: never silent for 2 s
        client.sent[0].on_feedback(t)
        assert plans.step(t + 1.9) == []
    assert len(client.sent) == 1
    out = plans.step(4.5 + 2.0 + EPS)
    [text] = warnings(out)
    assert text.startswith("the planner did not answer or send feedback on the plan_feed goal for 2.0 s")
    assert client.canceled == [handle]             # a planner that was only slow stops working on the old one
    assert len(client.sent) == 2                   # sent again in the same step
    client.sent[0].on_feedback(7.0)                # the old goal's feedback does not count for the new one
    assert warnings(plans.step(4.5 + 2.0 + 4.0 + 2 * EPS)) != []


@pytest.mark.parametrize("counts", [(1, 2), (1, 0, 1), (2, 1, 2)])
def test_a_new_server_makes_the_request_be_sent_again_after_the_grace(counts):
    plans, client = rig(plan_timeout=100.0, silence=50.0)
    client.count = counts[0]
    plans.step(0.0)
    for i, count in enumerate(counts[1:]):
        client.count = count
        assert plans.step(0.1 * (i + 1)) == []
    assert plans.step(NEW_SERVER_GRACE - EPS) == [] and len(client.sent) == 1
    [text] = warnings(plans.step(NEW_SERVER_GRACE + EPS))
    assert text.endswith("and a new planner has come up: sending it again (attempt 2)")
    assert len(client.sent) == 2
    # the server count seen at the resend is the new baseline: no second resend for the same server
    assert warnings(run(plans, NEW_SERVER_GRACE + 0.05, 10.0)) == [] and len(client.sent) == 2


def test_same_server_count_is_not_a_new_server():
    plans, client = rig(plan_timeout=100.0, silence=50.0)
    client.count = 2
    plans.step(0.0)
    assert warnings(run(plans, 0.05, 20.0)) == [] and len(client.sent) == 1


def test_plan_timeout_from_the_first_sending_ends_the_resends():
    rng = random.Random(21)
    for _ in range(4):
        silence = rng.uniform(0.5, 2.0)
        timeout = rng.uniform(2.1, 2.9) * silence   # one resend (after silence) fits, the next (3 silence) not
        plans, client = rig(plan_timeout=timeout, silence=silence)
        out = run(plans, 0.0, 10 * timeout, dt=0.01)
        assert len(client.sent) == 2 and len(warnings(out)) == 1
        [answer] = results(out)
        assert answer.code is Reason.PLANNER_REJECTED       # the last send's acceptance stage timed out
        assert answer.reason == "the planner did not accept the plan_feed goal"
        assert not plans


def test_a_stale_acceptance_is_canceled_and_a_stale_rejection_left():
    plans, client = rig(plan_timeout=100.0, silence=1.0)
    plans.step(0.0)
    plans.step(1.0 + EPS)
    assert len(client.sent) == 2
    old = client.sent[0].accept()                 # the old planner accepted after all
    client.sent[0].on_feedback(1.5)               # its feedback is not the new goal's
    plans.step(1.5)
    assert client.canceled == [old]
    plans.step(3.0 + 2 * EPS)                     # the new send: silent 2 s (doubled) -> third send
    assert len(client.sent) == 3
    client.sent[1].future.set(FakeHandle(False))
    plans.step(3.1)
    assert client.canceled == [old]
    new = client.sent[2].accept()
    plans.step(3.2)
    new.result.set(Answer(plan := object()))
    [answer] = plans.step(3.3)
    assert answer.plan is plan and client.canceled == [old]


def test_cancel_and_clear_forget_requests():
    plans, client = rig()
    plans.step(0.0)
    handle = client.sent[0].accept()
    plans.step(0.1)
    plans.cancel(7)
    assert client.canceled == [handle] and not plans
    handle.result.set(Answer(object()))
    assert plans.step(0.2) == []
    plans.cancel(7)                               # unknown id: nothing
    plans.add(PlanRequest(8, "feed", start=Pose2D(0.0, 0.0, 0.0)), 0.3)
    plans.clear()
    assert not plans and plans.step(100.0) == [] and len(client.sent) == 1


def test_a_request_canceled_before_its_acceptance_has_its_goal_canceled_when_it_comes():
    """The core's CancelPlan (or a new feed goal's clear) while the goal is on its way: the planner must not go on
    working on a plan nobody wants, so the goal is canceled as soon as its acceptance is seen."""
    plans, client = rig()
    plans.step(0.0)
    plans.cancel(7)                               # sent, not yet accepted
    assert not plans and client.canceled == []
    handle = client.sent[0].accept()
    assert plans.step(0.1) == [] and client.canceled == [handle]
    plans.add(PlanRequest(8, "feed", start=Pose2D(0.0, 0.0, 0.0)), 0.2)
    plans.step(0.2)
    accepted = client.sent[1].accept()
    plans.step(0.3)                               # accepted: waiting for the result
    plans.clear()
    assert client.canceled == [handle, accepted] and not plans


def test_bad_arguments_are_named():
    client = FakeClient()
    with pytest.raises(ValueError, match="no planner for requests of kind 'sensorless'"):
        PlanRequests({"feed": client}, 30.0).add(PlanRequest(1, "sensorless"), 0.0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="plan_timeout"):
            PlanRequests({"feed": client}, bad)
        with pytest.raises(ValueError, match="planner_silence"):
            PlanRequests({"feed": client}, 30.0, bad)
