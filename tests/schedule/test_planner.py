from collections import Counter

from hypothesis import given, settings
from hypothesis import strategies as st

from evo0_eval.protocol.schema import Protocol
from evo0_eval.schedule.planner import CODE_ALPHABET, plan


def make_protocol(trials: list[int], n_compare: int, levels: int) -> Protocol:
    return Protocol.model_validate(
        {
            "name": "p",
            "version": "1",
            "policies": {"baseline": "base", "compare": [f"c{i}" for i in range(n_compare)]},
            "tasks": [
                {"id": f"t{i}", "title": "T", "instruction": "i", "trials": n}
                for i, n in enumerate(trials)
            ],
            "conditions": [{"id": "base", "title": "B"}]
            + (
                [
                    {
                        "id": "d",
                        "title": "D",
                        "levels": [{"id": f"l{j}", "title": "L"} for j in range(levels)],
                    }
                ]
                if levels
                else []
            ),
        }
    )


protocols = st.builds(
    make_protocol,
    st.lists(st.integers(1, 6), min_size=1, max_size=3),
    st.integers(1, 3),
    st.integers(0, 3),
)


@settings(max_examples=60, deadline=None)
@given(protocols, st.integers(0, 2**32))
def test_every_cell_and_policy_gets_its_n_and_each_initial_is_paired(p, seed):
    trials = plan(p, seed)
    per = Counter((t.task, t.condition, t.level, t.policy) for t in trials)
    for cell in p.cells():
        for pol in p.policies.all:
            assert per[(*cell.key, pol)] == cell.task.trials
    by_initial = Counter((t.task, t.condition, t.level, t.initial) for t in trials)
    assert set(by_initial.values()) == {len(p.policies.all)}
    assert [t.seq for t in trials] == list(range(len(trials)))


@settings(max_examples=40, deadline=None)
@given(protocols, st.integers(0, 2**32))
def test_pairs_are_contiguous_and_counterbalanced(p, seed):
    trials = plan(p, seed)
    k = len(p.policies.all)
    leaders = Counter()
    for i in range(0, len(trials), k):
        block = trials[i : i + k]
        assert len({(t.task, t.condition, t.level, t.initial, t.pair) for t in block}) == 1
        assert sorted(t.policy for t in block) == sorted(p.policies.all)
        leaders[(block[0].task, block[0].condition, block[0].level, block[0].policy)] += 1
    for cell in p.cells():
        counts = [leaders[(*cell.key, pol)] for pol in p.policies.all]
        assert max(counts) - min(counts) <= 1


@settings(max_examples=30, deadline=None)
@given(protocols, st.integers(0, 2**32))
def test_same_seed_same_plan_and_codes_unique(p, seed):
    a, b = plan(p, seed), plan(p, seed)
    assert a == b
    codes = [t.code for t in a]
    assert len(set(codes)) == len(codes)
    assert all(set(c) <= set(CODE_ALPHABET) for c in codes)


def test_plan_is_pinned_across_machines():
    """Guards against a platform- or version-dependent RNG: these values must never change.
    The order is the one every campaign with this seed ever got (codes moved to a secret)."""
    trials = plan(make_protocol([3], 1, 1), 42, secret="00" * 32)
    assert [(t.task, t.level, t.initial, t.policy) for t in trials[:4]] == [p[:4] for p in PINNED]
    assert [t.code for t in trials[:4]] == SECRET_CODES


PINNED = [
    ("t0", "l0", "2", "base", "F9E6"),
    ("t0", "l0", "2", "c0", "9XDY"),
    ("t0", "l0", "3", "c0", "TCAD"),
    ("t0", "l0", "3", "base", "JKW3"),
]
SECRET_CODES = ["MCRE", "XLC4", "M6LA", "99RT"]


def test_codes_follow_the_secret_and_the_order_follows_the_seed():
    p = make_protocol([4], 2, 1)
    a, b = plan(p, 9, secret="11" * 32), plan(p, 9, secret="22" * 32)
    assert [t.as_dict(reveal=True) | {"code": ""} for t in a] == [
        t.as_dict(reveal=True) | {"code": ""} for t in b
    ]
    assert [t.code for t in a] != [t.code for t in b]
    preview = plan(p, 9)  # no secret: the seed's preview codes, neither campaign's
    assert {t.code for t in preview}.isdisjoint({t.code for t in a}) or [
        t.code for t in preview
    ] != [t.code for t in a]


def test_codes_carry_no_policy_information():
    """Over many seeds, the code's characters are distributed the same for every policy."""
    p = make_protocol([10], 1, 0)
    first_char = {pol: Counter() for pol in p.policies.all}
    for seed in range(300):
        for t in plan(p, seed):
            first_char[t.policy][t.code[0]] += 1
    from scipy.stats import chi2_contingency

    table = [[first_char[pol][c] for c in CODE_ALPHABET] for pol in p.policies.all]
    assert chi2_contingency(table).pvalue > 0.001


def test_different_seeds_shuffle_differently():
    p = make_protocol([5, 5], 1, 2)
    assert [t.code for t in plan(p, 1)] != [t.code for t in plan(p, 2)]
    orders = {tuple((t.task, t.level) for t in plan(p, s)) for s in range(10)}
    assert len(orders) > 1
