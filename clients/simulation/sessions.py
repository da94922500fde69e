"""Recording sessions: a writer at a pose drawing digits with idle gaps, taps on the arm and arm motion.

``plan_session`` lays out what happens when; ``simulate_session`` runs it in
the full Drake world (finger with real contact) or on the fast path
(quasi-static, no contact dynamics: τ = −τ_g(q) − Jᵀ F with the same finger
force model, joint motion through inverse dynamics), and returns the clean
1 kHz log with its ground truth; ``session_labels`` gives the labels as
arrays for the log file.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces
from pydrake.trajectories import PiecewisePolynomial

from digitact.clients.simulation.arm import (
    ArmSimulationConfig,
    FingerSetup,
    hold_trajectory,
    reflected_inertia,
    simulate_arm,
)
from digitact.clients.simulation.arm_touch import TOUCH_SITES, ArmTouch, double_tap, push, tap
from digitact.clients.simulation.finger import FingerConfig, FingerScript
from digitact.clients.simulation.model_error import ApplyModelPerturbation, ModelPerturbation
from digitact.clients.simulation.writers import StrokePlan, Variant, Writer
from digitact.service.estimation.wrench import pad_jacobian
from digitact.service.models import NUM_JOINTS, RobotModel

__all__ = [
    "DigitEvent",
    "MotionEvent",
    "SessionConfig",
    "SessionPlan",
    "TouchEvent",
    "fast_session_log",
    "plan_session",
    "session_labels",
    "simulate_session",
]


@dataclass
class SessionConfig:
    """How a session is laid out."""

    idle_gap_s: tuple[float, float] = (1.0, 3.0)
    """Range of the idle pause before each digit [s]."""
    lead_in_s: float = 1.0
    """Quiet time at the start (the baseline settles) [s]."""
    taps: int = 1
    """Arm touches (tap, double tap or push, on a random link) per session."""
    motions: int = 1
    """Free arm motions per session."""
    motion_s: float = 2.5
    """Duration of one motion [s]."""
    motion_amplitude_rad: float = 0.15
    """Largest joint excursion of a motion [rad]."""
    double_tap_gap_s: float = 0.25
    """Start-to-start time of a double tap [s]."""


@dataclass(frozen=True)
class DigitEvent:
    """A digit drawn: touch-down and lift-off times [s] and what it was."""

    start_s: float
    end_s: float
    digit: int
    variant: Variant
    writer: str


@dataclass(frozen=True)
class TouchEvent:
    """A hand on the arm."""

    start_s: float
    end_s: float
    kind: str  # tap, double_tap, push
    link: int


@dataclass(frozen=True)
class MotionEvent:
    """The arm moving (and coming back to its pose)."""

    start_s: float
    end_s: float


@dataclass
class SessionPlan:
    """Everything that happens in one session."""

    q_pose: np.ndarray
    pose_name: str
    writer: Writer
    duration_s: float
    strokes: list[tuple[float, StrokePlan]] = field(default_factory=list)
    digits: list[DigitEvent] = field(default_factory=list)
    touches: list[TouchEvent] = field(default_factory=list)
    arm_touches: list[ArmTouch] = field(default_factory=list)
    motions: list[MotionEvent] = field(default_factory=list)
    motion_directions: list[np.ndarray] = field(default_factory=list)

    def desired_trajectory(self, config: SessionConfig) -> PiecewisePolynomial:
        """Hold the pose exactly; during each motion, swing out and back as ½(1 − cos).

        Cubic Hermite pieces with the swing's exact velocities at the knots: constant between
        motions (no spline ringing into the held stretches), smooth within them.
        """
        if not self.motions:
            return hold_trajectory(self.q_pose)
        knots, values, slopes = [0.0], [self.q_pose], [np.zeros(NUM_JOINTS)]
        for motion, direction in zip(self.motions, self.motion_directions, strict=True):
            length = motion.end_s - motion.start_s
            for tk in np.linspace(motion.start_s, motion.end_s, max(int(length / 0.02), 2) + 1):
                phase = 2.0 * np.pi * (tk - motion.start_s) / length
                knots.append(float(tk))
                values.append(self.q_pose + direction * 0.5 * (1.0 - np.cos(phase)))
                slopes.append(direction * 0.5 * np.sin(phase) * 2.0 * np.pi / length)
        knots.append(max(self.duration_s, knots[-1] + 1.0))
        values.append(self.q_pose)
        slopes.append(np.zeros(NUM_JOINTS))
        return PiecewisePolynomial.CubicHermite(np.asarray(knots), np.stack(values, 1), np.stack(slopes, 1))


def plan_session(
    writer: Writer,
    digits: list[tuple[int, Variant]],
    q_pose: np.ndarray,
    rng: np.random.Generator,
    *,
    pose_name: str = "home",
    config: SessionConfig | None = None,
    rate_hz: float = 1000.0,
) -> SessionPlan:
    """Lays out the digits in the given order with idle gaps, and taps and motions between them."""
    config = config or SessionConfig()
    extras = ["tap"] * config.taps + ["motion"] * config.motions
    # Extras go into the gaps after random digits (never before the first: the baseline must settle).
    slots = sorted(rng.choice(max(len(digits), 1), size=len(extras), replace=True)) if digits else []
    extras_after = {i: [] for i in range(len(digits))}
    for slot, kind in zip(slots, rng.permutation(extras), strict=True):
        extras_after[int(slot)].append(kind)
    plan = SessionPlan(q_pose=np.asarray(q_pose, float), pose_name=pose_name, writer=writer, duration_s=0.0)
    t = config.lead_in_s
    for i, (digit, variant) in enumerate(digits):
        t += rng.uniform(*config.idle_gap_s)
        stroke = writer.plan(digit, variant, rng, rate_hz=rate_hz)
        plan.strokes.append((t, stroke))
        plan.digits.append(DigitEvent(t, t + stroke.duration, digit, variant, writer.name))
        t += stroke.duration
        for kind in extras_after.get(i, []):
            t += rng.uniform(*config.idle_gap_s)
            if kind == "tap":
                t = _add_arm_touch(plan, t, rng, config)
            else:
                direction = rng.normal(0.0, 1.0, size=NUM_JOINTS)
                direction *= config.motion_amplitude_rad / np.abs(direction).max()
                plan.motions.append(MotionEvent(t, t + config.motion_s))
                plan.motion_directions.append(direction)
                t += config.motion_s
    plan.duration_s = t + rng.uniform(*config.idle_gap_s)
    return plan


def _add_arm_touch(plan: SessionPlan, t: float, rng: np.random.Generator, config: SessionConfig) -> float:
    link = int(rng.choice(sorted(TOUCH_SITES)))
    kind = str(rng.choice(["tap", "double_tap", "push"]))
    return _append_arm_touch(plan, kind, link, t, config)


def _append_arm_touch(plan: SessionPlan, kind: str, link: int, t: float, config: SessionConfig) -> float:
    """Adds an arm touch of ``kind`` on ``link`` at ``t``; returns when it is over."""
    if kind == "tap":
        touches = tap(link, t)
    elif kind == "double_tap":
        touches = double_tap(link, t, gap_s=config.double_tap_gap_s)
    else:
        touches = push(link, t)
    end = max(touch.start_s + touch.duration_s for touch in touches)
    plan.arm_touches.extend(touches)
    plan.touches.append(TouchEvent(t, end, kind, link))
    return end


def simulate_session(
    plan: SessionPlan,
    *,
    fast: bool = False,
    config: SessionConfig | None = None,
    arm_config: ArmSimulationConfig | None = None,
    finger_config: FingerConfig | None = None,
    meshcat=None,
    realtime_rate: float = 0.0,
    perturbation: ModelPerturbation | None = None,
) -> dict[str, np.ndarray]:
    """The clean 1 kHz log of a session (of a robot whose masses differ from the model's by
    ``perturbation``, if given): ``t``, ``q``, ``v``, ``tau_measured`` (link side),
    ``tau_drive``, ``wrench_true``,
    ``contact_point_true``, ``pressing``, ``arm_touch_true``, and ``tau_ext_true`` (the external
    torque from the pad and arm contacts, Jᵀ F)."""
    config = config or SessionConfig()
    arm_config = arm_config or ArmSimulationConfig()
    desired = plan.desired_trajectory(config)
    if fast:
        return _quasi_static_session(plan, desired, arm_config, finger_config or FingerConfig(), perturbation)
    script = FingerScript(plan.strokes)
    for motion in plan.motions:
        # Park from before the motion starts until after it ends, clear of the moving pad.
        script.park(motion.start_s - 0.3, motion.end_s + 0.3)
    log = simulate_arm(
        plan.duration_s,
        desired=desired,
        finger=FingerSetup(script, finger_config or FingerConfig()),
        arm_touches=plan.arm_touches or None,
        config=arm_config,
        meshcat=meshcat,
        realtime_rate=realtime_rate,
        perturbation=perturbation,
    )
    if "arm_touch_true" not in log:
        log["arm_touch_true"] = np.zeros((log["t"].size, 2))
    log["tau_ext_true"] = _external_torque(_model_for(arm_config.model), log)
    return log


_MODELS: dict[str, RobotModel] = {}


def _model_for(config) -> RobotModel:
    """One RobotModel per distinct config (parsing the model costs ~40 ms; sessions reuse it)."""
    key = repr(config)
    if key not in _MODELS:
        _MODELS[key] = RobotModel(config)
    return _MODELS[key]


def _external_torque(
    model: RobotModel, log: dict[str, np.ndarray], *, held: np.ndarray | None = None, q_held: np.ndarray | None = None
) -> np.ndarray:
    """Jᵀ F of the logged pad wrench and arm touches, per sample.

    Samples flagged in ``held`` are at ``q_held`` exactly and share one set of Jacobians.
    """
    plant, context = model.plant, model.create_context()
    out = np.zeros((log["t"].size, NUM_JOINTS))
    touched = np.any(log["wrench_true"] != 0, axis=1) | (log["arm_touch_true"][:, 0] > 0)
    if held is not None:
        plant.SetPositions(context, q_held)
        k = np.flatnonzero(touched & held)
        out[k] = log["wrench_true"][k] @ pad_jacobian(model, context)
        for link in range(1, NUM_JOINTS + 1):
            on_link = k[log["arm_touch_true"][k, 0] == link]
            if on_link.size:
                out[on_link] += log["arm_touch_true"][on_link, 1:2] * _touch_torque_per_newton(model, context, link)
        touched &= ~held
    for k in np.flatnonzero(touched):
        plant.SetPositions(context, log["q"][k])
        out[k] = pad_jacobian(model, context).T @ log["wrench_true"][k]
        link = int(log["arm_touch_true"][k, 0])
        if link:
            out[k] += log["arm_touch_true"][k, 1] * _touch_torque_per_newton(model, context, link)
    return out


def _touch_torque_per_newton(model: RobotModel, context, link: int) -> np.ndarray:
    """(7,) joint torques of a 1 N push at the link's touch site, at the context's positions."""
    plant = model.plant
    point, direction = TOUCH_SITES[link]
    frame = plant.GetFrameByName(f"iiwa_link_{link}")
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, frame, np.asarray(point, float), model.world_frame, model.world_frame
    )
    R_WB = plant.CalcRelativeTransform(context, model.world_frame, frame).rotation()
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return J.T @ (R_WB @ d)


def _quasi_static_session(
    plan: SessionPlan,
    desired: PiecewisePolynomial,
    arm_config: ArmSimulationConfig,
    finger: FingerConfig,
    perturbation: ModelPerturbation | None = None,
) -> dict[str, np.ndarray]:
    """The fast path: the finger's intended force applied exactly, the arm exactly where it is told."""
    model = _model_for(arm_config.model)
    plant, context = model.plant, model.create_context()
    if perturbation is not None:
        ApplyModelPerturbation(plant, context, perturbation)
    rate = arm_config.sample_rate_hz
    t = np.arange(0.0, plan.duration_s, 1.0 / rate)
    n = t.size
    q = np.tile(plan.q_pose, (n, 1))
    v = np.zeros((n, NUM_JOINTS))
    a = np.zeros((n, NUM_JOINTS))
    moving = np.zeros(n, bool)
    for motion in plan.motions:
        moving |= (t >= motion.start_s) & (t <= motion.end_s)
    if moving.any():
        idx = np.flatnonzero(moving)
        q[idx] = desired.vector_values(t[idx]).T
        v[idx] = desired.derivative(1).vector_values(t[idx]).T
        a[idx] = desired.derivative(2).vector_values(t[idx]).T

    # The finger's force: its intended press, and friction μ·press along its motion.
    wrench = np.zeros((n, 6))
    point = np.full((n, 2), np.nan)
    pressing = np.zeros(n)
    for start, stroke in plan.strokes:
        k0 = int(np.searchsorted(t, start))
        k1 = min(k0 + stroke.t.size, n)
        m = k1 - k0
        press = stroke.press[:m]
        velocity = stroke.velocity()[:m]
        speed = np.linalg.norm(velocity, axis=1, keepdims=True)
        drag = (
            finger.friction
            * press[:, None]
            * np.divide(velocity, speed, out=np.zeros_like(velocity), where=speed > 1e-6)
        )
        f = np.column_stack([drag, -press])
        p = np.column_stack([stroke.point[:m], np.zeros(m)])
        wrench[k0:k1, :3] = f
        wrench[k0:k1, 3:] = np.cross(p, f)
        point[k0:k1] = np.where(press[:, None] > 0, stroke.point[:m], np.nan)
        pressing[k0:k1] = 1.0

    arm_touch = np.zeros((n, 2))
    for touch in plan.arm_touches:
        k = np.flatnonzero((t >= touch.start_s) & (t <= touch.start_s + touch.duration_s))
        arm_touch[k, 0] = touch.link
        arm_touch[k, 1] = [touch.magnitude(tk) for tk in t[k]]
    log = {
        "t": t,
        "q": q,
        "v": v,
        "wrench_true": wrench,
        "contact_point_true": point,
        "pressing": pressing,
        "arm_touch_true": arm_touch,
    }
    tau_ext = _external_torque(model, log, held=~moving, q_held=plan.q_pose)

    # Held pose: one gravity vector; moving samples: inverse dynamics (M a + C v − τ_g).
    plant.SetPositions(context, plan.q_pose)
    plant.SetVelocities(context, np.zeros(NUM_JOINTS))
    tau = np.tile(-plant.CalcGravityGeneralizedForces(context), (n, 1))
    forces = MultibodyForces(plant)
    for k in np.flatnonzero(moving):
        plant.SetPositions(context, q[k])
        plant.SetVelocities(context, v[k])
        plant.CalcForceElementsContribution(context, forces)
        tau[k] = plant.CalcInverseDynamics(context, a[k], forces)
    log["tau_drive"] = tau - tau_ext
    # The link-side sensors do not see the rotors' share of the acceleration (arm.link_side_torque).
    log["tau_measured"] = log["tau_drive"] - a * reflected_inertia(plant)
    log["tau_ext_true"] = tau_ext
    return log


def session_labels(plan: SessionPlan) -> dict[str, np.ndarray]:
    """The plan's labels as plain arrays (strings as unicode arrays: no pickles in log files)."""
    digits, touches, motions = plan.digits, plan.touches, plan.motions
    return {
        "label_digit": np.array([d.digit for d in digits], dtype=np.int64),
        "label_t_start": np.array([d.start_s for d in digits], dtype=float),
        "label_t_end": np.array([d.end_s for d in digits], dtype=float),
        "label_variant": np.array([d.variant.name for d in digits], dtype=str),
        "label_reversed": np.array([d.variant.reversed_ for d in digits], dtype=bool),
        "label_angle_deg": np.array([d.variant.angle_deg for d in digits], dtype=float),
        "label_user": np.array([d.writer for d in digits], dtype=str),
        "label_style": np.array([plan.writer.style_family] * len(digits), dtype=str),
        "touch_kind": np.array([x.kind for x in touches], dtype=str),
        "touch_link": np.array([x.link for x in touches], dtype=np.int64),
        "touch_t_start": np.array([x.start_s for x in touches], dtype=float),
        "touch_t_end": np.array([x.end_s for x in touches], dtype=float),
        "motion_t_start": np.array([m.start_s for m in motions], dtype=float),
        "motion_t_end": np.array([m.end_s for m in motions], dtype=float),
        "pose_name": np.array(plan.pose_name),
        "pose_q": np.asarray(plan.q_pose, float),
    }


def fast_session_log(
    q_pose: np.ndarray,
    digits: list[int],
    seed: int,
    *,
    noise_nm: float = 0.02,
    arm_touches: tuple[tuple[str, int], ...] = (),
):
    """A quick robot log to stream: one random writer drawing ``digits`` (standard) at ``q_pose`` on the fast
    path, then the ``arm_touches`` given as (kind, link) (kind tap, double_tap or push), no motions, with
    white torque noise of ``noise_nm`` [N·m]. Returns (RobotLog, labels)."""
    from digitact.clients.simulation.writers import Variant, Writer
    from digitact.service.logs import validate_robot_log

    rng = np.random.default_rng(seed)
    writer = Writer.random(f"writer{seed}", rng)
    order = [(int(d), Variant()) for d in digits]
    config = SessionConfig(taps=0, motions=0)
    plan = plan_session(writer, order, q_pose, rng, config=config)
    t = plan.duration_s
    for kind, link in arm_touches:
        t = _append_arm_touch(plan, kind, int(link), t, config) + rng.uniform(*config.idle_gap_s)
    plan.duration_s = t
    log = simulate_session(plan, fast=True)
    tau = log["tau_measured"] + rng.normal(0.0, noise_nm, log["tau_measured"].shape)
    robot_log = validate_robot_log({"t": log["t"], "q": log["q"], "v": log["v"], "tau_measured": tau})
    return robot_log, session_labels(plan)
