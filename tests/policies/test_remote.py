"""RemotePolicy against an openpi-style websocket server run inside the tests."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from wsserver import DIE, PolicyServer

from evo0_eval.errors import UserError
from evo0_eval.policies import wire
from evo0_eval.policies.base import Observation, PolicyError
from evo0_eval.policies.registry import make_policy
from evo0_eval.policies.remote import RemotePolicy, fit_image

FAST = {"backoff_s": 0.01, "timeout_s": 5.0, "connect_timeout_s": 2.0}


def chunk_responder(horizon=10, dim=5):
    """Row r of the chunk for query n is n*100 + r in every column: easy to trace."""

    def respond(request, n):
        rows = n * 100 + np.arange(horizon, dtype=np.float32)[:, None]
        return {"actions": np.repeat(rows, dim, axis=1), "server_timing": {"infer_ms": 1.0}}

    return respond


@pytest.fixture
def server():
    with PolicyServer(chunk_responder(), metadata={"action_horizon": 10}) as srv:
        yield srv


def test_check_reads_metadata(server):
    policy = RemotePolicy.from_uri(server.uri, **FAST)
    assert policy.check() == {"action_horizon": 10}
    policy.close()


def test_request_uses_the_droid_layout(server, observation):
    policy = RemotePolicy.from_uri(server.uri, **FAST)
    policy.reset("can_shelf", observation.instruction)
    policy.act(observation)
    (request,) = server.requests
    assert sorted(request) == sorted(
        [
            "observation/exterior_image_1_left",
            "observation/wrist_image_left",
            "observation/joint_position",
            "observation/gripper_position",
            "prompt",
        ]
    )
    for key in ("observation/exterior_image_1_left", "observation/wrist_image_left"):
        assert request[key].shape == (224, 224, 3) and request[key].dtype == np.uint8
    np.testing.assert_array_equal(
        request["observation/wrist_image_left"], observation.images["wrist"]
    )
    np.testing.assert_allclose(request["observation/joint_position"], observation.state[:7])
    np.testing.assert_allclose(request["observation/gripper_position"], observation.state[7:])
    assert request["prompt"] == "put the can on the shelf"
    policy.close()


def test_observation_keys_are_configurable(server, observation):
    policy = RemotePolicy.from_uri(
        server.uri,
        image_keys="base=observation/image",
        joint_key="observation/state",
        gripper_key="",
        prompt_key="task",
        image_size="64",
        **FAST,
    )
    policy.act(observation)
    request = server.requests[0]
    assert sorted(request) == ["observation/image", "observation/state", "task"]
    assert request["observation/image"].shape == (64, 64, 3)
    policy.close()


@pytest.mark.parametrize(
    "replan, horizon, expected_queries", [(4, 10, 3), (None, 10, 1), (12, 10, 1), (1, 10, 10)]
)
def test_chunks_run_open_loop_then_requery(observation, replan, horizon, expected_queries):
    with PolicyServer(chunk_responder(horizon=horizon)) as srv:
        policy = RemotePolicy.from_uri(srv.uri, replan_steps=replan, **FAST)
        policy.reset("t", "i")
        rows = [policy.act(observation)[0] for _ in range(10)]
        assert len(srv.requests) == expected_queries
        steps = min(replan or horizon, horizon)
        assert rows == [(k // steps) * 100 + k % steps for k in range(10)]
        assert len(policy.latencies_ms) == expected_queries
        assert len(policy.server_timings) == expected_queries
        summary = policy.latency_summary()
        assert (
            summary["policy_calls"] == expected_queries
            and summary["latency_p95_ms"] >= summary["latency_p50_ms"]
        )
        policy.close()


def test_reset_drops_the_buffered_chunk_and_the_trial_latencies(server, observation):
    policy = RemotePolicy.from_uri(server.uri, replan_steps=5, **FAST)
    policy.act(observation)
    policy.reset("t", "i")
    assert policy.latencies_ms == []
    assert policy.act(observation)[0] == 100  # a fresh query, not row 1 of the old chunk
    assert len(server.requests) == 2 and len(policy.all_latencies_ms) == 2
    policy.close()


@pytest.mark.slow
def test_server_dying_mid_session_invalidates_then_retries_are_bounded(observation, monkeypatch):
    from evo0_eval.policies import remote

    pauses = []
    monkeypatch.setattr(remote, "_pause", pauses.append)  # count the backoff, don't time it
    with PolicyServer(lambda req, n: DIE if n == 1 else chunk_responder()(req, n)) as srv:
        policy = RemotePolicy.from_uri(srv.uri, replan_steps=1, retries=3, backoff_s=0.05)
        policy.act(observation)
        with pytest.raises(PolicyError, match="dropped the connection"):
            policy.act(observation)
        with pytest.raises(PolicyError, match=r"cannot reach .*connection refused \(3 tries\)"):
            policy.act(observation)
        assert pauses == [0.05, 0.1]  # backoff doubles, and there is no pause after the last try
        policy.close()


def test_unreachable_server_is_a_policy_error(observation):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    policy = RemotePolicy.from_uri(f"ws://127.0.0.1:{port}", retries=2, backoff_s=0.01)
    with pytest.raises(PolicyError, match=r"connection refused \(2 tries\)"):
        policy.check()
    with pytest.raises(PolicyError):
        policy.act(observation)


def test_slow_server_times_out(observation):
    release = threading.Event()

    def slow(request, n):
        release.wait(10)  # answers only after the client has given up
        return chunk_responder()(request, n)

    with PolicyServer(slow) as srv:
        policy = RemotePolicy.from_uri(srv.uri, timeout_s=0.2)
        with pytest.raises(PolicyError, match=r"did not answer within 0.2 s"):
            policy.act(observation)
        release.set()
        assert policy.latencies_ms == []  # a timeout is not a latency sample
        policy.close()


def test_a_trial_may_spend_only_recv_timeout_s_receiving(observation):
    release = threading.Event()

    def slow_second(request, n):
        if n >= 1:
            release.wait(10)
        return chunk_responder()(request, n)

    with PolicyServer(slow_second) as srv:
        policy = RemotePolicy.from_uri(srv.uri + "#recv_timeout_s=0.3", replan_steps=1, timeout_s=5)
        policy.reset("t", "i")
        policy.act(observation)  # the first reply is prompt
        with pytest.raises(PolicyError, match=r"spent its recv_timeout_s=0.3 s"):
            policy.act(observation)  # the budget, not the 5 s per-reply timeout, ends it
        release.set()
        with pytest.raises(PolicyError, match="recv_timeout_s"):
            policy.act(observation)  # still spent within this trial
        policy.close()


def oversize(mb: float):
    return {"actions": np.zeros((int(mb * 2**20) // 8 // 5 + 1, 5))}


def test_an_oversize_reply_is_an_invalid_trial_not_a_memory_blow_up(observation):
    with PolicyServer(lambda req, n: oversize(1.0)) as srv:
        policy = RemotePolicy.from_uri(srv.uri + "#max_frame_mb=0.5", **FAST)
        with pytest.raises(
            PolicyError,
            match=r"a reply in a frame over max_frame_mb=0.5 "
            r"\(raise it in the URI: #max_frame_mb=...\)",
        ):
            policy.act(observation)
        policy.close()
    with PolicyServer(lambda req, n: oversize(1.0)) as srv:  # the same reply fits a larger limit
        policy = RemotePolicy.from_uri(srv.uri + "#max_frame_mb=2", **FAST)
        assert policy.act(observation).shape == (5,)
        policy.close()


def test_the_default_frame_limit_takes_two_images_and_a_chunk_but_not_a_flood(observation):
    opts = RemotePolicy.from_uri("ws://h:1").options
    two_images = 2 * 224 * 224 * 3
    assert two_images * 4 < opts.max_frame_bytes < 64 * 2**20
    with PolicyServer(lambda req, n: oversize(opts.max_frame_mb + 1)) as srv:
        policy = RemotePolicy.from_uri(srv.uri, **FAST)
        with pytest.raises(PolicyError, match="max_frame_mb=16"):
            policy.act(observation)
        policy.close()


def test_oversize_metadata_is_reported_as_such():
    with PolicyServer(chunk_responder(), metadata={"blob": b"x" * (2**20)}) as srv:
        policy = RemotePolicy.from_uri(srv.uri + "#max_frame_mb=0.5", **FAST)
        with pytest.raises(PolicyError, match="its metadata in a frame over max_frame_mb=0.5"):
            policy.check()


def test_text_frame_is_a_server_error(observation):
    trace = 'Traceback (most recent call last):\n  File "serve.py", line 3\nValueError: bad image shape\n'
    with PolicyServer(lambda req, n: trace) as srv:
        policy = RemotePolicy.from_uri(srv.uri, **FAST)
        with pytest.raises(PolicyError, match=r"reported an error: ValueError: bad image shape$"):
            policy.act(observation)
        policy.close()


def test_text_frame_instead_of_metadata_is_a_server_error():
    with PolicyServer(chunk_responder(), metadata="model failed to load") as srv:
        policy = RemotePolicy.from_uri(srv.uri, **FAST)
        with pytest.raises(PolicyError, match="instead of its metadata: model failed to load"):
            policy.check()


@pytest.mark.parametrize(
    "reply, reason",
    [
        (b"\xc1\xc1", "malformed a reply"),
        ({"action": np.zeros((2, 5))}, r"no 'actions' \(got \['action'\]\)"),
        ({"actions": "move"}, "not a numeric array"),
        ({"actions": np.zeros(5)}, r"shape \(5,\), expected \(horizon, dim\)"),
        ({"actions": np.zeros((2, 5, 1))}, "shape"),
        ({"actions": np.zeros((0, 5))}, "shape"),
        ({"actions": np.zeros((3, 8))}, "has 8 columns, expected 5"),
        ({"actions": np.array([[0, 0, np.nan, 0, 0]])}, "NaN"),
        ({"actions": np.array([[0, 0, np.inf, 0, 0]])}, "NaN or inf"),
    ],
)
def test_bad_replies_are_policy_errors(observation, reply, reason):
    with PolicyServer(lambda req, n: reply) as srv:
        policy = RemotePolicy.from_uri(srv.uri, action_dim=5, **FAST)
        with pytest.raises(PolicyError, match=reason):
            policy.act(observation)
        policy.close()


def test_action_width_may_not_change_between_queries(observation):
    with PolicyServer(lambda req, n: {"actions": np.zeros((1, 5 + n))}) as srv:
        policy = RemotePolicy.from_uri(srv.uri, **FAST)
        assert policy.act(observation).shape == (5,)
        with pytest.raises(PolicyError, match="6 columns, expected 5"):
            policy.act(observation)
        policy.close()


def test_missing_api_key_is_a_user_error_before_the_campaign(monkeypatch):
    monkeypatch.delenv("EVO0_EVAL_API_KEY", raising=False)
    with PolicyServer(chunk_responder(), api_key="s3cret") as srv:
        policy = RemotePolicy.from_uri(srv.uri, **FAST)
        with pytest.raises(
            UserError, match=r"demands an API key \(HTTP 401\); set \$EVO0_EVAL_API_KEY"
        ):
            policy.check()
        monkeypatch.setenv("EVO0_EVAL_API_KEY", "wrong")
        with pytest.raises(
            UserError, match=r"rejected the API key in \$EVO0_EVAL_API_KEY \(HTTP 403\)"
        ):
            policy.check()


def test_api_key_is_sent_from_the_named_env_var_and_never_stored(monkeypatch, observation):
    monkeypatch.setenv("LAB_KEY", "s3cret")
    with PolicyServer(chunk_responder(), api_key="s3cret") as srv:
        policy = RemotePolicy.from_uri(srv.uri, api_key_env="LAB_KEY", **FAST)
        assert policy.act(observation).shape == (5,)
        assert srv.auth_headers[-1] == "Api-Key s3cret"
        assert "s3cret" not in repr(vars(policy)).replace(repr(policy._ws), "")
        assert "s3cret" not in repr(policy.options) and "s3cret" not in policy.uri
        policy.close()


def test_no_header_without_a_key(monkeypatch, server, observation):
    monkeypatch.delenv("EVO0_EVAL_API_KEY", raising=False)
    RemotePolicy.from_uri(server.uri, **FAST).check()
    assert server.auth_headers == [None]


def test_registry_builds_remote_policies(server):
    policy = make_policy(server.uri, replan_steps=2)
    assert (
        isinstance(policy, RemotePolicy) and policy.uri == server.uri and not policy.is_test_double
    )
    assert make_policy("wss://policy.example.org:443").options.replan_steps == 5


@pytest.mark.parametrize(
    "uri, reason",
    [
        ("ws://", "must look like"),
        ("http://host:8000", "must look like"),
        ("ws://user:pw@host:8000", "credentials"),
        ("ws://host:99999", "invalid port"),
    ],
)
def test_bad_uris_are_user_errors(uri, reason):
    with pytest.raises(UserError, match=reason):
        RemotePolicy.from_uri(uri)


@pytest.mark.parametrize(
    "options, reason",
    [
        ({"replan_step": 3}, "did you mean 'replan_steps'"),
        ({"replan_steps": 0}, ">= 1"),
        ({"timeout_s": "soon"}, "must be a number"),
        ({"retries": 0}, "retries"),
        ({"image_keys": "base"}, "base=KEY"),
        ({"max_frame_mb": "0"}, "max_frame_mb"),
        ({"recv_timeout_s": "0"}, "timeouts must be > 0"),
    ],
)
def test_bad_options_are_user_errors(options, reason):
    with pytest.raises(UserError, match=reason):
        RemotePolicy.from_uri("ws://127.0.0.1:8000", **options)


def test_command_line_strings_are_converted():
    opts = RemotePolicy.from_uri(
        "ws://h:1", replan_steps="none", timeout_s="2.5", action_dim="7"
    ).options
    assert (opts.replan_steps, opts.timeout_s, opts.action_dim) == (None, 2.5, 7)


def test_missing_camera_and_wrong_state_are_user_errors(server, observation):
    policy = RemotePolicy.from_uri(server.uri, **FAST)
    no_wrist = Observation(
        images={"base": observation.images["base"]}, state=observation.state, instruction="x"
    )
    with pytest.raises(UserError, match="needs camera 'wrist'"):
        policy.act(no_wrist)
    gripper_state = Observation(
        images=observation.images, state=np.zeros(5, np.float32), instruction="x"
    )
    with pytest.raises(UserError, match="joint_dim=7"):
        RemotePolicy.from_uri(server.uri, joint_dim=7, **FAST).act(gripper_state)
    assert server.requests == []  # nothing was sent for a misconfigured observation


def test_fit_image_keeps_aspect_and_pads():
    img = np.full((100, 200, 3), 255, np.uint8)
    out = fit_image(img, 224)
    assert out.shape == (224, 224, 3) and out.dtype == np.uint8
    assert out[:56].max() == 0 and out[-56:].max() == 0  # 224x112 content, centred, black bands
    assert out[60:164].min() == 255
    same = np.zeros((224, 224, 3), np.uint8)
    assert fit_image(same, 224) is same or np.shares_memory(fit_image(same, 224), same)


def test_wire_is_what_the_server_reads(server, observation):
    # The same encoding both ways: a reply packed by the server decodes to a float64 row here.
    policy = RemotePolicy.from_uri(server.uri, **FAST)
    row = policy.act(observation)
    assert row.dtype == np.float64
    assert isinstance(wire.unpackb(wire.packb(server.requests[0]))["prompt"], str)
    policy.close()


def test_options_in_the_fragment_are_recorded_but_never_sent(server, observation):
    uri = f"{server.uri}#replan_steps=2&image_keys=base=observation/image"
    policy = RemotePolicy.from_uri(uri, **FAST)
    assert policy.uri == uri and policy.endpoint == server.uri
    assert policy.options.replan_steps == 2 and policy.options.image_keys == {
        "base": "observation/image"
    }
    for _ in range(4):
        policy.act(observation)
    assert len(server.requests) == 2 and "observation/image" in server.requests[0]
    policy.close()


@pytest.mark.parametrize(
    "fragment", ["#replan_steps", "#replan_steps=1&replan_steps=2", "#timeout_s=1"]
)
def test_bad_fragments_are_user_errors(fragment):
    with pytest.raises(UserError, match="fragment"):
        RemotePolicy.from_uri("ws://127.0.0.1:8000" + fragment, timeout_s=2)


def test_a_served_test_double_gets_true_poses_and_is_labelled(server, observation):
    privileged = {
        "pick": {"pos": np.array([0.1, 0.2, 0.3]), "grasp_z": 0.05},
        "place": None,
        "episode_seed": 7,
    }
    obs = Observation(
        images=observation.images, state=observation.state, instruction="x", privileged=privileged
    )
    plain = RemotePolicy.from_uri(server.uri, **FAST)
    double = RemotePolicy.from_uri(server.uri + "#test_double=true", **FAST)
    assert not plain.is_test_double and double.is_test_double
    plain.act(obs)
    double.reset("t", "x")
    double.act(obs)
    assert "privileged" not in server.requests[0] and "episode" not in server.requests[0]
    assert server.requests[1]["episode"] == 1
    sent = server.requests[1]["privileged"]
    np.testing.assert_array_equal(sent["pick"]["pos"], privileged["pick"]["pos"])
    assert sent["place"] is None and sent["episode_seed"] == 7
    plain.close()
    double.close()
