"""How often a contact's settled place (the ``contact_place`` event) is right, against the simulator's truth.

Fast-physics sessions draw digits on the pad and tap arm links; the recognizer (with ``report_contacts``)
runs over each log, and every ``contact_place`` event is matched to the simulated touch it falls in: a
digit's stroke must settle on the pad, a tap on its link. ``tools/contact_place_accuracy.py`` prints it.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from digitact.clients.simulation.sensors import SensorConfig, SensorModel
from digitact.clients.simulation.sessions import (
    SessionConfig,
    _append_arm_touch,
    plan_session,
    session_labels,
    simulate_session,
)
from digitact.clients.simulation.writers import Variant, Writer
from digitact.learning.datasets import pose_set
from digitact.service.logs import validate_robot_log
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.recognition.default_model import default_model_dir
from digitact.service.recognition.model import DigitModel
from digitact.service.recognition.recognizer import DigitRecognizer, RecognizerConfig
from digitact_client.events import PAD_CONTACT, TouchEvent, place_name

__all__ = ["PlaceSession", "PlaceTally", "place_sessions", "settled_places"]

MATCH_MARGIN_S = 0.1
"""A contact belongs to a simulated touch when it starts within this of the touch's span [s]."""


@dataclass(frozen=True)
class PlaceSession:
    """One simulated log and its truth: each touch's span [s] and place (PAD_CONTACT or a link)."""

    log: object
    spans: np.ndarray
    """(m, 2) start and end of each simulated touch [s]."""
    places: np.ndarray
    """(m,) where each was."""
    kinds: tuple[str, ...]
    """``stroke`` (a digit on the pad) or ``tap`` (an arm link), per touch."""


@dataclass
class PlaceTally:
    """Settled places against the truth, by kind of touch (``stroke``, ``tap``)."""

    right: dict[str, int] = field(default_factory=lambda: {"stroke": 0, "tap": 0})
    settled: dict[str, int] = field(default_factory=lambda: {"stroke": 0, "tap": 0})
    touches: dict[str, int] = field(default_factory=lambda: {"stroke": 0, "tap": 0})
    spurious: int = 0
    """Places settled for a contact no simulated touch explains."""
    latency_s: list[float] = field(default_factory=list)
    """From each contact's start to its settled place [s]."""
    wrong: list[tuple[str, str, str]] = field(default_factory=list)
    """(kind, truth, settled) of each wrong one."""

    def accuracy(self, kind: str | None = None) -> float:
        """Right / settled, for one kind or all (NaN when none settled)."""
        kinds = [kind] if kind else list(self.right)
        settled = sum(self.settled[k] for k in kinds)
        return sum(self.right[k] for k in kinds) / settled if settled else float("nan")


def place_sessions(
    sessions: int, *, seed: int = 0, poses: int = 3, physics: str = "full", sensor: SensorConfig | None = None
) -> list[PlaceSession]:
    """``sessions`` simulated logs, round-robin over the home pose and ``poses - 1`` random ones: one
    random writer drawing three random digits, then taps on three different random arm links.

    ``physics`` ``full`` is Drake's contact simulation of the finger and the arm (a stroke's touch-down
    as it is), ``fast`` the quasi-static path; the stream goes through ``sensor`` (default: the
    simulator's realistic sensors: 500 Hz, noise, offsets, drift, gear ripple)."""
    if physics not in ("full", "fast"):
        raise ValueError(f"physics must be 'full' or 'fast', got {physics!r}")
    rng = np.random.default_rng(seed)
    model = RobotModel()
    named = pose_set(model, "home", rng) + (pose_set(model, f"random:{poses - 1}", rng) if poses > 1 else [])
    config = SessionConfig(taps=0, motions=0)
    out = []
    for k in range(sessions):
        q = named[k % len(named)][1]
        writer = Writer.random(f"writer{seed}-{k}", rng)
        order = [(int(d), Variant()) for d in rng.integers(0, 10, 3)]
        plan = plan_session(writer, order, q, rng, config=config)
        t = plan.duration_s
        for link in rng.choice(np.arange(1, NUM_JOINTS + 1), 3, replace=False):
            t = _append_arm_touch(plan, "tap", int(link), t, config) + rng.uniform(*config.idle_gap_s)
        plan.duration_s = t
        clean = simulate_session(plan, fast=physics == "fast", config=config)
        labels = session_labels(plan)
        spans = np.concatenate(
            [
                np.stack([labels["label_t_start"], labels["label_t_end"]], 1),
                np.stack([labels["touch_t_start"], labels["touch_t_end"]], 1),
            ]
        )
        streamed = SensorModel(sensor or SensorConfig(), seed=seed + k).apply(
            clean, touches_s=spans, tau_ext_true=clean["tau_ext_true"]
        )
        log = validate_robot_log({name: streamed[name] for name in ("t", "q", "v", "tau_measured") if name in streamed})
        places = np.concatenate([np.full(len(order), PAD_CONTACT), labels["touch_link"]])
        kinds = ("stroke",) * len(order) + ("tap",) * len(labels["touch_link"])
        out.append(PlaceSession(log, spans, places, kinds))
    return out


def settled_places(
    sessions: list[PlaceSession], *, settle_s: float | None = None, digit_model: DigitModel | None = None
) -> PlaceTally:
    """Runs the recognizer (``report_contacts``; ``place_settle_s`` = ``settle_s`` when given) over each
    session and tallies its ``contact_place`` events against the truth."""
    config = RecognizerConfig(report_contacts=True)
    if settle_s is not None:
        config = replace(config, place_settle_s=settle_s)
    digit_model = digit_model or DigitModel.load(default_model_dir())
    recognizer = DigitRecognizer(RobotModel(), digit_model, config)
    tally = PlaceTally()
    for session in sessions:
        recognizer.reset()
        events = [event for batch in session.log.batches() for event in recognizer.feed(batch)[1]]
        events += recognizer.finish()
        for kind in session.kinds:
            tally.touches[kind] += 1
        claimed: set[int] = set()
        for event in events:
            if not (isinstance(event, TouchEvent) and event.kind == "contact_place"):
                continue
            inside = (session.spans[:, 0] - MATCH_MARGIN_S <= event.t_start) & (
                event.t_start <= session.spans[:, 1] + MATCH_MARGIN_S
            )
            if not inside.any():
                tally.spurious += 1
                continue
            i = int(np.flatnonzero(inside)[0])
            kind, truth = session.kinds[i], int(session.places[i])
            claimed.add(i)
            tally.settled[kind] += 1
            tally.latency_s.append(event.t_end - event.t_start)
            if event.link == truth:
                tally.right[kind] += 1
            else:
                tally.wrong.append((kind, place_name(truth), place_name(event.link)))
    return tally
