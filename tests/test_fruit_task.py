"""The fruit-delivery state machine driven with plain events: every transition of the paper's figure."""

import pytest

from digitact.clients.tasks.fruit_delivery import FruitDeliveryConfig, FruitDeliveryTask, Say, SendCommand, State
from digitact_client.commands import CommandStatus
from digitact_client.events import PAD_CONTACT, UNKNOWN_CONTACT, DigitEvent, TouchEvent

HOME = (0.0, 0.5, 0.0, -1.9, 0.0, 0.7, 0.9)


def task() -> FruitDeliveryTask:
    return FruitDeliveryTask(FruitDeliveryConfig(robot_id="arm", home_q=HOME, confirm_window_s=5, resume_window_s=8))


def digit(value: int, confidence: float = 0.99) -> DigitEvent:
    return DigitEvent(0.0, 2.0, value, confidence, (0.0,) * 10, confidence < 0.6)


def touch(kind: str, link: int = 4) -> TouchEvent:
    return TouchEvent(0.0, 0.1, kind, link)


def commands(actions) -> list[str]:
    return [a.command.kind for a in actions if isinstance(a, SendCommand)]


def said(actions) -> str:
    return " ".join(a.text for a in actions if isinstance(a, Say))


def confirmed(t: FruitDeliveryTask, value: int = 1) -> list:
    t.on_event(touch("contact_start", UNKNOWN_CONTACT), 0.0)
    t.on_event(digit(value), 2.0)
    return t.on_event(touch("contact_end", 4), 3.0)


def test_the_whole_happy_path_with_an_interruption():
    t = task()
    assert t.on_event(touch("contact_start", UNKNOWN_CONTACT), 0.0)[-1].number == 1 and t.state == State.DIGIT_DETECTION
    assert "the apple. Touch me to confirm" in said(t.on_event(digit(1), 2.0))
    actions = t.on_event(touch("contact_end", 4), 3.0)
    assert commands(actions) == ["move_to"] and t.state == State.MOTION
    fetch = next(a.command for a in actions if isinstance(a, SendCommand))
    assert fetch.q != HOME and fetch.command_id == "task1-fetch"
    assert commands(t.on_event(touch("contact_start", UNKNOWN_CONTACT), 4.0)) == ["stop"] and t.state == State.STOP
    assert t.on_event(touch("arm_tap", 3), 4.7) == []  # the stopping touch's own tap changes nothing
    assert commands(t.on_event(touch("arm_double_tap", 4), 6.0)) == ["resume"] and t.state == State.MOTION
    deliver = t.on_event(CommandStatus("task1-fetch", "done"), 8.0)
    assert commands(deliver) == ["move_to"] and deliver[-1].command.q == HOME
    assert t.on_event(CommandStatus("task1-deliver", "done"), 11.0)[-1].number == 4
    assert [x.number for x in t.transitions] == [1, 3, 5, 6, 4]
    assert t.state == State.IDLE and t.finished_tasks == ["apple"]


def test_a_doubtful_or_unknown_digit_asks_to_draw_again():
    t = task()
    t.on_event(touch("contact_start", UNKNOWN_CONTACT), 0.0)
    assert "draw the digit again" in said(t.on_event(digit(1, confidence=0.4), 2.0))
    assert "only know 1, 2 and 3" in said(t.on_event(digit(7), 5.0))
    assert t.on_event(touch("contact_end", 4), 6.0) == []  # nothing to confirm
    assert "lemon" in said(t.on_event(digit(3), 8.0))
    assert t.state == State.DIGIT_DETECTION


def test_no_confirming_touch_goes_back_to_idle():
    t = task()
    t.on_event(touch("contact_start", UNKNOWN_CONTACT), 0.0)
    t.on_event(digit(2), 2.0)
    assert t.on_time(6.9) == []
    actions = t.on_time(7.1)
    assert actions[-1].number == 2 and t.state == State.IDLE and commands(actions) == []


def test_no_double_tap_cancels_the_task():
    t = task()
    confirmed(t)
    t.on_event(touch("contact_start", UNKNOWN_CONTACT), 4.0)
    assert t.on_time(11.9) == []
    actions = t.on_time(12.1)
    assert commands(actions) == ["cancel"] and actions[-1].number == 7 and t.state == State.IDLE


def test_a_digit_seen_without_its_touch_start_still_enters_digit_detection():
    t = task()
    t.on_event(digit(3), 2.0)
    assert [x.number for x in t.transitions] == [1] and t.state == State.DIGIT_DETECTION


def test_config_needs_the_home_pose():
    with pytest.raises(ValueError, match="home_q"):
        FruitDeliveryTask(FruitDeliveryConfig(home_q=(0.0,) * 6))


@pytest.mark.parametrize("link", [UNKNOWN_CONTACT, PAD_CONTACT])
def test_a_contact_whose_place_is_unknown_or_the_pad_confirms_nothing(link):
    """Only an arm link's contact_end confirms (a stroke's end is the pad; unknown is no arm touch)."""
    t = task()
    t.on_event(touch("contact_start", UNKNOWN_CONTACT), 0.0)
    t.on_event(digit(1), 2.0)
    assert t.on_event(touch("contact_end", link), 3.0) == [] and t.state == State.DIGIT_DETECTION
    assert commands(t.on_event(touch("contact_end", 2), 3.5)) == ["move_to"]
