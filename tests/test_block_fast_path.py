"""validate_block's fast path (packed doubles read from the block's wire form, one comparison against every
bound) accepts exactly what the field by field checks accept, with the same values, and leaves every
refusal and its message to them."""

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from digitact.service.core import samples as samples_module
from digitact.service.core.errors import InvalidArgumentError
from digitact.service.core.samples import PhysicalRanges, _accepted_block, validate_block
from digitact_client.generated import digitact_pb2 as pb

OPTIONS = {"need_tau_measured": True, "need_tau_ext": False, "max_samples": 100}
JOINT_FIELDS = ("q", "v", "tau_measured", "tau_ext", "q_commanded")


@pytest.fixture(scope="module")
def ranges(model):
    return PhysicalRanges.from_model(model)


def _block(rng, n=10, fields=("q", "v", "tau_measured"), t0=1.0):
    arrays = {"t": t0 + np.arange(n) * 1e-3}
    for name in fields:
        arrays[name] = rng.uniform(-0.5, 0.5, (n, 7))
    return pb.SampleBlock(**{name: a.ravel().tolist() for name, a in arrays.items()}), arrays


@pytest.mark.parametrize(
    "fields", [("q", "tau_measured"), ("q", "v", "tau_measured"), JOINT_FIELDS, ("q", "tau_measured", "q_commanded")]
)
@pytest.mark.parametrize("n", [1, 3, 40])
def test_a_good_block_takes_the_fast_path_with_the_exact_values(fields, n, ranges):
    block, arrays = _block(np.random.default_rng(n), n, fields)
    batch = _accepted_block(block, n, 0.5, True, False, ranges)
    assert batch is not None
    for name in ("t", *JOINT_FIELDS):
        got = getattr(batch, name)
        if name in arrays:
            np.testing.assert_array_equal(got, arrays[name])  # bit for bit: the same doubles
            assert got.shape == arrays[name].shape and got.dtype == np.float64 and got.flags.writeable
        else:
            assert got is None


def test_a_block_sent_unpacked_or_with_an_unknown_field_reads_the_same(ranges):
    block, arrays = _block(np.random.default_rng(1), 3, ("q", "tau_measured"))
    # q written unpacked (one fixed64 per value, as a proto2-minded sender may), then an unknown field 15.
    unpacked = pb.SampleBlock(t=block.t, tau_measured=block.tau_measured).SerializeToString()
    unpacked += b"".join(bytes([2 << 3 | 1]) + struct.pack("<d", x) for x in arrays["q"].ravel())
    unpacked += bytes([15 << 3 | 0, 7])
    received = pb.SampleBlock.FromString(unpacked)
    batch = validate_block(received, None, **OPTIONS, ranges=ranges)
    np.testing.assert_array_equal(batch.q, arrays["q"])
    np.testing.assert_array_equal(batch.tau_measured, arrays["tau_measured"])
    # The unknown field sends it down the field by field path, which accepts it just the same.
    assert _accepted_block(received, 3, None, True, False, ranges) is None


BAD = [
    ("NaN in q", "q", (1, 2), float("nan"), r"^block.q\[9\]: not a finite number"),
    ("inf in v", "v", (0, 6), float("inf"), r"^block.v\[6\]: not a finite number"),
    ("-inf in tau", "tau_measured", (2, 0), -float("inf"), r"^block.tau_measured\[14\]: not a finite number"),
    ("q past its limit", "q", (2, 3), 9.0, r"^block.q\[17\]: 9 rad is outside"),
    ("v past 3x its limit", "v", (0, 0), 20.0, r"^block.v\[0\]: 20 rad/s is outside"),
    ("tau past 3x its limit", "tau_measured", (1, 6), 1e5, r"^block.tau_measured\[13\]: 1e\+05 N·m is outside"),
    ("t NaN", "t", (1,), float("nan"), r"^block.t\[1\]: not a finite number"),
    ("t backwards", "t", (2,), 0.0, r"^block.t\[2\]: time went backwards"),
    ("t far", "t", (0,), 2e10, r"^block.t\[0\]: 2e\+10 s is outside"),
    ("t step too short", "t", (1,), 1.0 + 1e-9, r"^block.t\[1\]: a step of"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "field", "where", "value", "message"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_value_is_left_to_the_checks_that_name_it(name, field, where, value, message, ranges):
    _, arrays = _block(np.random.default_rng(2), 3, ("q", "v", "tau_measured"))
    arrays[field][where] = value
    block = pb.SampleBlock(**{key: a.ravel().tolist() for key, a in arrays.items()})
    assert _accepted_block(block, 3, None, True, False, ranges) is None
    with pytest.raises(InvalidArgumentError, match=message):
        validate_block(block, None, **OPTIONS, ranges=ranges)


def test_without_ranges_only_non_finite_values_are_refused():
    _, arrays = _block(np.random.default_rng(3), 2, ("q", "tau_measured"))
    arrays["q"][1, 1] = 1e300  # no arm, but finite: accepted when no ranges are given
    block = pb.SampleBlock(**{key: a.ravel().tolist() for key, a in arrays.items()})
    assert validate_block(block, None, **OPTIONS).q[1, 1] == 1e300
    arrays["q"][1, 1] = float("inf")
    block = pb.SampleBlock(**{key: a.ravel().tolist() for key, a in arrays.items()})
    with pytest.raises(InvalidArgumentError, match=r"^block.q\[8\]: not a finite number"):
        validate_block(block, None, **OPTIONS)


def test_missing_or_short_fields_are_left_to_the_checks(ranges):
    _, arrays = _block(np.random.default_rng(4), 2, ("q", "tau_measured"))
    no_tau = pb.SampleBlock(t=arrays["t"].tolist(), q=arrays["q"].ravel().tolist())
    assert _accepted_block(no_tau, 2, None, True, False, ranges) is None
    with pytest.raises(InvalidArgumentError, match=r"^block.tau_measured: required"):
        validate_block(no_tau, None, **OPTIONS, ranges=ranges)
    short = pb.SampleBlock(t=arrays["t"].tolist(), q=arrays["q"].ravel().tolist()[:-1], tau_measured=[0.0] * 14)
    with pytest.raises(InvalidArgumentError, match=r"^block.q: 13 values for 2 samples"):
        validate_block(short, None, **OPTIONS, ranges=ranges)


# --- any block: the fast path and the field by field checks agree on everything -----------------------

BAD_VALUES = [float("nan"), float("inf"), -float("inf"), 1e300, -200.0, 9.0, 5e-324, -0.0]
BAD_STEPS = [1e-9, 0.0, -1e-3, float("nan"), float("inf")]


@st.composite
def blocks(draw):
    """A block (1–6 samples) mostly as a robot sends it, with now and then a bad value, step, length
    or field (about half of them pass), made from one drawn seed: hypothesis's own choices favour the
    rare branches."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = int(rng.integers(1, 7))
    steps = np.where(rng.random(n) < 0.03, rng.choice(BAD_STEPS, n), 1e-3)
    start = rng.choice([2e10, float("nan")]) if rng.random() < 0.03 else rng.choice([0.0, 1.7e9])
    fields = {}
    for name in ("q", "v", "tau_measured", "tau_ext", "q_commanded"):
        if name in ("q", "tau_measured") or rng.random() < 0.5:
            size = n * 7 if rng.random() > 0.03 else int(rng.integers(0, n * 7 + 2))  # now and then a bad length
            good = rng.uniform(-1.5, 1.5, size)
            fields[name] = np.where(rng.random(size) < 0.005, rng.choice(BAD_VALUES, size), good).tolist()
    last_t = rng.choice([1.7e9, 0.0]) if rng.random() < 0.05 else (None if rng.random() < 0.5 else -1.0)
    block = pb.SampleBlock(t=(start + np.cumsum(steps)).tolist(), **fields)
    return block, None if last_t is None else float(last_t), bool(rng.random() < 0.5), bool(rng.random() < 0.1)


def _outcome(block, last_t, need_tau_measured, need_tau_ext, ranges):
    try:
        batch = validate_block(
            block, last_t, need_tau_measured=need_tau_measured, need_tau_ext=need_tau_ext, max_samples=100,
            ranges=ranges,
        )  # fmt: skip
    except InvalidArgumentError as error:
        return ("refused", str(error))
    return ("accepted", tuple(None if a is None else a.tobytes() for a in batch._arrays()))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=blocks(), with_ranges=st.booleans())
def test_any_block_gets_the_same_answer_with_or_without_the_fast_path(case, with_ranges, ranges, monkeypatch):
    block, last_t, need_tau_measured, need_tau_ext = case
    bounds = ranges if with_ranges else None
    fast = _outcome(block, last_t, need_tau_measured, need_tau_ext, bounds)
    with monkeypatch.context() as patched:
        patched.setattr(samples_module, "_accepted_block", lambda *args: None)
        slow = _outcome(block, last_t, need_tau_measured, need_tau_ext, bounds)
    assert fast == slow
    with monkeypatch.context() as patched:  # the compiled check's numpy form (the loops off) agrees too
        patched.setattr(samples_module, "block_within", samples_module._block_within_numpy)
        assert _outcome(block, last_t, need_tau_measured, need_tau_ext, bounds) == fast
