"""A contact starts with an unknown place and settles once: CONTACT_START, CONTACT_PLACE, CONTACT_END.

CONTACT_START names no place (the first samples of a stroke, light and on the way down, read as an arm
link); CONTACT_PLACE follows with the settled place, once per contact, before CONTACT_END. The settled
place is measured against the simulator's truth (tools/contact_place_accuracy.py prints the figure).
"""

import numpy as np
import pytest

from digitact.clients.simulation.sessions import fast_session_log
from digitact.learning.evaluation.contact_places import place_sessions, settled_places
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig
from digitact_client.events import PAD_CONTACT, UNKNOWN_CONTACT, TouchEvent

MIN_ACCURACY = 0.9
"""Of the settled places, the share that must be right (each kind of touch, pad strokes and arm taps)."""


@pytest.fixture(scope="module")
def digit_model() -> DigitModel:
    return DigitModel.load(default_model_dir())


def _contacts(events: list) -> list[list[TouchEvent]]:
    """The contact_* events grouped by contact (its start time), in order."""
    groups: dict[float, list[TouchEvent]] = {}
    for event in events:
        if isinstance(event, TouchEvent) and event.kind.startswith("contact_"):
            groups.setdefault(event.t_start, []).append(event)
    return list(groups.values())


def test_each_contact_starts_unknown_then_settles_once_before_it_ends(model, digit_model, q_home):
    log, _ = fast_session_log(q_home, [3, 7], seed=3, arm_touches=(("tap", 4), ("push", 6)))
    recognizer = DigitRecognizer(model, digit_model, RecognizerConfig(report_contacts=True))
    events, places = [], []
    for start in range(log.num_samples):  # one sample per message, as a plain client streams
        events += recognizer.feed(log.batch()[start : start + 1])[1]
        places.append(recognizer.contact_links()[0])
    events += recognizer.finish()
    contacts = _contacts(events)
    assert len(contacts) == 4
    for contact in contacts:
        assert [e.kind for e in contact] == ["contact_start", "contact_place", "contact_end"]
        start, place, end = contact
        assert start.link == UNKNOWN_CONTACT and place.link != UNKNOWN_CONTACT
        assert start.t_end <= place.t_end <= end.t_end
    assert [c[1].link for c in contacts] == [PAD_CONTACT, PAD_CONTACT, 4, 6]
    # The estimates say the same: unknown from the start until the place settled, then that place.
    places, t = np.asarray(places), log.t
    first = contacts[0]
    before = (t >= first[0].t_end) & (t < first[1].t_end)
    after = (t >= first[1].t_end) & (t < first[1].t_end + 0.5)
    assert before.any() and (places[before] == UNKNOWN_CONTACT).all()
    assert (places[after] == PAD_CONTACT).all()


def test_a_settling_time_must_be_positive():
    with pytest.raises(ValueError, match="place_settle_s must be > 0 s, got 0"):
        RecognizerConfig(place_settle_s=0)


@pytest.fixture(scope="module")
def sessions():
    return place_sessions(4, seed=1, poses=2, physics="full")


def test_settled_places_are_right_against_the_simulators_truth(sessions, digit_model):
    """Full physics and realistic sensors: strokes settle on the pad and taps on their link."""
    tally = settled_places(sessions, digit_model=digit_model)
    for kind in ("stroke", "tap"):
        assert tally.settled[kind] >= 0.9 * tally.touches[kind], (kind, tally.settled, tally.touches)
        assert tally.accuracy(kind) >= MIN_ACCURACY, (kind, tally.wrong)
    assert tally.spurious == 0
    assert max(tally.latency_s) < RecognizerConfig().place_settle_s + 0.05


def test_deciding_at_the_first_moment_misplaces_taps(sessions, digit_model):
    """The measure tells: settled 1 ms after the start (in effect at the contact's confirmation, and
    again at every sample while unclear), taps are put on the wrong link too often."""
    tally = settled_places(sessions, settle_s=0.001, digit_model=digit_model)
    assert tally.accuracy("tap") < MIN_ACCURACY
