"""The rule `tools/no_digit_threshold.py` chooses the "no digit" threshold by, on made-up tables."""

import numpy as np
import pytest
from tool_scripts import load_tool


@pytest.fixture(scope="module")
def tool():
    return load_tool("no_digit_threshold")


def table(tool, half: list[float], others: float = 1.0) -> dict:
    """One group whose "half a digit" is rejected at ``half`` per threshold, every other kind at ``others``."""
    kinds = {kind: np.full(len(half), others) for kind in tool.LISTED_KINDS}
    kinds["half a digit"] = np.array(half)
    kinds["two half digits"] = np.zeros(len(half))  # reported, not ruled on
    return {"writers": kinds}


def test_the_rule_takes_the_largest_threshold_below_which_every_listed_kind_passes(tool):
    thresholds = (0.5, 0.6, 0.7, 0.8)
    assert tool.rule(table(tool, [0.99, 0.96, 0.94, 0.97]), thresholds) == 0.6  # not 0.8 past a failure
    assert tool.rule(table(tool, [0.99, 0.98, 0.97, 0.96]), thresholds) == 0.8
    assert tool.rule(table(tool, [0.90, 0.85, 0.80, 0.75]), thresholds) == 0.5  # none passes: the most rejecting
    two_groups = table(tool, [0.99, 0.99, 0.99, 0.99]) | {"others": table(tool, [0.99, 0.99, 0.9, 0.9])["writers"]}
    assert tool.rule(two_groups, thresholds) == 0.6  # every group must pass


def test_shares_follow_the_models_own_rule(tool):
    from digitact.service.recognition.model import Prediction

    n = 4
    prediction = Prediction(
        digits=np.zeros(n, int),
        confidence=np.array([0.9, 0.9, 0.5, 0.9]),
        probabilities=np.zeros((n, 10)),
        no_digit=np.array([0.55, 0.65, 0.1, 0.1]),
        novelty=np.array([0.2, 0.2, 0.2, 1.5]),
        unsure=np.array([False, False, True, False]),
        not_a_digit=np.zeros(n, bool),
    )
    rejected, not_a_digit = tool.shares_at(prediction, (0.5, 0.6, 0.7))
    np.testing.assert_allclose(not_a_digit, [0.75, 0.5, 0.25])  # the class at each threshold, or rough
    np.testing.assert_allclose(rejected, [1.0, 0.75, 0.5])  # and the unsure one
