"""Joint commands within the limits: the rate limiter on any reference, and the motion commands made of it."""

import numpy as np
import pytest

from digitact.clients.commanded_motion import CommandedMotion
from digitact.clients.rate_limiter import JointLimits, RateLimiter
from digitact.service.core.commands import Command

DT = 0.005
LIMITS = JointLimits(np.array([0.7, 0.7, 0.9, 0.6, 1.1, 1.2, 1.2]), np.full(7, 2.0))
HOME = np.array([0.0, 0.5, 0.0, -1.9, 0.0, 0.7, 0.9])
AWAY = HOME + np.array([0.7, 0.15, 0.0, 0.15, 0.0, -0.1, 0.0])


def steps_within_limits(q: np.ndarray, limits: JointLimits = LIMITS, dt: float = DT) -> tuple[float, float]:
    """The largest step velocity and acceleration as shares of the limits, over every command step."""
    v = np.diff(q, axis=0) / dt
    a = np.diff(np.vstack([np.zeros((1, 7)), v]), axis=0) / dt  # from rest: the first step counts too
    return float(np.max(np.abs(v) / limits.velocity)), float(np.max(np.abs(a) / limits.acceleration))


@pytest.mark.parametrize("kind", ["jumps", "noise", "reversals"])
def test_no_step_exceeds_the_limits_whatever_the_reference(kind):
    rng = np.random.default_rng(3)
    n = 3000
    if kind == "jumps":  # a new far target every half second
        reference = np.repeat(rng.uniform(-2, 2, (n // 100, 7)), 100, axis=0)
    elif kind == "noise":
        reference = rng.normal(0, 0.5, (n, 7))
    else:  # a square wave between two poses, faster than the arm can follow
        reference = np.where((np.arange(n) // 40 % 2 == 0)[:, None], HOME, AWAY)
    limiter = RateLimiter(np.zeros(7) if kind != "reversals" else HOME, LIMITS)
    start = limiter.q.copy()
    q = np.array([start] + [limiter.step(r, DT) for r in reference])
    v_share, a_share = steps_within_limits(q)
    assert v_share <= 1 + 1e-9 and a_share <= 1 + 1e-9
    assert max(v_share, a_share) > 0.99  # the references were all too fast: a limit itself was reached


def test_a_far_target_is_reached_without_overshoot_and_a_feasible_reference_exactly():
    limiter = RateLimiter(np.zeros(7), LIMITS)
    target = np.array([1.0, -0.5, 0.001, 0.3, 2.0, -2.0, 0.05])
    q = np.array([limiter.step(target, DT) for _ in range(1500)])
    assert np.array_equal(q[-1], target)
    overshoot = np.max((q - target) * np.sign(target))
    assert overshoot < 1e-5  # rad: the discrete braking lands on it
    # A reference within the limits is followed exactly once the start-up transient is over.
    t = np.arange(2000) * DT
    reference = HOME + 0.2 * np.sin(2 * t)[:, None]
    limiter = RateLimiter(HOME, LIMITS)
    q = np.array([limiter.step(r, DT) for r in reference])
    assert np.max(np.abs(q[300:] - reference[300:])) < 1e-12


def test_limits_come_from_the_model(model):
    limits = JointLimits.from_model(model, velocity_scale=0.5, acceleration=2.0)
    assert limits.velocity == pytest.approx(0.5 * model.plant.GetVelocityUpperLimits())
    assert limits.velocity[0] == pytest.approx(0.5 * 1.4835298642) and (limits.acceleration == 2.0).all()
    with pytest.raises(ValueError, match="velocity_scale"):
        JointLimits.from_model(model, velocity_scale=1.5)
    with pytest.raises(ValueError, match="acceleration: every limit must be finite and positive"):
        JointLimits(np.ones(7), np.zeros(7))


class Run:
    """A CommandedMotion stepped at 200 Hz, commands given at chosen times; every command kept."""

    def __init__(self, q0=HOME, limits=LIMITS) -> None:
        self.motion = CommandedMotion(q0, 0.0, limits, position_lower=np.full(7, -2.9), position_upper=np.full(7, 2.9))
        self.t, self.q, self.statuses = 0.0, [self.motion.step(0.0)[0]], []

    def until(self, t_end: float, commands: dict | None = None) -> None:
        commands = dict(commands or {})
        while self.t < t_end - 1e-9:
            self.t = round(self.t + DT, 6)
            for at in [at for at in commands if at <= self.t + 1e-9]:
                self.statuses += [(self.t, s) for s in self.motion.command(commands.pop(at), self.t)]
            q, reached = self.motion.step(self.t)
            self.q.append(q)
            self.statuses += [(self.t, s) for s in reached]

    def states(self) -> list[tuple[str, str]]:
        return [(s.command_id, s.state) for _, s in self.statuses]


def cmd(kind: str, command_id: str, q=(), duration: float = 0.0) -> Command:
    return Command("arm", command_id, kind, tuple(map(float, q)), duration)


def test_a_stop_brakes_within_the_limit_holds_and_resume_continues_to_the_target():
    run = Run()
    run.until(8.0, {0.1: cmd("move_to", "m", AWAY, 3.0), 1.3: cmd("stop", "s"), 3.0: cmd("resume", "r")})
    q = np.array(run.q)
    assert np.array_equal(q[0], HOME)  # the first command is the measured position: no jump
    v_share, a_share = steps_within_limits(q)
    assert v_share <= 1 + 1e-9 and a_share <= 1 + 1e-9
    assert run.states() == [("m", "accepted"), ("m", "running"), ("m", "paused"), ("m", "running"), ("m", "done")]
    # Braking from the stop: at rest within v/a (+ a step) and held, still, until the resume.
    stop_k = round(1.3 / DT)
    v = np.linalg.norm(np.diff(q, axis=0), axis=1) / DT
    assert v[stop_k - 1] > 0.1  # it was moving when told to stop
    at_rest = stop_k + int(np.argmax(v[stop_k:] < 1e-12))
    assert (at_rest - stop_k) * DT < 0.5
    assert np.ptp(q[at_rest : round(3.0 / DT)], axis=0).max() == 0.0  # holds exactly
    assert not np.allclose(q[at_rest], AWAY) and np.array_equal(q[-1], AWAY)
    done_at = run.statuses[-1][0]
    assert 3.0 + 1.7 < done_at < 3.0 + 2.2  # the time that was left (1.8 s, a little more for braking)


def test_cancel_brakes_and_holds_and_a_new_motion_first_brakes():
    run = Run()
    run.until(3.0, {0.1: cmd("move_to", "m1", AWAY, 2.0), 1.0: cmd("cancel", "c")})
    q = np.array(run.q)
    assert run.states()[-1] == ("m1", "cancelled") and run.motion.state == "idle"
    assert np.ptp(q[-100:], axis=0).max() == 0.0 and not np.allclose(q[-1], AWAY)
    run.until(9.0, {3.0: cmd("move_to", "m2", AWAY, 3.0), 4.5: cmd("move_to", "m3", HOME, 0.2)})
    assert ("m2", "cancelled") in run.states() and run.states()[-1] == ("m3", "done")
    stretched = [s.detail for _, s in run.statuses if s.command_id == "m3" and s.state == "running"]
    assert "the joint limits stretched it from 0.20 s" in stretched[0]
    v_share, a_share = steps_within_limits(np.array(run.q))
    assert v_share <= 1 + 1e-9 and a_share <= 1 + 1e-9
    assert np.allclose(run.q[-1], HOME, rtol=0, atol=1e-12)


def test_commands_that_cannot_be_carried_out_fail_with_the_reason():
    run = Run()
    run.until(0.5, {0.1: cmd("resume", "r"), 0.2: cmd("move_to", "far", HOME + np.array([0, 0, 0, 0, 3.5, 0, 0]), 1.0)})
    run.until(0.6, {0.55: cmd("move_to", "six", HOME[:6], 1.0)})
    details = {s.command_id: (s.state, s.detail) for _, s in run.statuses}
    assert details["r"] == ("failed", "nothing to resume")
    assert details["far"] == ("failed", "q[4]: 3.500 rad is outside the joint's limits [-2.900, 2.900]")
    assert details["six"] == ("failed", "q: expected 7 joint angles, got 6")
    assert np.ptp(np.array(run.q), axis=0).max() == 0.0  # never moved


def test_halt_stops_the_motion_and_reports_it_failed():
    run = Run()
    run.until(1.0, {0.1: cmd("move_to", "m", AWAY, 2.0)})
    statuses = run.motion.halt(run.t, "lost the service")
    assert [(s.command_id, s.state, s.detail) for s in statuses] == [("m", "failed", "lost the service")]
    run.until(3.0)
    q = np.array(run.q)
    assert np.ptp(q[-200:], axis=0).max() == 0.0 and run.motion.state == "idle"
    assert steps_within_limits(q)[1] <= 1 + 1e-9
