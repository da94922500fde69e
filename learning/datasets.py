"""Simulated datasets: session logs of several writers, and the segmented digits ready for training.

``DatasetSpec`` says who writes what, how and where; ``generate_dataset``
plans the sessions, simulates them (full Drake world or fast path), passes
each through the sensor model, writes every session as a robot log with its
labels and ground truth, runs the online chain (the same the service uses)
over it, matches the touches it finds to the labels and writes the
segmented dataset: ``X`` (n_cases, 100, 13) with labels and metadata.

The dataset records how its segments were made (``FEATURES``). When that changes (a new resampling),
``cached_dataset`` runs the chain again over the stored session logs instead of simulating again.
"""

import hashlib
import json
import multiprocessing
import os
import threading
import time
import zipfile
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.math import RigidTransform

from digitact.clients.simulation.arm import ArmSimulationConfig
from digitact.clients.simulation.finger import FingerConfig
from digitact.clients.simulation.model_error import ModelErrorConfig, ModelPerturbation, draw_perturbation
from digitact.clients.simulation.poses import (
    HOME_FLANGE_ABC_DEG,
    HOME_FLANGE_XYZ_M,
    PoseClearance,
    UnreachablePoseError,
    flange_pose_from_kuka,
    solve_flange_pose,
)
from digitact.clients.simulation.sensors import STREAM_KINDS, SensorConfig, SensorModel, stream_sensor
from digitact.clients.simulation.sessions import (
    SessionConfig,
    SessionPlan,
    plan_session,
    session_labels,
    simulate_session,
)
from digitact.clients.simulation.writers import Variant, Writer
from digitact.service.logs import save_npz_atomic, validate_robot_log
from digitact.service.models import RobotModel
from digitact.service.recognition.online import CHANNEL_NAMES, PipelineConfig, Touch, touches_in_log
from digitact.service.recognition.resampling import RESAMPLING, SEGMENT_LENGTH, resample_segment

__all__ = [
    "FEATURES",
    "DatasetSpec",
    "cached_dataset",
    "extract_dataset",
    "generate_dataset",
    "load_session",
    "match_touches",
    "pose_set",
]

FEATURES = {
    "resampling": RESAMPLING,
    "chain": (
        "split observer, learnt noise floor, motion-aware, 4-sample window, mean isolation, baseline restart, "
        "model-error envelope"
    ),
}
"""How the segments in a dataset were made from the logs (the resampling, and the online chain's version:
change it when the chain finds or cuts touches differently); datasets older than this record said nothing."""
OLDEST_FEATURES = {"resampling": "linear-interpolation"}

POSE_RANGE_M = (0.150, 0.200, 0.100)  # the paper's random test poses: ± these around home


@dataclass
class DatasetSpec:
    """What to simulate."""

    users: int = 3
    per_digit: int = 10
    """Repetitions of each digit, per user and variant."""
    variants: list[Variant] = field(default_factory=lambda: [Variant()])
    poses: str = "home"
    """``home`` or ``random:N`` (N poses within the paper's ranges around home)."""
    seed: int = 0
    physics: str = "full"
    """``full`` (Drake world, finger with real contact) or ``fast`` (quasi-static)."""
    digits_per_session: int = 20
    first_user: int = 1
    """Writers are named user<first_user>, user<first_user + 1>, …: give held-out sets other names."""
    styles: Optional[list[str]] = None  # noqa: UP045 (Drake's YAML loader needs typing.Optional)
    """The writers' style families (``digits.STYLE_FAMILIES``); None: the training families, every one but
    ``digits.HELD_OUT_FAMILY``. Name that one alone for the "unseen style" sets."""
    writer_seed: int | None = None
    """Seed of the writers alone (None: from ``seed``): the same writers with fresh trials and poses."""
    sensor: SensorConfig = field(default_factory=SensorConfig)
    """The sensors' settings; each session overrides its kind of joint stream and its rate."""
    streams: list[str] = field(default_factory=lambda: list(STREAM_KINDS))
    """Kinds of joint stream (``sensors.STREAM_KINDS``), taken in turn by the sessions: every kind a
    real robot sends, so that a network trained on the data has seen them all."""
    rates_hz: Optional[list[float]] = field(  # noqa: UP045 (Drake's YAML loader needs typing.Optional)
        default_factory=lambda: [100.0, 200.0, 250.0, 500.0, 1000.0]
    )
    """Sample rates drawn per session [Hz] (FRI's 1–10 ms periods, Drake's iiwa driver's 5 ms, the
    paper's streams); None: ``sensor.rate_hz`` for every session."""
    model_error: Optional[ModelErrorConfig] = field(default_factory=ModelErrorConfig)  # noqa: UP045
    """How far each session's simulated robot is from the estimator's model (drawn per session);
    None for none."""
    session: SessionConfig = field(default_factory=SessionConfig)
    finger: FingerConfig = field(default_factory=FingerConfig)

    def __post_init__(self) -> None:
        if not self.streams or any(kind not in STREAM_KINDS for kind in self.streams):
            raise ValueError(f"streams must be a non-empty list of {', '.join(STREAM_KINDS)}; got {self.streams!r}")
        if self.rates_hz is not None and (
            not self.rates_hz or any(not 100.0 <= rate <= 1000.0 for rate in self.rates_hz)
        ):
            raise ValueError(f"rates_hz must be rates within 100..1000 Hz, got {self.rates_hz!r}")
        if self.physics not in ("full", "fast"):
            raise ValueError(f"physics must be full or fast, got {self.physics!r}")
        if self.users < 1 or self.per_digit < 1 or self.digits_per_session < 1:
            raise ValueError("users, per_digit and digits_per_session must be at least 1")
        pose_set_size(self.poses)


def pose_set_size(poses: str) -> int:
    """How many poses a ``--poses`` value names; ValueError if it names none."""
    if poses == "home":
        return 1
    if poses.startswith("random:"):
        try:
            n = int(poses.split(":", 1)[1])
        except ValueError:
            n = 0
        if n >= 1:
            return n
    raise ValueError(f"poses must be 'home' or 'random:N' with N >= 1, got {poses!r}")


def pose_set(model: RobotModel, poses: str, rng: np.random.Generator) -> list[tuple[str, np.ndarray]]:
    """(name, q) of each pose: the home pose, or random flange offsets within the paper's ranges.

    Offsets our model cannot reach with the home orientation, or only with the arm touching itself or
    a joint within 0.1 rad of its limit, are drawn again.
    """
    X_home = flange_pose_from_kuka(HOME_FLANGE_XYZ_M, HOME_FLANGE_ABC_DEG)
    q_home = solve_flange_pose(model, X_home)
    if poses == "home":
        return [("home", q_home)]
    out = []
    clearance = PoseClearance(model.config)
    margin = 0.1  # rad from the joint limits: the impedance controller needs room
    while len(out) < pose_set_size(poses):
        offset = rng.uniform(-1.0, 1.0, size=3) * np.asarray(POSE_RANGE_M)
        X = RigidTransform(X_home.rotation(), X_home.translation() + offset)
        try:
            q = solve_flange_pose(model, X, q_preferred=q_home, attempts=4)
        except UnreachablePoseError:
            continue
        near_limit = np.any(q < model.position_lower + margin) or np.any(q > model.position_upper - margin)
        if near_limit or clearance(q) < 0.01:
            continue
        name = "offset({:+.0f},{:+.0f},{:+.0f})mm".format(*(offset * 1e3))
        out.append((name, q))
    return out


def match_touches(touches: list[Touch], t_start: np.ndarray, t_end: np.ndarray) -> list[int | None]:
    """For each labelled digit, the index of the detected digit touch overlapping it most (≥ half), or None."""
    matches: list[int | None] = []
    taken: set[int] = set()
    for start, end in zip(t_start, t_end, strict=True):
        best, best_overlap = None, 0.0
        for i, touch in enumerate(touches):
            if not touch.is_digit or i in taken:
                continue
            overlap = min(end, touch.segment.t_end) - max(start, touch.segment.t_start)
            if overlap > best_overlap:
                best, best_overlap = i, overlap
        if best is not None and best_overlap >= 0.5 * (end - start):
            taken.add(best)
            matches.append(best)
        else:
            matches.append(None)
    return matches


def _sessions(spec: DatasetSpec, poses, rng: np.random.Generator):
    """(writer, pose name, q, [(digit, variant)]) for every session."""
    writer_rng = rng if spec.writer_seed is None else np.random.default_rng(spec.writer_seed)
    writers = [Writer.random(f"user{spec.first_user + u}", writer_rng, families=spec.styles) for u in range(spec.users)]
    for writer in writers:
        items = [(d, v) for v in spec.variants for d in range(10) for _ in range(spec.per_digit)]
        order = rng.permutation(len(items))
        items = [items[i] for i in order]
        # Spread the writer's digits over the poses, then cut into sessions.
        for p, (pose_name, q) in enumerate(poses):
            mine = items[p :: len(poses)]
            for s in range(0, len(mine), spec.digits_per_session):
                yield writer, pose_name, q, mine[s : s + spec.digits_per_session]


CASE_FIELDS = (
    "X",
    "digit",
    "variant",
    "reversed",
    "angle",
    "user",
    "pose",
    "session",
    "t_start",
    "t_end",
    "stream",
    "rate",
    "style",
)


@dataclass
class _SessionJob:
    """One session to simulate: everything random is drawn beforehand, so any process gives the same log."""

    index: int
    plan: SessionPlan
    sensor_seed: int
    spec: DatasetSpec
    out: Path
    sensor: SensorConfig
    """The session's sensors: the spec's, with its kind of stream and rate."""
    stream: str
    perturbation: ModelPerturbation | None


def _job_labels(job: _SessionJob) -> dict[str, np.ndarray]:
    """What ``job``'s session file labels it with: the plan's labels, the kind of stream and its rate,
    the model error, and ``job_key``, which says what the file was simulated from (``_job_key``)."""
    labels = session_labels(job.plan) | {
        "stream_kind": np.array(job.stream),
        "stream_rate_hz": np.array(job.sensor.rate_hz),
    }
    if job.perturbation is not None:
        labels["model_error_true"] = job.perturbation.as_array()
    return labels | {"job_key": np.array(_job_key(job, labels))}


def _job_key(job: _SessionJob, labels: dict[str, np.ndarray]) -> str:
    """SHA-256 over everything a session is simulated from that is known before simulating it: the
    dataset's spec, the session's index, sensors and sensor seed, and its labels (the plan drawn)."""
    digest = hashlib.sha256()
    header = {
        "spec": _jsonable(asdict(job.spec)),
        "index": job.index,
        "sensor": _jsonable(asdict(job.sensor)),
        "sensor_seed": job.sensor_seed,
    }
    digest.update(json.dumps(header, sort_keys=True).encode())
    for key in sorted(labels):
        value = np.ascontiguousarray(labels[key])
        digest.update(f"{key}:{value.dtype.str}:{value.shape}".encode())
        digest.update(value.tobytes() if value.dtype != object else repr(value.tolist()).encode())
    return digest.hexdigest()


def _stored_session(path: Path, key: str) -> tuple[dict, dict] | None:
    """(log, labels) of the session file at ``path`` when it was simulated from the job whose key is
    ``key``; None when there is none, it is unreadable or it was made from something else."""
    if not path.is_file():
        return None
    try:
        log, labels = load_session(path)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return None  # a file cut short before atomic writes, or not ours: simulated again
    return (log, labels) if str(labels.get("job_key", "")) == key else None


def _run_session(job: _SessionJob, meshcat=None) -> tuple[dict[str, list], dict[str, int]]:
    """Simulates ``job``, writes its log and segments it: (cases, counts by SESSION_COUNTS). A session
    file already written from the same job (an interrupted run's) is segmented instead of simulated
    again; with ``meshcat`` the session is always simulated (to be watched)."""
    path = job.out / "sessions" / f"session_{job.index:04d}.npz"
    labels = _job_labels(job)
    stored = None if meshcat is not None else _stored_session(path, str(labels["job_key"]))
    if stored is not None:
        return _segment_session(*stored, job.index)
    spec = job.spec
    clean = simulate_session(
        job.plan,
        fast=spec.physics == "fast",
        config=spec.session,
        arm_config=ArmSimulationConfig(),
        finger_config=spec.finger,
        meshcat=meshcat,
        realtime_rate=1.0 if meshcat is not None else 0.0,
        perturbation=job.perturbation,
    )
    plan = job.plan
    touches_s = np.array([(d.start_s, d.end_s) for d in plan.digits] + [(x.start_s, x.end_s) for x in plan.touches])
    sensor = SensorModel(job.sensor, seed=job.sensor_seed)
    log = sensor.apply(clean, touches_s=touches_s.reshape(-1, 2), tau_ext_true=clean["tau_ext_true"])
    log.pop("tau_drive", None)  # what the drives applied: not a sensor reading, and 1/5 of the file
    save_npz_atomic(path, {**log, **labels})
    return _segment_session(log, labels, job.index)


SESSION_COUNTS = (
    "digits_drawn",
    "missed",
    "spurious",
    "arm_touches",
    "arm_touches_found",
    "arm_touches_right_link",
    "digits_on_arm_or_motion",
)
"""What each session adds up (the dataset's summary holds their sums): digits drawn, missed (no digit
touch found for them) and spurious (digit touches that match no drawn digit); hands on the arm
(taps, double taps, pushes), those the chain found (a touch that is no digit over it), and on the
labelled link; digit touches during a hand on the arm or an arm motion (counted as spurious too)."""


def _overlaps(touch: Touch, start: float, end: float, margin: float = 0.05) -> bool:
    return touch.segment.t_start <= end + margin and touch.segment.t_end >= start - margin


def _segment_session(log: dict, labels: dict, index: int) -> tuple[dict[str, list], dict[str, int]]:
    """Runs the online chain over one session's ``log`` and keeps the digits matching its ``labels``:
    (cases, counts by SESSION_COUNTS)."""
    touches = touches_in_log(_robot_model(), validate_robot_log(log), PipelineConfig())
    matches = match_touches(touches, labels["label_t_start"], labels["label_t_end"])
    used = {m for m in matches if m is not None}
    spurious = [touch for i, touch in enumerate(touches) if touch.is_digit and i not in used]
    counts = dict.fromkeys(SESSION_COUNTS, 0)
    counts |= {"digits_drawn": len(matches), "missed": matches.count(None), "spurious": len(spurious)}
    for start, end, link in zip(labels["touch_t_start"], labels["touch_t_end"], labels["touch_link"], strict=True):
        over = [touch for touch in touches if not touch.is_digit and _overlaps(touch, start, end)]
        counts["arm_touches"] += 1
        counts["arm_touches_found"] += bool(over)
        links = Counter(touch.contact_link for touch in over)
        counts["arm_touches_right_link"] += bool(over) and links.most_common(1)[0][0] == int(link)
    busy = [*zip(labels["touch_t_start"], labels["touch_t_end"], strict=True)]
    busy += [*zip(labels["motion_t_start"], labels["motion_t_end"], strict=True)]
    counts["digits_on_arm_or_motion"] = sum(any(_overlaps(t, a, b, 0.0) for a, b in busy) for t in spurious)
    cases: dict[str, list] = {k: [] for k in CASE_FIELDS}
    for j, match in enumerate(matches):
        if match is None:
            continue
        touch = touches[match]
        cases["X"].append(resample_segment(touch.t, touch.channels, SEGMENT_LENGTH).astype(np.float32))
        cases["digit"].append(int(labels["label_digit"][j]))
        cases["variant"].append(str(labels["label_variant"][j]))
        cases["reversed"].append(bool(labels["label_reversed"][j]))
        cases["angle"].append(float(labels["label_angle_deg"][j]))
        cases["user"].append(str(labels["label_user"][j]))
        cases["pose"].append(str(labels["pose_name"]))
        cases["session"].append(index)
        cases["t_start"].append(touch.segment.t_start)
        cases["t_end"].append(touch.segment.t_end)
        # Sessions written before these were recorded: exact joints at one rate, the one style there was.
        cases["stream"].append(str(labels.get("stream_kind", "exact")))
        cases["rate"].append(float(labels.get("stream_rate_hz", np.nan)))
        cases["style"].append(str(labels["label_style"][j]) if "label_style" in labels else "")
    return cases, counts


LABEL_KEYS = ("label_", "touch_", "motion_", "pose_", "stream_", "model_error_", "job_")


def load_session(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(robot log, labels) of a session file written by ``generate_dataset`` (``sessions/session_NNNN.npz``)."""
    with np.load(path) as data:
        stored = {key: data[key] for key in data.files}
    labels = {key: value for key, value in stored.items() if key.startswith(LABEL_KEYS)}
    log = {key: value for key, value in stored.items() if key not in labels}
    return log, labels


def _segment_stored_session(path: Path) -> tuple[dict[str, list], dict[str, int]]:
    """``_segment_session`` of a session file written by ``_run_session``."""
    log, labels = load_session(path)
    return _segment_session(log, labels, int(path.stem.rsplit("_", 1)[1]))


def _exit_with_parent(parent_pid: int) -> None:
    """In a worker: end this process when the one that started it is gone (killed, not shut down),
    instead of lingering with a half-sent result."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


_MODEL: RobotModel | None = None


def _robot_model() -> RobotModel:
    """The plant, built once per process (a worker segments many sessions)."""
    global _MODEL
    if _MODEL is None:
        _MODEL = RobotModel()
    return _MODEL


def generate_dataset(
    spec: DatasetSpec,
    out_dir: str | Path,
    *,
    progress: Callable[[int, int], None] | None = None,
    meshcat=None,
    workers: int = 1,
) -> dict:
    """Writes ``out_dir/sessions/session_NNNN.npz`` and ``out_dir/dataset.npz``; returns a summary.
    Session files already there from the same spec (a run interrupted part way) are read, not
    simulated again (each file's ``job_key`` says what it was simulated from).

    ``progress(done, total)`` is called after each session (digits done / total). With a
    ``meshcat``, the full simulation is shown there in real time. ``workers`` > 1 simulates sessions
    in that many processes; the dataset is the same as with one.
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    out = Path(out_dir)
    jobs, pose_names = _session_jobs(spec, out)
    total = sum(len(job.plan.digits) for job in jobs)
    summary = {"sessions": len(jobs), "poses": pose_names, "spec": _jsonable(asdict(spec))}
    return _collect(_run_session, jobs, total, out, summary, progress=progress, meshcat=meshcat, workers=workers)


def _session_jobs(spec: DatasetSpec, out: Path) -> tuple[list[_SessionJob], list[str]]:
    """(every session of ``spec`` to simulate into ``out``, the poses' names): all drawn here, in order."""
    rng = np.random.default_rng(spec.seed)
    poses = pose_set(_robot_model(), spec.poses, rng)
    sessions = list(_sessions(spec, poses, rng))  # all of it first: it draws from rng too
    jobs = []
    for index, (writer, pose_name, q, items) in enumerate(sessions):
        # Plan, sensor seed, rate and model error drawn in this order, session by session, whatever
        # the number of workers.
        plan = plan_session(writer, items, q, rng, pose_name=pose_name, config=spec.session)
        sensor_seed = int(rng.integers(2**31))
        rate = None if spec.rates_hz is None else float(rng.choice(spec.rates_hz))
        stream = spec.streams[index % len(spec.streams)]
        perturbation = None if spec.model_error is None else draw_perturbation(spec.model_error, rng)
        sensor = stream_sensor(spec.sensor, stream, rate)
        jobs.append(_SessionJob(index, plan, sensor_seed, spec, out, sensor, stream, perturbation))
    return jobs, [name for name, _ in poses]


def extract_dataset(
    folder: str | Path, *, progress: Callable[[int, int], None] | None = None, workers: int = 1
) -> dict:
    """Rewrites ``folder/dataset.npz`` from the session logs beside it, with today's chain (``FEATURES``),
    nothing simulated; returns the new summary. ``folder`` must hold a dataset written by
    ``generate_dataset`` and all its sessions."""
    out = Path(folder)
    with np.load(out / "dataset.npz") as data:
        old = json.loads(str(data["metadata"]))
    paths = [out / "sessions" / f"session_{index:04d}.npz" for index in range(old["sessions"])]
    missing = [path.name for path in paths if not path.is_file()]
    if missing:
        raise FileNotFoundError(f"{out}: {len(missing)} session logs missing (first: {missing[0]})")
    summary = {key: old[key] for key in ("sessions", "poses", "spec")}
    return _collect(
        _segment_stored_session, paths, old["digits_drawn"], out, summary, progress=progress, workers=workers
    )


def _collect(run, jobs: list, total: int, out: Path, summary: dict, *, progress, workers: int, meshcat=None) -> dict:
    """Runs ``run`` on every job (in ``workers`` processes), gathers the cases in job order and writes
    ``out/dataset.npz`` with ``summary`` completed; returns the summary."""
    cases: dict[str, list] = {k: [] for k in CASE_FIELDS}
    counts = dict.fromkeys(SESSION_COUNTS, 0)
    if workers == 1 or meshcat is not None or len(jobs) < 2:
        results = (run(job, meshcat) if meshcat is not None else run(job) for job in jobs)
        pool = None
    else:
        # spawn, not fork: Drake and torch may hold threads in this process.
        pool = ProcessPoolExecutor(
            min(workers, len(jobs)),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        )
        results = pool.map(run, jobs)  # in job order
    try:
        for session_cases, session_counts in results:
            for key in CASE_FIELDS:
                cases[key].extend(session_cases[key])
            for key in SESSION_COUNTS:
                counts[key] += session_counts[key]
            if progress is not None:
                progress(counts["digits_drawn"], total)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)

    summary = {"cases": len(cases["X"]), **counts, "digits_drawn": total, **summary, "features": FEATURES}
    X = np.stack(cases["X"]) if cases["X"] else np.zeros((0, SEGMENT_LENGTH, len(CHANNEL_NAMES)), np.float32)
    save_npz_atomic(
        out / "dataset.npz",
        {
            "X": X,
            "digit": np.array(cases["digit"], dtype=np.int64),
            "variant": np.array(cases["variant"], dtype=str),
            "reversed": np.array(cases["reversed"], dtype=bool),
            "angle_deg": np.array(cases["angle"], dtype=float),
            "user": np.array(cases["user"], dtype=str),
            "pose": np.array(cases["pose"], dtype=str),
            "session": np.array(cases["session"], dtype=np.int64),
            "t_start": np.array(cases["t_start"], dtype=float),
            "t_end": np.array(cases["t_end"], dtype=float),
            "stream": np.array(cases["stream"], dtype=str),
            "rate_hz": np.array(cases["rate"], dtype=float),
            "style": np.array(cases["style"], dtype=str),
            "channels": np.array(CHANNEL_NAMES, dtype=str),
            "metadata": np.array(json.dumps(summary)),
        },
    )
    return summary


def cached_dataset(spec: DatasetSpec, folder: str | Path, *, workers: int = 1, progress=None) -> dict[str, np.ndarray]:
    """The arrays of ``folder/dataset.npz``, simulated first unless the folder holds one made from ``spec``.

    A dataset made from another spec (another scale, seed or writers) is simulated again, not reused;
    one made from ``spec`` with other ``FEATURES`` is segmented again from its session logs."""
    path = Path(folder) / "dataset.npz"
    wanted = json.loads(json.dumps(_jsonable(asdict(spec))))  # as the file stores it

    def load() -> tuple[dict[str, np.ndarray], dict]:
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
        return arrays, json.loads(str(arrays["metadata"]))

    if path.is_file():
        arrays, metadata = load()
        if metadata.get("spec") == wanted:
            if metadata.get("features", OLDEST_FEATURES) == FEATURES:
                return arrays
            try:
                if progress is not None:
                    progress(f"segmenting {folder} again from its session logs ({FEATURES})")
                extract_dataset(folder, workers=workers)
                return load()[0]
            except FileNotFoundError as error:
                if progress is not None:
                    progress(f"{error}: simulating again")
    if progress is not None:
        progress(f"simulating {folder}")
    generate_dataset(spec, folder, workers=workers)
    arrays, metadata = load()
    if metadata.get("spec") != wanted:
        raise RuntimeError(f"{path}: the dataset written does not match its spec")
    return arrays


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value
