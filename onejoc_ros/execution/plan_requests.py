"""The feed core's plan requests on their way through a planner's action: the decisions, without ROS.

:class:`FeedCore` asks for plans through :class:`PlanRequest` outputs and takes the answers as
:class:`PlanResult` events. :class:`PlanRequests` carries each request through an action client, the way
``fence/`` keeps the controller and supervisor apart from their node: requests (:meth:`PlanRequests.add`,
:meth:`~PlanRequests.cancel`) and the wall clock (:meth:`~PlanRequests.step`) in, results and log lines out.
The client side is a small protocol (:class:`PlannerClient`), an rclpy ``ActionClient`` in ``executor_node``,
fakes in ``test/test_plan_requests.py``.

Each request goes through three stages, each bounded by ``plan_timeout`` of wall time: *send* (when the action's
server is ready; else ``planner_unavailable``), *accept* (a rejection or no answer: ``planner_rejected``),
*result* (a failed plan: ``plan_failed``; no answer: the goal is canceled, ``planner_timeout``). A planner that
is silent on a request (no acceptance, no feedback) for ``planner_silence`` s, or for ``new_server_grace`` s once
a new server of its action has come up since it was sent, is presumed gone (killed, restarted): the request is
sent again, to whichever planner serves the action then, each resend waiting twice as long as the one before,
and only within ``plan_timeout`` of its first sending (after that silence is a timeout). The goal left behind is
canceled: at once when it was accepted, when its acceptance comes when it was not yet (docs/stack.md, "Faults on
the stack").
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol

from onejoc_ros.execution.core import Log, PlanRequest, PlanResult, Reason
from onejoc_ros.mechanics import Part
from onejoc_ros.planning.plan import Plan

PLANNER_SILENCE = 10.0    # s (wall) default of planner_silence_timeout
NEW_SERVER_GRACE = 1.0    # s (wall) of silence on a request after which a new planner's arrival makes it be sent again


class Pending(Protocol):
    """A future-like answer of the client (rclpy's ``Future``): ``done()``, then ``result()``."""

    def done(self) -> bool: ...

    def result(self) -> Any: ...


class GoalHandle(Protocol):
    """What a send's future gives: whether the planner accepted the goal (rclpy's ``ClientGoalHandle``)."""

    accepted: bool


@dataclass(frozen=True)
class Answer:
    """The planner's result for a goal: ``plan`` (and the part it was made for, None: the configured one), or
    ``plan`` None and the planner's ``reason``."""

    plan: Plan | None
    part: Part | None = None
    reason: str = ""


class PlannerClient(Protocol):
    """One planner action's client side."""

    action: str                          # the action's name, for the log and the reasons ("plan_feed")

    def server_is_ready(self) -> bool: ...

    def servers(self) -> int:
        """How many servers of the action there are (a killed one may still be counted for a while)."""

    def send(self, request: PlanRequest, on_feedback: Callable[[float], None]) -> Pending:
        """Send the request's goal; the future gives a :class:`GoalHandle`. ``on_feedback(wall)`` is to be called
        with the wall time of each feedback the planner sends on it."""

    def get_result(self, handle: GoalHandle) -> Pending:
        """Ask for an accepted goal's result; the future gives an :class:`Answer`."""

    def cancel(self, handle: GoalHandle) -> None: ...


@dataclass
class _Pending:
    """A request on its way: send, accept, result; each stage bounded."""

    request: PlanRequest
    since: float                     # wall time the current stage started
    sent: Pending | None = None      # the send's future
    handle: GoalHandle | None = None
    result: Pending | None = None    # the result's future
    first: float = math.nan          # wall time it was first sent (the resends are bounded by plan_timeout from it)
    heard: float = math.nan          # wall time of the planner's last sign of life for it (accept, feedback)
    sends: int = 0
    servers: int = 0                 # the fewest servers of its action seen since it was sent


class PlanRequests:
    """The plan requests outstanding: ``clients`` by request kind ("feed", "sensorless", "combined")."""

    def __init__(self, clients: Mapping[str, PlannerClient], plan_timeout: float,
                 planner_silence: float = PLANNER_SILENCE, new_server_grace: float = NEW_SERVER_GRACE) -> None:
        for name, value in (("plan_timeout", plan_timeout), ("planner_silence", planner_silence),
                            ("new_server_grace", new_server_grace)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PlanRequests: {name} must be a positive number of seconds, got {value}")
        self.clients = clients
        self.plan_timeout = plan_timeout
        self.planner_silence = planner_silence
        self.new_server_grace = new_server_grace
        self._pending: dict[int, _Pending] = {}
        self._stale: list[tuple[PlannerClient, Pending]] = []   # sends dropped before their acceptance came

    def __bool__(self) -> bool:
        return bool(self._pending)

    def __contains__(self, request_id: int) -> bool:
        return request_id in self._pending

    def add(self, request: PlanRequest, wall: float) -> None:
        """A new request (the core's output); sent at the next :meth:`step`. Bad kind: ValueError."""
        if request.kind not in self.clients:
            raise ValueError(f"PlanRequests: no planner for requests of kind {request.kind!r} "
                             f"(known: {', '.join(self.clients)})")
        self._pending[request.id] = _Pending(request, wall)

    def cancel(self, request_id: int) -> None:
        """The core does not want the request any more: forget it and cancel its goal, now if it was accepted,
        when its acceptance comes if it was sent and not yet answered (the planner stops working on it)."""
        p = self._pending.pop(request_id, None)
        if p is None:
            return
        if p.handle is not None:
            self.clients[p.request.kind].cancel(p.handle)
        elif p.sent is not None:
            self._stale.append((self.clients[p.request.kind], p.sent))

    def clear(self) -> None:
        """Forget every request, canceling their goals as :meth:`cancel` does (a new feed goal starts)."""
        for request_id in list(self._pending):
            self.cancel(request_id)

    def step(self, wall: float) -> list[PlanResult | Log]:
        """Move each request on at wall time ``wall``: the answers for the core and the warnings to log."""
        out: list[PlanResult | Log] = []
        self._cancel_stale()
        for pid, p in list(self._pending.items()):
            client = self.clients[p.request.kind]
            what = client.action
            fail = lambda reason, code: PlanResult(pid, None, reason=reason, code=code)  # noqa: E731
            answer: PlanResult | None = None
            waiting = p.sent is not None and ((p.handle is None and not p.sent.done())
                                              or (p.result is not None and not p.result.done()))
            if waiting and self._presumed_gone(p, client, wall, out):
                p.since = wall
            late = wall - p.since > self.plan_timeout
            if p.sent is None:
                if client.server_is_ready():
                    self._send(p, client, wall)
                elif late:
                    answer = fail(f"no planner: action {what} is not served", Reason.PLANNER_UNAVAILABLE)
            elif p.handle is None:
                if p.sent.done():
                    p.handle, p.since, p.heard = p.sent.result(), wall, wall
                    if p.handle.accepted:
                        p.result = client.get_result(p.handle)
                    else:
                        answer = fail(f"the planner rejected the {what} goal", Reason.PLANNER_REJECTED)
                elif late:
                    answer = fail(f"the planner did not accept the {what} goal", Reason.PLANNER_REJECTED)
            elif p.result is not None and p.result.done():
                res: Answer = p.result.result()
                answer = (PlanResult(pid, res.plan, res.part) if res.plan is not None
                          else fail(f"planning failed ({what}): {res.reason}", Reason.PLAN_FAILED))
            elif late:
                client.cancel(p.handle)
                answer = fail(f"the planner took longer than {self.plan_timeout:g} s ({what})",
                              Reason.PLANNER_TIMEOUT)
            if answer is not None:
                del self._pending[pid]
                out.append(answer)
        return out

    def _send(self, p: _Pending, client: PlannerClient, wall: float) -> None:
        def heard(at: float) -> None:
            if p.sent is sent:
                p.heard = at
        sent = client.send(p.request, heard)
        p.sent, p.since, p.heard, p.handle, p.result = sent, wall, wall, None, None
        p.servers = client.servers()
        p.sends += 1
        if not math.isfinite(p.first):
            p.first = wall

    def _presumed_gone(self, p: _Pending, client: PlannerClient, wall: float, out: list[PlanResult | Log]) -> bool:
        """Whether the planner has been silent on ``p`` for planner_silence (doubling with each send), or for
        new_server_grace while a new server of its action has come up since it was sent (a planner started
        again): then the request is dropped on the old planner, to be sent again. False when plan_timeout since
        its first sending is up: that is a timeout."""
        if wall - p.first > self.plan_timeout:
            return False
        servers = client.servers()
        p.servers = min(p.servers, servers)
        silent = wall - p.heard
        appeared = servers > p.servers and silent > self.new_server_grace
        # each resend waits twice as long: a planner that is only slow (a loaded machine) is not flooded
        if not appeared and silent <= self.planner_silence * 2 ** (p.sends - 1):
            return False
        stage = "accept" if p.handle is None else "answer or send feedback on"
        out.append(Log("warning", f"the planner did not {stage} the {client.action} goal for {silent:.1f} s "
                       + ("and a new planner has come up" if appeared else "(killed or restarted?)")
                       + f": sending it again (attempt {p.sends + 1})"))
        if p.handle is not None:
            client.cancel(p.handle)           # a planner that was only slow stops working on the old one
        elif p.sent is not None:
            self._stale.append((client, p.sent))   # accepted after all: not wanted any more
        p.sent = p.handle = p.result = None
        return True

    def _cancel_stale(self) -> None:
        """Cancel the goals of dropped sends whose acceptance has come since."""
        keep = []
        for client, sent in self._stale:
            if not sent.done():
                keep.append((client, sent))
            elif sent.result() is not None and sent.result().accepted:
                client.cancel(sent.result())
        self._stale = keep
