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

Each link's error is its own share of its own part of τ_model, and links off
in opposite directions cancel in τ_model, not in their errors. So the bound on
joint j is built link by link, from each link i's weight and inertia as the
model has them, with ``link_share`` (3 %, the simulator's largest link error):

    ε_L Σ_i ( |τ_g,i,j(q) − τ_g,i,j(baseline)| + |(M_i(q) q̈)_j| )

(τ_g,i the link's gravity torques, M_i its part of M(q) = Σ_i M_i, q̈ from
τ_model: M q̈ + C q̇ = τ_model + τ_g, C q̇ counted as inertia), plus ``share``
(5 %) of τ_model's own change since the baseline's samples, for what the links'
parts leave out (the Coriolis terms, the filters' remainders). Each term takes
its largest value over the last ``recent_s`` (0.1 s): an error and its model
torque need not peak together.

The pad (and a payload on the flange, a gripper) is weighed roughly if at all,
so its mass gets a share of its own (``pad_share``): its weight in the pad's
frame, m R_WPᵀ g, turns with the flange, and that share of its change since
the baseline's samples is added to the bound on the pad force (the wrench fit
gives a pad's own weight back as a pad force, whole).

Measured (benchmarks/estimator_noise.py): a 2 s swing of every joint at home
with every link 3 % heavier, the pad 10 %, its centre of mass 5 mm off, reports
no contact (65.7 % of its samples without the envelope). At random poses, each
with a model error of its own (half at corners with random signs), no swing of
48 (``--seed`` 0, 10 and 11 × 8 poses × two kinds of stream) reports contact;
without the envelope 4 do, on 37–70 % of their samples. The shares were chosen on the
corner and the first eight poses (``--seed 0``): with the whole's share alone
(8 %) one of them, link 1 3 % lighter and the rest heavier, still reported
contact on 21 % of its swing; with the links' gravity bounded link by link but
not their inertia, too; with the links' parts and 3 % of the whole, on 22 %.

The price: a lighter hand on a moving arm goes unseen. On the benchmark's
swing, a tap must be 20 N on link 2 and 10 N on link 4 to be found (5 N
without the envelope); on link 6, 3 N either way.
"""

import math
from collections import deque

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable

from digitact.service.estimation.wrench import PadWrenchSolver
from digitact.service.models import NUM_JOINTS, RobotModel
from digitact.service.recognition.baseline import SlidingBaseline

__all__ = ["RECENT_S", "ModelErrorEnvelope"]

RECENT_S = 0.1
"""How far back the bound looks for each of its terms' largest value [s]."""
POSE_REFRESH_RAD = 0.02
"""The pose's parts of the bound (the pad's weight in its frame, each link's gravity torques and part
of M, τ_g for q̈) are evaluated again once q has moved this far (Euclidean) [rad]: a swing at 1 rad/s
every ~20 ms, ~150 µs each time. In between they are off by ≲ 2 % of the pad's weight and ≲ 1.2 N·m
of a gravity torque (∂τ_g/∂q ≲ 60 N·m/rad), ≲ 0.04 N·m in the bound (the links' share, 3 %)."""
_ORIGIN = np.zeros(3)
_LINKS = NUM_JOINTS + 3
"""Where each link's gravity torques begin in what the bound follows."""
FOLLOWED = _LINKS + NUM_JOINTS * NUM_JOINTS
"""What the bound follows from the baseline's samples: τ_model (7), the flange load's weight in the pad's
frame (3), each link's gravity torques (7 × 7)."""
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
        self._gravity_w = gravity
        self._links = [self._plant.GetBodyByName(f"iiwa_link_{j}") for j in range(1, NUM_JOINTS + 1)]
        self._link_inertias = [link.CalcSpatialInertiaInBodyFrame(self._context) for link in self._links]
        self._link_masses = np.array([inertia.get_mass() for inertia in self._link_inertias])
        self._link_coms = [inertia.get_com() for inertia in self._link_inertias]  # in each link's frame
        # Each link's part of M(q) and the whole's inverse, at the pose last evaluated (POSE_REFRESH_RAD).
        self._link_mass_matrices = np.zeros((NUM_JOINTS, NUM_JOINTS, NUM_JOINTS))
        self._inverse_mass_matrix = np.eye(NUM_JOINTS)
        self._pose_gravity = np.zeros(NUM_JOINTS)
        # The joints' bound is one product with the terms: the whole's change (share), each link's
        # gravity change and the links' inertial torques (link_share); the pad's weight is the force's.
        weights = np.zeros((NUM_JOINTS, FOLLOWED + NUM_JOINTS))
        weights[:, :NUM_JOINTS] = share * np.eye(NUM_JOINTS)
        weights[:, _LINKS:FOLLOWED] = link_share * np.tile(np.eye(NUM_JOINTS), NUM_JOINTS)
        weights[:, FOLLOWED:] = link_share * np.eye(NUM_JOINTS)
        self._joint_weights = weights
        self._wrench_solver = wrench_solver
        self._bucket_s = recent_s / RECENT_BUCKETS
        self._model_baseline: SlidingBaseline | None = None
        self._bound = np.zeros(NUM_JOINTS + 6)
        self._followed_now = np.zeros(FOLLOWED)  # scratch buffers, reused sample by sample
        self._terms = np.zeros(FOLLOWED + NUM_JOINTS)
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
        self._bucket_max = np.zeros(FOLLOWED + NUM_JOINTS)  # what is followed, and the links' inertial torques
        self._finished: deque[np.ndarray] = deque(maxlen=RECENT_BUCKETS - 1)
        self._finished_max = np.zeros(FOLLOWED + NUM_JOINTS)
        self._q_pose: np.ndarray | None = None  # the pose the pose's parts were last evaluated at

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
            jacobians = np.stack(
                [
                    plant.CalcJacobianSpatialVelocity(
                        context, JacobianWrtVariable.kV, link.body_frame(), _ORIGIN, world, world
                    )
                    for link in self._links
                ]
            )  # (7 links, 6, 7), rows [ω; v] at each link's origin
            rotations = [plant.EvalBodyPoseInWorld(context, link).rotation().matrix() for link in self._links]
            coms = np.stack([R @ com for R, com in zip(rotations, self._link_coms, strict=True)])
            # Each link's weight as a spatial force at its origin [torque; force], and its part of M(q).
            weights = self._link_masses[:, None] * self._gravity_w
            wrenches = np.concatenate([np.cross(coms, weights), weights], axis=1)
            gravity_parts = np.matmul(jacobians.transpose(0, 2, 1), wrenches[:, :, None])[:, :, 0]
            followed[_LINKS:FOLLOWED] = gravity_parts.ravel()
            inertias = np.stack(
                [
                    inertia.ReExpress(RotationMatrix(R)).CopyToFullMatrix6()
                    for inertia, R in zip(self._link_inertias, rotations, strict=True)
                ]
            )
            np.matmul(jacobians.transpose(0, 2, 1) @ inertias, jacobians, out=self._link_mass_matrices)
            self._inverse_mass_matrix = np.linalg.inv(plant.CalcMassMatrix(context))
            self._pose_gravity = plant.CalcGravityGeneralizedForces(context)
            self._q_pose = q.copy()
        return followed.copy()

    def step(self, t: float, q: np.ndarray, model_torque: np.ndarray, *, frozen: bool) -> np.ndarray:
        """The bound (13,) at the sample (t [s], q (7,) [rad], τ_model (7,) [N·m]). On the joints:
        ``link_share`` times each link's gravity torques' change since the baseline's samples and its
        inertial torques, summed over the links, plus ``share`` times τ_model's change; on the pad
        wrench, that bound's image plus ``pad_share`` times the change of the flange load's weight (on
        the forces). Each term at its largest over the last ``recent_s``. Valid until the next call."""
        if self._model_baseline is None:
            raise RuntimeError("ModelErrorEnvelope.step before start")
        terms = self._terms  # |changes since the baseline| (FOLLOWED), the links' inertial torques (7)
        np.abs(self._model_baseline.step(t, self._followed(q, model_torque), frozen=frozen), out=terms[:FOLLOWED])
        # Each link's inertial torque, |M_i(q) q̈|, with q̈ from τ_model: M q̈ + C q̇ = τ_model + τ_g(q)
        # (C q̇ taken as inertia too: a bound), τ_g and M at the pose last evaluated (within
        # POSE_REFRESH_RAD: ≲ 1.2 N·m of τ_g, ≲ 0.04 N·m in the bound). No baseline: a still arm has none.
        acceleration = self._inverse_mass_matrix @ (model_torque + self._pose_gravity)
        np.abs(self._link_mass_matrices @ acceleration).sum(axis=0, out=terms[FOLLOWED:])
        if t > self._bucket_end:
            if self._bucket_end > -math.inf:
                self._finished.append(self._bucket_max)
                self._finished_max = np.max(self._finished, axis=0)
            self._bucket_end = t + self._bucket_s
            self._bucket_max = terms.copy()
        else:
            np.maximum(self._bucket_max, terms, out=self._bucket_max)
        recent = np.maximum(self._bucket_max, self._finished_max)
        bound = self._bound
        np.matmul(self._joint_weights, recent, out=bound[:NUM_JOINTS])
        bound[NUM_JOINTS:] = self._wrench_solver.wrench_bound(bound[:NUM_JOINTS])
        bound[NUM_JOINTS : NUM_JOINTS + 3] += self.pad_share * recent[NUM_JOINTS:_LINKS]
        return bound
