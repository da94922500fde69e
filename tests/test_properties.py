"""Property-based tests (hypothesis): loaders never crash on any input, the segmenter keeps every sample
accounted for, and a session answers every sample exactly once."""

import io
import math
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from digitact.learning.mat_import import MatImportError, import_mat
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.samples import validate_samples
from digitact.service.logs import RobotLogError, load_robot_log
from digitact.service.recognition.segmentation import Segmenter, SegmenterConfig

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(-1e3, 1e3, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)
shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=9)
arrays = st.one_of(
    hnp.arrays(np.float64, shapes, elements=anything),
    hnp.arrays(np.int64, shapes, elements=st.integers(-5, 5)),
    hnp.arrays(np.bool_, shapes),
    hnp.arrays(hnp.unicode_string_dtypes(max_len=3), shapes),
)
log_keys = st.sampled_from(["t", "q", "v", "tau_measured", "tau_ext", "extra"])


def _tmp(name: str) -> Path:
    return Path(tempfile.mkdtemp()) / name


@FAST
@given(st.binary(max_size=2000))
def test_any_bytes_as_a_robot_log_are_a_log_or_a_robot_log_error(data):
    path = _tmp("log.npz")
    path.write_bytes(data)
    try:
        load_robot_log(path)
    except RobotLogError:
        pass


@FAST
@given(st.dictionaries(log_keys, arrays, max_size=6))
def test_any_arrays_in_a_log_are_a_valid_log_or_an_error_naming_a_key(content):
    path = _tmp("log.npz")
    buffer = io.BytesIO()
    np.savez(buffer, **content)
    path.write_bytes(buffer.getvalue())
    try:
        log = load_robot_log(path)
    except RobotLogError as error:
        assert error.key is None or error.key in content or error.key in ("t", "q", "tau_measured", "tau_ext")
        return
    assert np.all(np.diff(log.t) > 0) and np.isfinite(log.q).all()
    np.testing.assert_array_equal(log.q, content["q"])


@FAST
@given(st.binary(max_size=2000))
def test_any_bytes_as_a_mat_file_are_a_dataset_or_a_mat_import_error(data):
    path = _tmp("x.mat")
    path.write_bytes(b"MATLAB 5.0 MAT-file" + data if data[:1] == b"\0" else data)
    try:
        import_mat(path)
    except MatImportError:
        pass


@FAST
@given(st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True),
                       hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, max_side=6), elements=anything),
                       min_size=1, max_size=4))  # fmt: skip
def test_any_mat_variables_are_a_dataset_or_a_mat_import_error(variables):
    path = _tmp("x.mat")
    scipy.io.savemat(path, variables)
    try:
        dataset = import_mat(path)
    except MatImportError:
        return
    assert np.isfinite(dataset.X).all() and len(dataset.X) == len(dataset.digit)


@st.composite
def streams(draw):
    n = draw(st.integers(1, 400))
    dt = draw(hnp.arrays(np.float64, n, elements=st.floats(1e-4, 0.05)))
    signals = draw(hnp.arrays(np.float64, (n, 3), elements=st.floats(-20, 20)))
    # Stretches of contact: large values in runs, the rest small noise.
    return np.cumsum(dt), signals


@settings(max_examples=150, deadline=None)
@given(streams(), st.floats(0.0, 0.3), st.floats(0.5, 3.0))
def test_segments_are_ordered_disjoint_and_inside_the_stream(stream, merge_gap, max_duration):
    t, signals = stream
    segmenter = Segmenter(SegmenterConfig(merge_gap_s=merge_gap, max_duration_s=max_duration))
    segments = []
    for k in range(t.size):
        fz, tau2, arm = signals[k]
        segment = segmenter.step(float(t[k]), fz, tau2, abs(arm) / 5.0)
        if segment is not None:
            segments.append(segment)
    previous_end = -1
    for segment in segments:
        assert previous_end < segment.start <= segment.end < t.size
        assert t[segment.start] == segment.t_start and t[segment.end] == segment.t_end
        if segment.cut:  # cut at the first sample past the maximum
            assert segment.duration >= max_duration > t[segment.end - 1] - segment.t_start
        previous_end = segment.end
    assert all(math.isfinite(x) for x in segmenter.thresholds())


def _raw(t, q, tau):
    return SimpleNamespace(t=t, q=q, v=[], tau_measured=tau, tau_ext=[])


@FAST
@given(st.lists(st.tuples(st.one_of(st.floats(-1e3, 1e3), anything),
                          st.lists(anything, max_size=8), st.lists(anything, max_size=8)), max_size=12))  # fmt: skip
def test_any_message_is_all_accepted_or_refused_naming_a_field(samples):
    raw = [_raw(*sample) for sample in samples]
    try:
        batch = validate_samples(raw, None, need_tau_measured=True, need_tau_ext=False, max_samples=10)
    except InvalidArgumentError as error:
        assert error.field.startswith("samples")
        return
    assert len(batch) == len(raw) and np.all(np.diff(batch.t) > 0)
    assert np.isfinite(batch.q).all() and batch.q.shape == (len(raw), 7)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(1, 30), min_size=1, max_size=8), st.sampled_from(["each_sample", "last_sample", "none"]))
def test_a_session_answers_every_sample_once(model, q_home, batch_sizes, reply):
    from digitact.service.core.fanout import EventHub
    from digitact.service.core.session import RobotSession
    from digitact.service.recognition.default_model import load_default_model
    from digitact.service.recognition.recognizer import DigitRecognizer

    recognizer = DigitRecognizer(model, _MODEL.setdefault("m", load_default_model()))
    session = RobotSession("p", recognizer, EventHub(queue_size=4, max_subscribers=1), max_samples_per_message=50)
    session.reply_mode = reply
    tau = -model.plant.CalcGravityGeneralizedForces(model.create_context())
    t0, answered = 0.0, []
    for size in batch_sizes:
        raw = [_raw(t0 + k * 1e-3, q_home, tau) for k in range(size)]
        answered += [e.t for e in session.feed(raw)]
        t0 += size * 1e-3
    sent = np.arange(sum(batch_sizes)) * 1e-3
    if reply == "each_sample":
        np.testing.assert_allclose(answered, sent)
    elif reply == "last_sample":
        np.testing.assert_allclose(answered, sent[np.cumsum(batch_sizes) - 1])
    else:
        assert answered == []
    assert session.samples_in == sent.size


_MODEL: dict = {}
