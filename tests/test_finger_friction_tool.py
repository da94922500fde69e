"""`tools/finger_friction.py` draws fresh writers with another finger: its sets change the friction alone
and share no writer with any other set."""

from pathlib import Path

import pytest
from tool_scripts import load_tool

from digitact.learning.recipes import load_recipe

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    return load_tool("finger_friction")


def test_a_set_with_another_friction_differs_in_the_friction_alone(tool):
    spec = tool.with_friction(tool.FAST, 1.0)
    assert spec.finger.friction == 1.0
    assert tool.FAST.finger.friction == 0.45  # the writer model's, untouched
    assert spec.finger.__class__(**{**spec.finger.__dict__, "friction": 0.45}) == tool.FAST.finger
    assert {**spec.__dict__, "finger": None} == {**tool.FAST.__dict__, "finger": None}
    assert 0.45 in tool.FRICTIONS and 0.45 in tool.FULL_FRICTIONS  # the baseline is read beside the others


def writers(spec) -> set[int]:
    return set(range(spec.first_user, spec.first_user + spec.users))


def test_the_friction_sets_share_no_writer_or_seed_with_any_other_set(tool):
    # Writers are drawn from the set's seed (``writer_seed`` unset) and named from ``first_user``: a
    # fresh seed makes fresh writers, fresh numbers keep their names apart.
    scored, fresh = load_tool("make_default_model").DATASETS, load_tool("no_digit_threshold").FRESH_SETS
    others = list(scored.values()) + list(fresh.values())
    others += [dataset.spec for dataset in load_recipe(ROOT / "recipes" / "default_model.yaml").datasets]
    mine = [tool.FAST, tool.FAST_UNSEEN, tool.FULL]
    for spec in mine:
        for other in others + [s for s in mine if s is not spec]:
            assert not writers(spec) & writers(other), (spec, other)
            assert spec.seed != other.seed
        assert spec.writer_seed is None
