"""Scenario files for the simulated robot: what the scripted user does, step by step (YAML).

.. code-block:: yaml

    robot_id: sim-robot        # optional (the command line may set it)
    pose: home                 # or 7 joint angles [rad]
    seed: 1                    # the writer and everything random
    style: school              # optional: the writer's style family (default: one of the training families)
    steps:
      - wait: 1.5              # seconds
      - draw: 4                # a digit, drawn in one stroke
        variant: reversed      # standard (default), reversed, rot+90, rot:45, reversed+rot:90, ...
      - tap: 4                 # a hand tap on link 4 (1..7)
      - double_tap: 4
      - push: 5                # a sustained push (1.5 s)
      - move: [0.5, 0.6, 0, -1.2, 0, 0.8, 0]   # the robot moves on its own to these joint angles
        duration_s: 3
      - wait_for: moving       # until a task client's command moves the arm (moving, paused, idle)
        timeout_s: 30
        hold_s: 0.5            # ... and it stays so this long (default 0)
"""

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from digitact.clients.simulation.digits import STYLE_FAMILIES
from digitact.clients.simulation.writers import Variant, parse_variant
from digitact.service.models import NUM_JOINTS

__all__ = ["MOTION_STATES", "Scenario", "ScenarioError", "Step", "load_scenario", "parse_scenario"]

MOTION_STATES = ("moving", "paused", "idle")
ACTIONS = ("wait", "draw", "tap", "double_tap", "push", "move", "wait_for")


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message names the step and the field."""


@dataclass(frozen=True)
class Step:
    action: str
    """One of ACTIONS."""
    value: object
    """Seconds (wait), digit (draw), link (tap, double_tap, push), joint angles (move), state (wait_for)."""
    variant: Variant = field(default_factory=Variant)
    duration_s: float = 2.0
    timeout_s: float = 60.0
    hold_s: float = 0.0


@dataclass
class Scenario:
    steps: list[Step]
    robot_id: str = "sim-robot"
    pose: str | list[float] = "home"
    seed: int = 0
    style: str | None = None
    """The scripted writer's style family (``digits.STYLE_FAMILIES``); None: drawn from the training ones."""


def _number(where: str, value, *, low: float | None = None, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ScenarioError(f"{where}: {value} is outside [{low}, {high}]")
    return float(value)


def _step(i: int, raw) -> Step:
    where = f"steps[{i}]"
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a mapping like {{draw: 3}}, got {raw!r}")
    actions = [key for key in raw if key in ACTIONS]
    if len(actions) != 1:
        raise ScenarioError(f"{where}: needs exactly one of {', '.join(ACTIONS)}; got {sorted(raw)}")
    action = actions[0]
    extra = set(raw) - {action, "variant", "duration_s", "timeout_s", "hold_s"}
    if extra:
        raise ScenarioError(f"{where}: unknown field(s) {', '.join(sorted(extra))}")
    value = raw[action]
    options = {}
    if "variant" in raw:
        if action != "draw":
            raise ScenarioError(f"{where}.variant: only a draw step has a variant")
        try:
            options["variant"] = parse_variant(str(raw["variant"]))
        except ValueError as error:
            raise ScenarioError(f"{where}.variant: {error}") from error
    if "duration_s" in raw:
        options["duration_s"] = _number(f"{where}.duration_s", raw["duration_s"], low=0.1, high=600)
    if "hold_s" in raw:
        options["hold_s"] = _number(f"{where}.hold_s", raw["hold_s"], low=0.0, high=600)
    if "timeout_s" in raw:
        options["timeout_s"] = _number(f"{where}.timeout_s", raw["timeout_s"], low=0.0, high=3600)
    if action == "wait":
        value = _number(f"{where}.wait", value, low=0.0, high=3600)
    elif action == "draw":
        if isinstance(value, bool) or value not in range(10):
            raise ScenarioError(f"{where}.draw: expected a digit 0..9, got {value!r}")
    elif action in ("tap", "double_tap", "push"):
        if isinstance(value, bool) or value not in range(1, NUM_JOINTS + 1):
            raise ScenarioError(f"{where}.{action}: expected a link 1..{NUM_JOINTS}, got {value!r}")
    elif action == "move":
        if not (isinstance(value, list) and len(value) == NUM_JOINTS):
            raise ScenarioError(f"{where}.move: expected {NUM_JOINTS} joint angles [rad], got {value!r}")
        value = tuple(_number(f"{where}.move[{j}]", v, low=-3.2, high=3.2) for j, v in enumerate(value))
    elif action == "wait_for":
        if value not in MOTION_STATES:
            raise ScenarioError(f"{where}.wait_for: expected one of {', '.join(MOTION_STATES)}, got {value!r}")
    return Step(action, value, **options)


def parse_scenario(document: dict, *, source: str = "scenario") -> Scenario:
    """A Scenario from a parsed YAML mapping; ScenarioError names the bad field."""
    if not isinstance(document, dict):
        raise ScenarioError(f"{source}: expected a mapping with 'steps', got {type(document).__name__}")
    unknown = set(document) - {"robot_id", "pose", "seed", "style", "steps"}
    if unknown:
        raise ScenarioError(f"{source}: unknown field(s) {', '.join(sorted(unknown))}")
    steps = document.get("steps")
    if not isinstance(steps, list) or not steps:
        raise ScenarioError(f"{source}: steps: expected a non-empty list")
    pose = document.get("pose", "home")
    if pose != "home" and not (isinstance(pose, list) and len(pose) == NUM_JOINTS):
        raise ScenarioError(f"{source}: pose: expected 'home' or {NUM_JOINTS} joint angles, got {pose!r}")
    seed = document.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f"{source}: seed: expected an integer, got {seed!r}")
    style = document.get("style")
    if style is not None and style not in STYLE_FAMILIES:
        raise ScenarioError(f"{source}: style: expected one of {', '.join(STYLE_FAMILIES)}, got {style!r}")
    robot_id = str(document.get("robot_id", "sim-robot"))
    return Scenario([_step(i, raw) for i, raw in enumerate(steps)], robot_id, pose, seed, style)


def load_scenario(path: str | Path) -> Scenario:
    """Reads a scenario file; ScenarioError names the file and field."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ScenarioError(f"{path}: cannot read it as YAML ({error})") from error
    return parse_scenario(document, source=str(path))
