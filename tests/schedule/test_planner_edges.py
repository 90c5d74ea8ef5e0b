"""The planner's edges, each one a mutation its property tests let through
(scripts/mutation_check.py): the secret's size, pair numbering from 0 without gaps, the arm
order's argument check, and which codes an old (secret-less) campaign keeps."""

from __future__ import annotations

import dataclasses

import pytest

from evo0_eval.schedule.planner import (
    ORDER_SECRET,
    ORDER_SEED,
    PlannedTrial,
    arm_order,
    new_secret,
    plan,
)

from .test_planner import make_protocol


def test_a_secret_is_32_random_bytes_in_hex():
    a, b = new_secret(), new_secret()
    assert len(bytes.fromhex(a)) == 32 and a != b


def test_pairs_are_numbered_from_zero_without_gaps():
    protocol = make_protocol([3, 2], 1, 2)
    trials = plan(protocol)
    pairs = [t.pair for t in trials]
    assert pairs[0] == 0
    assert sorted(set(pairs)) == list(range(len(trials) // 2))
    assert all(pairs[i] == pairs[i + 1] for i in range(0, len(trials), 2))  # a pair is adjacent


def test_a_planned_trial_is_immutable():
    t = plan(make_protocol([1], 1, 0))[0]
    assert isinstance(t, PlannedTrial)
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.policy = "other"  # type: ignore[misc]  # the point: frozen refuses it


def test_the_arm_order_needs_a_known_name_and_the_secret_order_a_secret():
    protocol = make_protocol([2], 1, 0)
    with pytest.raises(ValueError, match="without a secret"):
        plan(protocol, order="shuffled", secret=new_secret())
    with pytest.raises(ValueError, match="without a secret"):
        plan(protocol, order=ORDER_SECRET)
    assert plan(protocol, order=ORDER_SEED)  # the seed order needs no secret
    assert plan(protocol, order=ORDER_SECRET, secret=new_secret())


def test_codes_come_from_the_secret_unless_an_old_campaign_has_none():
    protocol = make_protocol([4], 1, 0)
    secret = new_secret()
    keyed = [t.code for t in plan(protocol, secret=secret)]
    assert keyed == [t.code for t in plan(protocol, secret=secret, seed_codes=True)]
    assert keyed != [t.code for t in plan(protocol, secret=new_secret())]
    old = [t.code for t in plan(protocol, seed_codes=True)]  # no secret: the seed's stream
    assert old == [t.code for t in plan(protocol, seed_codes=True)]
    assert old != [t.code for t in plan(protocol)]  # the preview key, not the old stream
    assert len(set(old)) == len(old)


def test_only_a_blinded_campaign_run_by_people_keeps_its_arm_order_secret():
    blinded = make_protocol([2], 1, 0)
    assert blinded.blinding  # the schema's default
    opened = blinded.model_copy(update={"blinding": False})
    assert arm_order(blinded, "operator") == ORDER_SECRET
    assert arm_order(blinded, "sim") == ORDER_SEED  # the simulator scores: nothing to hide
    assert arm_order(opened, "operator") == ORDER_SEED
    assert arm_order(opened, "sim") == ORDER_SEED
