"""The router's websocket server: openpi's protocol on the robot side, one upstream per
policy behind it.

A robot connection gets the router's own metadata frame (never a server's, which may name
its model), then each binary request frame is forwarded to the server of the policy the
campaign's running trial is scheduled for (`rollouts.current_trial`, from the `start` events
the operator session or console writes); the robot gets back only the reply's `actions`
(`upstream.py`: no server's keys or timings, faults in neutral words). With no
running trial, or for a trial whose server already failed, the robot gets a text frame —
openpi's way of sending an error, which its client raises — and the connection stays open,
so the robot loop can try again once the operator has started the next trial. The same
holds for a frame the router cannot read (not msgpack, not a map): it is answered with an
error frame and never forwarded, so a robot's garbage cannot fail the running trial.
`gate.py` decides who may connect (the API key), how many at once, and which connection
drives a trial. With a protocol `safety:` block, every action chunk goes through the limits
before the robot sees it, and while the robot is stopped (an `estop` event, from any
process) nothing is forwarded (`guard.py`, docs/safety.md).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from evo0_eval.errors import UserError
from evo0_eval.policies import wire
from evo0_eval.router.gate import LIMITS, Gate, RouterLimits, TrialOwners, serve_options
from evo0_eval.router.guard import Guard, SafetyLog, read_actions
from evo0_eval.router.identity import STOPPED, RouterIdentity
from evo0_eval.router.prompt import Prompts, with_prompt
from evo0_eval.router.rig import NO_FRAME, is_rig_request
from evo0_eval.router.stats import RouteLog
from evo0_eval.router.upstream import CHANGED, RouteFault, Upstream
from evo0_eval.store.reads import route_events
from evo0_eval.store.reads import safety as safety_reads
from evo0_eval.store.writes import lookups, rollouts

if TYPE_CHECKING:  # websockets is imported where the server is made
    from websockets.sync.server import Server

METADATA_NAME = "evo0-eval-router"


@dataclass(frozen=True)
class Running:
    """What the router needs of the running trial (the policy stays on this side)."""

    id: int
    policy: str
    prompt: str | None = None  # the cell's instruction, when the protocol changes any


class TrialWatch:
    """The campaign's running trial for one connection, re-read only when the campaign got a
    new event (one indexed lookup per call otherwise)."""

    def __init__(self, session, campaign_id: int, prompts: Prompts | None = None):
        self.s = session
        self.campaign_id = campaign_id
        self.prompts = prompts
        self._top = -1
        self._running: Running | None = None
        self.stop: safety_reads.Stop | None = None  # the robot's stop in force (an estop)

    def current(self) -> Running | None:
        top = route_events.last_event_id(self.s, self.campaign_id)
        if top != self._top:
            self.s.rollback()  # drop cached rows: a trial's status may have changed
            trial = rollouts.current_trial(self.s, self.campaign_id)
            self._running = (
                Running(trial.id, trial.policy, self._prompt(trial)) if trial is not None else None
            )
            self.stop = safety_reads.stop_in_force(self.s, self.campaign_id)
            self._top = top
            self.s.rollback()  # release the read; the lookup above reuses one connection
        return self._running

    def _prompt(self, trial) -> str | None:
        if self.prompts is None:
            return None
        return self.prompts.of(trial.task, trial.condition, trial.level)


def check_bindings(policies: list[str], bindings: Mapping[str, str]) -> dict[str, str]:
    """Every policy of the campaign bound to a valid server URI, and nothing else: a trial
    of an unbound policy could not be routed, and would only fail at the robot."""
    from evo0_eval.suggest import did_you_mean

    for pid in bindings:
        if pid not in policies:
            raise UserError(
                f"the campaign has no policy {pid!r}{did_you_mean(pid, policies)}; "
                f"its policies: {', '.join(policies)}",
                location="--policy",
            )
    missing = [pid for pid in policies if pid not in bindings]
    if missing:
        raise UserError(
            f"no server for {', '.join(missing)}: every policy of the campaign needs "
            f"--policy ID=ws://HOST:PORT",
            location="--policy",
        )
    for uri in bindings.values():
        Upstream.from_uri(uri)  # a bad URI or option is a UserError now, not at the robot
    return dict(bindings)


class Router:
    """Routes robot connections for one campaign. `bindings` maps each policy id of the
    campaign to its server URI (`ws://HOST:PORT[#option=value&...]`, as for `run`); with
    `api_key`, a robot's handshake must carry it (openpi's `Authorization: Api-Key KEY`)."""

    def __init__(
        self,
        store,
        campaign_id: int,
        bindings: Mapping[str, str],
        *,
        max_frame_mb: float = 16.0,
        flush_every: int = 50,
        log: Callable[[str], None] | None = None,
        api_key: str | None = None,
        limits: RouterLimits = LIMITS,
        record=None,  # episodes.RecordSettings: keep each trial's episode (router.recording)
    ):
        self.store = store
        self.campaign_id = campaign_id
        with store.session() as s:
            protocol = lookups.campaign_protocol(lookups.get_campaign(s, campaign_id))
        self.bindings = check_bindings(protocol.policies.all, bindings)
        self.prompts = Prompts(protocol)  # a level's `instruction:` goes out as the prompt
        self.last_frame: bytes | None = None  # the robot's newest readable one (check --rig)
        self.max_frame_bytes = int(max_frame_mb * 2**20)
        self.say = log or (lambda text: None)
        self.identity = RouterIdentity(store, campaign_id, self.bindings)  # router.identity
        self.routes = RouteLog(store, campaign_id, every=flush_every)
        self.safety = protocol.safety  # the protocol's limits (router/guard.py), None: none
        self.safety_log = SafetyLog(store, campaign_id, every=flush_every)
        self.metadata = {"server": METADATA_NAME, "campaign": campaign_id}
        self.limits = limits
        self.gate = Gate(api_key, limits.max_connections)
        self.owners = TrialOwners()
        self._server: Server | None = None
        self._metadata_frame = wire.packb(self.metadata)
        self.recorder = None
        if record is not None:
            from evo0_eval.router.recording import RouterRecorder, trial_identity

            self.recorder = RouterRecorder(record, trial_identity(store, campaign_id), self.say)

    # -- lifecycle ------------------------------------------------------------------

    def listen(self, host: str, port: int) -> int:
        """Bind (port 0: any free one) and return the port; `serve_forever` then serves."""
        from websockets.sync.server import serve

        self._server = serve(
            self._handle,
            host,
            port,
            max_size=self.max_frame_bytes,
            compression=None,
            process_request=self.gate.check,
            **serve_options(self.limits),
        )
        self.gate.cap(self._server)
        return self._server.socket.getsockname()[1]

    def serve_forever(self) -> None:
        self._server.serve_forever()  # type: ignore[union-attr]  # after listen(), as documented

    def start(self, host: str = "127.0.0.1", port: int = 0) -> int:
        """Listen and serve in a background thread (tests, benches); returns the port."""
        bound = self.listen(host, port)
        threading.Thread(target=self.serve_forever, daemon=True, name="evo0-router").start()
        return bound

    def shutdown(self) -> None:
        if self._server is not None:
            self._server.shutdown()
        if self.recorder is not None:
            self.recorder.close()  # the last trial's episode is kept
        self.routes.flush_all()
        self.safety_log.flush_all()

    # -- one robot connection -------------------------------------------------------

    def _handle(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        if is_rig_request(ws):  # `check --rig ws://...`: the newest frame, then close
            ws.send(self.last_frame or NO_FRAME)
            return
        conn = _Connection(self)
        try:
            ws.send(self._metadata_frame)
            for frame in ws:
                ws.send(conn.route(frame))
                conn.settle()
        except ConnectionClosed:
            pass
        finally:
            conn.close()


class _Connection:
    """Per robot connection: its DB session, trial watch and one upstream per policy."""

    def __init__(self, router: Router):
        self.r = router
        self._session_cm = router.store.session()
        self.watch = TrialWatch(self._session_cm.__enter__(), router.campaign_id, router.prompts)
        self.upstreams: dict[str, Upstream] = {}
        self.last: int | None = None
        self.due: int | None = None  # trial whose record is stored after this reply
        self.guard = Guard(router.safety, router.safety_log, self._stop, router.say)

    def route(self, frame: bytes | str) -> bytes | str:
        """The reply frame for one request frame: the server's reply or an error text."""
        if self.r.identity.stopped:
            return STOPPED
        if isinstance(frame, str):
            return "the router expects binary msgpack request frames (openpi's client sends them)"
        unreadable = _unreadable(frame)
        if unreadable:
            return (
                f"the router cannot read this request frame ({unreadable}); it was not "
                "forwarded, and the running trial goes on"
            )
        self.r.last_frame = frame  # as the robot sent it (no prompt set): `check --rig`
        try:
            running = self.watch.current()
        except Exception as exc:  # noqa: BLE001 - e.g. the DB busy past its timeout: say so, keep serving
            self.watch.s.rollback()
            line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return (
                f"the router cannot read campaign {self.r.campaign_id}'s database now: {line[:200]}"
            )
        held = self.guard.stopped(self.watch.stop)
        if held is not None:  # stopped: nothing is forwarded until the operator resumes
            return held
        if running is None:
            return (
                f"no trial is running in campaign {self.r.campaign_id}: start the next "
                "trial in the operator session, then call again"
            )
        if not self.r.owners.claim(running.id, self):
            return (
                f"trial {running.id} is driven by another robot connection: the router "
                "serves one connection per trial; close the other, then call again"
            )
        if running.id != self.last:
            self.r.routes.flush(self.last)
            self.r.safety_log.flush(self.last)
            self.guard.new_trial()
            if self.last is not None:
                self.r.owners.release(self, self.last)
            self.last = running.id
            self.r.say(f"trial {running.id}: routing")
        failed = self.r.routes.failed(running.id)
        if failed:
            return (
                f"trial {running.id} already failed ({failed}); the operator session "
                "marks it invalid, then start the next trial"
            )
        return self._forward(running, frame)

    def _forward(self, running: Running, frame: bytes) -> bytes | str:
        """One call to the running trial's policy server: its reply through the safety
        limits (guard.py) when the protocol has them, its fault as a neutral error text."""
        start = time.perf_counter()
        if running.prompt is not None:
            frame = with_prompt(frame, running.prompt)
        upstream = self._upstream(running.policy)
        try:
            if self.guard.active:  # the limits judge NaN and shapes: a hold, not a fault
                chunk = upstream.exchange(frame, read_actions)
            else:
                reply = upstream.forward(frame)
        except RouteFault as fault:
            self.r.routes.fault(running.id, fault.reason, fault.detail)
            self.r.say(f"trial {running.id}: {fault.reason}")
            if fault.reason == CHANGED:
                self.r.identity.stop(fault.detail, self.r.say)
            return (
                f"the policy server failed during trial {running.id}: {fault.reason}; "
                "the operator session marks it invalid"
            )
        if self.r.routes.call(running.id, (time.perf_counter() - start) * 1000.0):
            self.due = running.id
        out = self.guard.reply(running.id, chunk) if self.guard.active else reply
        if self.r.recorder is not None:  # queued as sent: the worker decodes and encodes
            self.r.recorder.observe(running.id, frame, out)
        return out

    def settle(self) -> None:
        """After a reply went out: store the trial's record if it is due."""
        if self.due is not None:
            self.due, trial_id = None, self.due
            self.r.routes.flush(trial_id)
        if self.r.identity.stopped:  # the robot has its error reply: now shut down
            self.r.identity.shut(self.r.shutdown)
        self.guard.settle()

    def _stop(self, reason: str, detail: str) -> None:
        """A safety stop this connection found, stored through the service."""
        from evo0_eval.service import safety

        safety.estop(self.r.store, self.r.campaign_id, reason, "router", "router", detail)

    def _upstream(self, policy: str) -> Upstream:
        if policy not in self.upstreams:
            up = Upstream.from_uri(self.r.bindings[policy])
            self.upstreams[policy] = self.r.identity.attach(up, policy)
        return self.upstreams[policy]

    def close(self) -> None:
        self.r.owners.release(self)
        self.r.routes.flush(self.last)
        self.r.safety_log.flush(self.last)
        for up in self.upstreams.values():
            up.close()
        self._session_cm.__exit__(None, None, None)


def _unreadable(frame: bytes) -> str:
    """Why a robot's request frame cannot be an openpi observation ('' when it can): it must
    decode as openpi's msgpack and be a map. Checked before forwarding, since a server that
    chokes on it would fail the running trial for the robot's mistake."""
    try:
        obs = wire.unpackb(frame)
    except wire.WireError as exc:
        return str(exc).splitlines()[0][:200] if str(exc) else "malformed msgpack"
    if not isinstance(obs, dict):
        return f"a {type(obs).__name__}, not a map of observation keys"
    return ""
