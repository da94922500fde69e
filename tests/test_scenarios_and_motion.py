"""Scenario files (errors name the step and field) and the live motion planner (stop, resume, cancel)."""

import numpy as np
import pytest

from digitact.clients.scenarios import builtin_scenarios, resolve_scenario
from digitact.clients.sim_robot import SimRobot
from digitact.clients.simulation.motion import MotionPlanner
from digitact.clients.simulation.scenario_files import ScenarioError, load_scenario, parse_scenario


def test_shipped_scenarios_load():
    names = builtin_scenarios()
    assert {"fruit_delivery", "one_digit", "draw_digits"} <= set(names)
    for name in names:
        assert load_scenario(resolve_scenario(name)).steps


BAD = [
    ({"steps": []}, "steps: expected a non-empty list"),
    ({"steps": [{"draw": 12}]}, r"steps\[0\].draw: expected a digit 0..9"),
    ({"steps": [{"wait": 1}, {"tap": 9}]}, r"steps\[1\].tap: expected a link 1..7"),
    ({"steps": [{"draw": 1, "tap": 2}]}, r"steps\[0\]: needs exactly one of"),
    ({"steps": [{"draw": 1, "variant": "sideways"}]}, r"steps\[0\].variant: variant 'sideways'"),
    ({"steps": [{"move": [0, 1]}]}, r"steps\[0\].move: expected 7 joint angles"),
    ({"steps": [{"wait_for": "dancing"}]}, r"steps\[0\].wait_for: expected one of moving, paused, idle"),
    ({"steps": [{"wait": "long"}]}, r"steps\[0\].wait: expected a number"),
    ({"steps": [{"wait": 1, "colour": "red"}]}, r"steps\[0\]: unknown field\(s\) colour"),
    ({"steps": [{"wait": 1}], "robot": "x"}, r"unknown field\(s\) robot"),
    ({"steps": [{"tap": 2, "variant": "reversed"}]}, r"steps\[0\].variant: only a draw step"),
    ({"steps": [{"wait": 1}], "style": "cursive"}, r"style: expected one of school, round"),
]


@pytest.mark.parametrize(("document", "message"), BAD)
def test_bad_scenarios_name_the_field(document, message):
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(document)


def test_a_scenarios_style_picks_the_writers_family_and_nothing_else():
    plain = parse_scenario({"seed": 2, "steps": [{"draw": 1}]})
    school = parse_scenario({"seed": 2, "style": "school", "steps": [{"draw": 1}]})
    assert plain.style is None and school.style == "school"
    a, b = SimRobot(plain, None).writer, SimRobot(school, None).writer
    assert b.style_family == "school"
    assert {**vars(a), "style_family": "school"} == vars(b)  # the same random writer otherwise


def test_a_scenario_that_is_not_yaml(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("steps: [unclosed")
    with pytest.raises(ScenarioError, match="cannot read it as YAML"):
        load_scenario(path)


def test_planner_moves_stops_resumes_and_arrives():
    start, goal = np.zeros(7), np.full(7, 0.5)
    planner = MotionPlanner(start)
    planner.move_to(0.0, goal, 2.0, "m")
    q_mid, v_mid = planner.desired(1.0)
    np.testing.assert_allclose(q_mid, 0.25)  # minimum-jerk: halfway at half time
    assert np.all(v_mid > 0)
    assert planner.stop(1.0) == "m" and planner.state == "paused"
    q_held, v_held = planner.desired(5.0)
    np.testing.assert_allclose(q_held, q_mid)
    np.testing.assert_array_equal(v_held, 0.0)
    assert planner.resume(10.0) == "m" and planner.state == "moving"
    np.testing.assert_allclose(planner.desired(10.0)[0], q_mid)  # no jump on resume
    assert planner.update(10.5) is None
    assert planner.update(11.0) == "m" and planner.state == "idle"
    np.testing.assert_allclose(planner.desired(20.0)[0], goal)


def test_planner_cancel_holds_where_it_was():
    planner = MotionPlanner(np.zeros(7))
    assert planner.resume(0.0) is None and planner.cancel(0.0) is None
    planner.move_to(0.0, np.ones(7), 1.0, "m")
    q, _ = planner.desired(0.5)
    assert planner.cancel(0.5) == "m" and planner.state == "idle"
    np.testing.assert_allclose(planner.desired(3.0)[0], q)
