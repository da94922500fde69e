"""What the robot model's own error can put into the corrected signals while the arm moves.

A real robot is a little off its model (link masses by a few per cent, the pad
by more), so τ̂_ext carries the model's error in the torques it attributes to
the arm's own weight and motion, τ_model = M q̈ + C q̇ − τ_g (Drake's signs).
While the arm holds still that error is a constant the baseline takes out.
While it moves, it changes with the pose and the acceleration faster than the
baseline follows (an average over 0.5 s ending 0.1 s back), and a swing leaves
a corrected signal that looks like a press (the iiwa at home, every link 3 %
heavier and the pad 10 %: joint 2 drifts 0.6 N·m over a 2 s swing, twice its
contact level, and the pad's Fz 0.8 N).

The error is a share of τ_model, so its change since the baseline's samples is
bounded by a share ε of τ_model's own change. Not sample by sample: each link's
error is its own share of its own part of τ_model, and where the parts cancel
on a joint (τ_model's change crosses zero) their errors need not. So the bound
takes the largest change over the last ``recent_s`` (0.1 s), per joint:

    |δτ_j(t) − δτ_j(baseline)| ≤ ε max_{t−0.1 s ≤ t' ≤ t} |τ_model,j(t') − τ_model,j(baseline)|.

The pad (and a payload on the flange, a gripper) is weighed roughly if at all,
so its mass gets a share of its own (``pad_share``): its weight in the pad's
frame, m R_WPᵀ g, turns with the flange,
and that share of its change since the baseline's samples is added to the
bound on the pad force (the wrench fit gives a pad's own weight back as a pad
force, whole).

Measured on a 2 s swing of every joint at home (benchmarks/estimator_noise.py's,
every link 3 % heavier, the pad 10 %, its centre of mass 5 mm off), against the
same swing without the error: at ε = 0.08 the bound holds on 99.2 % of the
samples of joints 1–6 and of Fz (joint 7's error, under 0.02 N·m, is a tenth
of its contact level); sample by sample (no window) on 64–97 % at 0.05.

Links off in opposite directions cancel in τ_model, not in their errors, so
each link's gravity torques are bounded link by link too (``link_share``, 3 %:
the simulator's largest link error). At eight random poses, each with a model
error of its own (the benchmark's last rows), 15 of 16 swings (two kinds of
stream) report no contact; one, link 1 3 % lighter and the rest 3 % heavier,
still reports contact on 21 % of its swing with exact joints (70 % without the
envelope; 0 % with no v): its inertial errors cancel the same way, and a
bound for them link by link would need each link's acceleration. With other
seeds (``--seed 10``, ``--seed 11``: 32 fresh swings) none reports contact.

The price: a lighter hand on a moving arm goes unseen. On the benchmark's
swing, a tap must be 20 N on link 2 and 10 N on link 4 to be found (5 N
without the envelope); on link 6, 3 N either way.
"""

import math
from collections import deque

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from digitact.service.estimation.wrench import PadWrenchSolver
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.recognition.baseline import SlidingBaseline

__all__ = ["RECENT_S", "ModelErrorEnvelope"]

RECENT_S = 0.1
"""How far back the bound looks for τ_model's largest change [s]."""
POSE_REFRESH_RAD = 0.01
"""The pose's parts of the bound (the pad's weight in its frame, each link's gravity torques) are
evaluated again once q has moved this far (Euclidean) [rad]: a swing at 1 rad/s evaluates them every
~10 ms. In between they are off by ≲ 1 % of the pad's weight and ≲ 0.6 N·m of a link's gravity torque
(∂τ_g/∂q ≲ 60 N·m/rad), a 50th of that in the bound (its share, 3 %)."""
_LINKS = NUM_JOINTS + 3
"""Where each link's gravity torques begin in what the bound follows."""
FOLLOWED = _LINKS + NUM_JOINTS * NUM_JOINTS
"""What the bound follows: τ_model (7), the pad's weight in its frame (3), each link's gravity torques."""
RECENT_BUCKETS = 10
"""The running max is kept in this many buckets of RECENT_S / RECENT_BUCKETS (cheap per sample)."""


class ModelErrorEnvelope:
    """Per-channel bound [τ_ext (7) | pad wrench (6)] on what model error adds to the corrected
    channels while the arm moves (see the module docstring).

    ``start`` at a motion's first sample, with the signal's baseline as it stands before that sample;
    then ``step`` at each of the motion's samples, with the same ``frozen`` the signal's baseline gets.
    """

    def __init__(
        self,
        model: RobotModel,
        wrench_solver: PadWrenchSolver,
        share: float,
        pad_share: float,
        link_share: float,
        recent_s: float = RECENT_S,
    ) -> None:
        self.share = share
        self.pad_share = pad_share
        self.link_share = link_share
        self._plant = model.plant
        self._context = model.create_context()
        self._pad_frame = model.pad_surface_frame
        self._world_frame = model.world_frame
        gravity = self._plant.gravity_field().gravity_vector()
        # What the flange carries, the pad and a payload (a gripper): their weights turn with it alike.
        payload = model.config.payload
        self._pad_weight_w = (model.config.pad_mass_kg + (payload.mass_kg if payload else 0.0)) * gravity
        # Each link's weight and where it acts (the model's own: constant).
        self._links = [self._plant.GetBodyByName(f"iiwa_link_{j}") for j in range(1, NUM_JOINTS + 1)]
        self._link_weights = [
            link.CalcSpatialInertiaInBodyFrame(self._context).get_mass() * gravity for link in self._links
        ]
        self._link_coms = [link.CalcCenterOfMassInBodyFrame(self._context) for link in self._links]
        self._wrench_solver = wrench_solver
        self._bucket_s = recent_s / RECENT_BUCKETS
        self._model_baseline: SlidingBaseline | None = None
        self._bound = np.zeros(NUM_JOINTS + 6)
        self.stop()

    @property
    def active(self) -> bool:
        """Whether a motion is being followed (``start`` without a ``stop`` since)."""
        return self._model_baseline is not None

    def start(self, signal_baseline: SlidingBaseline, q: np.ndarray, model_torque: np.ndarray) -> None:
        """A motion begins with this sample (q (7,) [rad], τ_model (7,) [N·m]): the baseline of what the
        bound follows is taken over the same samples as the signal's, the arm holding still there."""
        self._model_baseline = signal_baseline.filled_like(self._followed(q, model_torque))

    def stop(self) -> None:
        """The motion is over (the next one starts afresh)."""
        self._model_baseline = None
        # The running max over recent_s, in buckets: the current one's max and the finished ones'.
        self._bucket_end = -math.inf
        self._bucket_max = np.zeros(FOLLOWED)
        self._finished: deque[np.ndarray] = deque(maxlen=RECENT_BUCKETS - 1)
        self._finished_max = np.zeros(FOLLOWED)
        self._followed_now = np.zeros(FOLLOWED)
        self._q_pose: np.ndarray | None = None

    def _followed(self, q: np.ndarray, model_torque: np.ndarray) -> np.ndarray:
        """What the bound follows (FOLLOWED,): τ_model (7), the pad's weight in its own frame (3) and
        each link's gravity torques (7 × 7) at ``q``. The pose's parts are evaluated again once q has
        moved POSE_REFRESH_RAD from where they last were: they change slowly, and Drake calls at every
        moving sample would cost more than the rest of the bound."""
        followed = self._followed_now
        followed[:NUM_JOINTS] = model_torque
        last = self._q_pose
        if last is None or (moved := q - last) @ moved > POSE_REFRESH_RAD**2:
            plant, context, world = self._plant, self._context, self._world_frame
            plant.SetPositions(context, q)
            R_WP = plant.CalcRelativeRotationMatrix(context, world, self._pad_frame)
            followed[NUM_JOINTS:_LINKS] = R_WP.inverse().multiply(self._pad_weight_w)
            for i, (link, com, weight) in enumerate(zip(self._links, self._link_coms, self._link_weights, strict=True)):
                J = plant.CalcJacobianTranslationalVelocity(
                    context, JacobianWrtVariable.kV, link.body_frame(), com, world, world
                )
                followed[_LINKS + i * NUM_JOINTS : _LINKS + (i + 1) * NUM_JOINTS] = J.T @ weight
            self._q_pose = q.copy()
        return followed.copy()

    def step(self, t: float, q: np.ndarray, model_torque: np.ndarray, *, frozen: bool) -> np.ndarray:
        """The bound (13,) at the sample (t [s], q (7,) [rad], τ_model (7,) [N·m]): ``share`` times
        τ_model's recent change since the baseline's samples on the joints; on the pad wrench, that
        bound's image plus ``pad_share`` times the change of the pad's weight (on the forces). Valid
        until the next call."""
        if self._model_baseline is None:
            raise RuntimeError("ModelErrorEnvelope.step before start")
        change = np.abs(self._model_baseline.step(t, self._followed(q, model_torque), frozen=frozen))
        if t > self._bucket_end:
            if self._bucket_end > -math.inf:
                self._finished.append(self._bucket_max)
                self._finished_max = np.max(self._finished, axis=0)
            self._bucket_end = t + self._bucket_s
            self._bucket_max = change
        else:
            self._bucket_max = np.maximum(self._bucket_max, change)
        recent = np.maximum(self._bucket_max, self._finished_max)
        bound = self._bound
        joints = bound[:NUM_JOINTS]
        np.multiply(recent[:NUM_JOINTS], self.share, out=joints)
        joints += self.link_share * recent[_LINKS:].reshape(NUM_JOINTS, NUM_JOINTS).sum(axis=0)
        bound[NUM_JOINTS:] = self._wrench_solver.wrench_bound(joints)
        bound[NUM_JOINTS : NUM_JOINTS + 3] += self.pad_share * recent[NUM_JOINTS:_LINKS]
        return bound
