"""The chain's samples in which nothing happens, stepped at once: baseline, noise learning, segmentation.

Most of a robot's samples are quiet: the arm holds still, and either nothing touches it or a touch goes
on without ending. For each of them ``OnlinePipeline`` would step the baseline, learn the joints' and
the segmenter's idle noise (or keep the touch's samples), work out the arm level and find that nothing
starts or ends: a dozen small numpy operations per sample, which cost more than the observer's own
(issue 19). ``advance_quiet`` does the same arithmetic for a run of such samples in one compiled loop
and stops at the first sample that needs the general path: one that moves, that is due a resum of the
detection window, that would start, end or confirm a touch, or that the caller is due to act on (the
state is set back to before it, and the general path takes it). With the compiled loops off
(``service.compiled``) the chain takes no quiet runs: in plain Python the loop costs more than numpy.

The operations, and their order, are those of ``SlidingBaseline.step``, ``Segmenter.step`` and
``OnlinePipeline._advance_sample``, element by element, so every number is theirs bit for bit (no
fused multiply-adds, no reassociation: ``service.compiled``); tests/test_quiet_run.py checks
the chain with and without quiet runs, and the compiled loop against the plain one.

numba compiles the loop on its first use in a process (about 12 s on this machine) and caches it
beside this file (``__pycache__``); a later process loads it in about 0.4 s. ``compiled.warm_up`` does
that at a server's startup.
"""

import math

import numpy as np

from digitact.service.compiled import COMPILED, compiled, warms_up

__all__ = ["COMPILED", "advance_quiet"]

# Indices into the state vectors the caller packs (see OnlinePipeline._advance_quiet).
B_HEAD, B_SPLIT, B_TAIL, B_READY = 0, 1, 2, 3
W_HEAD, W_TAIL = 0, 1
S_K, S_T_PREV, S_HAS_T_PREV, S_VAR_FZ, S_VAR_TAU2, S_HAS_VAR, S_FZ_ON, S_TAU2_ON, S_ABOVE_RELEASE = range(9)
S_UNTIL_RESUM, J_HAS_VAR, J_NOISE_T, J_HAS_NOISE_T, S_T_LAST = range(9, 14)
# A touch in progress: the segmenter's start and last sample above the release level, when the touch
# is confirmed, the caller's next due time, and how many samples the touch holds.
S_ACTIVE, S_START_T, S_LAST_K, S_LAST_T, S_CONFIRMED, S_TOUCH_T0, S_DUE_T, S_TOUCH_N = range(14, 22)
STATE_SIZE = 22
P_GUARD, P_WINDOW, P_REFILL, P_SMOOTHING, P_LEAST, P_RELEASE, P_NOISE_TC = range(7)
P_K_SIGMA, P_FZ_FLOOR, P_TAU2_FLOOR, P_FZ_FIXED, P_TAU2_FIXED, P_K_SIGMA2 = range(7, 13)
P_MAX_DURATION, P_MERGE_GAP, P_ONSET = range(13, 16)
PARAMS_SIZE = 16
FZ, TAU2, NUM_JOINTS = 9, 1, 7


def _advance_quiet(
    t: np.ndarray,
    raw: np.ndarray,
    motion: np.ndarray,
    q: np.ndarray,
    start: int,
    stop: int,
    corrected: np.ndarray,
    b_times: np.ndarray,
    b_values: np.ndarray,
    b_index: np.ndarray,
    b_sum: np.ndarray,
    b_value: np.ndarray,
    window: np.ndarray,
    w_index: np.ndarray,
    w_sums: np.ndarray,
    j_var: np.ndarray,
    j_level2: np.ndarray,
    j_threshold2: np.ndarray,
    touch_t: np.ndarray,
    touch_x: np.ndarray,
    touch_q: np.ndarray,
    state: np.ndarray,
    params: np.ndarray,
) -> int:
    """Steps samples ``start``.. of a block (``t`` (n,), ``raw`` (n, 13), ``motion`` (n,), ``q`` (n, 7))
    while they are quiet, writing their corrected channels into ``corrected`` (n, 13), a touch's
    samples into ``touch_*`` and the state arrays in place. Returns the first sample not taken: one
    that moves, that is due the window's resum, or that would start, end, confirm or be due the
    caller in a touch (the state is then set back to before it: the general path takes it)."""
    guard_s, window_s, refill_s = params[P_GUARD], params[P_WINDOW], params[P_REFILL]
    smoothing_s, least, release = params[P_SMOOTHING], int(params[P_LEAST]), params[P_RELEASE]
    noise_tc, k_sigma, k_sigma2 = params[P_NOISE_TC], params[P_K_SIGMA], params[P_K_SIGMA2]
    channels = raw.shape[1]
    tau2 = np.empty(NUM_JOINTS)
    # The state before each sample, to set it back when the sample turns out to need the general path.
    saved_b_index, saved_b_sum, saved_b_value = b_index.copy(), b_sum.copy(), b_value.copy()
    saved_w_index, saved_w_sums = w_index.copy(), w_sums.copy()
    saved_j_var, saved_j_level2, saved_state = j_var.copy(), j_level2.copy(), state.copy()
    stopped = False
    k = start
    while k < stop:
        if motion[k] > 0.0 or state[S_UNTIL_RESUM] <= 1.0:
            return k  # moving, or the window's sums are due an exact recomputation: the general path
        t_k = t[k]
        touching = state[S_ACTIVE] != 0.0
        if touching and (
            t_k >= state[S_DUE_T] or (state[S_CONFIRMED] == 0.0 and t_k - state[S_TOUCH_T0] >= params[P_ONSET])
        ):
            return k  # the caller acts here (the touch's place is due), or the touch is confirmed here
        saved_b_index[:], saved_b_sum[:], saved_b_value[:] = b_index, b_sum, b_value
        saved_w_index[:], saved_w_sums[:] = w_index, w_sums
        saved_j_var[:], saved_j_level2[:], saved_state[:] = j_var, j_level2, state
        state[S_T_LAST] = t_k
        if touching:
            # SlidingBaseline.step, frozen: the guard's samples dropped, the value kept.
            b_index[B_TAIL] = b_index[B_SPLIT]
        else:
            # SlidingBaseline.step.
            tail = b_index[B_TAIL]
            b_times[tail] = t_k
            for c in range(channels):
                b_values[tail, c] = raw[k, c]
            tail += 1
            b_index[B_TAIL] = tail
            guard_edge = t_k - guard_s
            split = b_index[B_SPLIT]
            while split < tail and b_times[split] <= guard_edge:
                for c in range(channels):
                    b_sum[c] += b_values[split, c]
                split += 1
            b_index[B_SPLIT] = split
            window_edge = guard_edge - window_s
            head = b_index[B_HEAD]
            while head < split and b_times[head] < window_edge:
                for c in range(channels):
                    b_sum[c] -= b_values[head, c]
                head += 1
            b_index[B_HEAD] = head
            if head < split and b_times[split - 1] - b_times[head] >= refill_s:
                count = split - head
                for c in range(channels):
                    b_value[c] = b_sum[c] / count
                b_index[B_READY] = 1
        for c in range(channels):
            corrected[k, c] = raw[k, c] - b_value[c]
        k += 1
        if b_index[B_READY] == 0:
            continue  # no baseline yet: nothing is segmented
        # The joints' idle noise (_learn_joint_noise), unless a touch is on or the last sample was a
        # light press.
        for j in range(NUM_JOINTS):
            tau2[j] = corrected[k - 1, j] * corrected[k - 1, j]
        if not touching and state[S_ABOVE_RELEASE] == 0.0:
            dt = t_k - state[J_NOISE_T] if state[J_HAS_NOISE_T] != 0.0 else 0.0
            state[J_NOISE_T], state[J_HAS_NOISE_T] = t_k, 1.0
            if state[J_HAS_VAR] == 0.0:
                for j in range(NUM_JOINTS):
                    j_var[j] = tau2[j]
                state[J_HAS_VAR] = 1.0
            else:
                weight = dt / noise_tc
                if weight > 1.0:  # min(dt / tc, 1.0), NaN kept as min keeps it
                    weight = 1.0
                for j in range(NUM_JOINTS):
                    j_var[j] = j_var[j] + weight * (tau2[j] - j_var[j])
            for j in range(NUM_JOINTS):
                level = k_sigma2 * j_var[j]
                # np.maximum: NaN wins.
                j_level2[j] = level if (level != level or not j_threshold2[j] >= level) else j_threshold2[j]
        else:
            state[J_NOISE_T], state[J_HAS_NOISE_T] = t_k, 1.0
        # The arm level: √(max_j τ_j² / level_j²), the first of equal maxima as Python's max takes it.
        largest = tau2[0] / j_level2[0]
        for j in range(1, NUM_JOINTS):
            ratio = tau2[j] / j_level2[j]
            if ratio > largest:
                largest = ratio
        arm = math.sqrt(largest)
        # Segmenter.step: its counters and the detection window's means.
        state[S_K] += 1.0
        seg_dt = t_k - state[S_T_PREV] if state[S_HAS_T_PREV] != 0.0 else 0.0
        state[S_T_PREV], state[S_HAS_T_PREV] = t_k, 1.0
        fz, tau2_k = corrected[k - 1, FZ], corrected[k - 1, TAU2]
        w_tail = w_index[W_TAIL]
        window[w_tail, 0], window[w_tail, 1], window[w_tail, 2], window[w_tail, 3] = t_k, fz, tau2_k, arm
        w_tail += 1
        w_index[W_TAIL] = w_tail
        w_sums[0] += fz
        w_sums[1] += tau2_k
        w_sums[2] += arm
        window_start = t_k - smoothing_s
        w_head = w_index[W_HEAD]
        while w_tail - w_head > least and window[w_head, 0] <= window_start:
            w_sums[0] -= window[w_head, 1]
            w_sums[1] -= window[w_head, 2]
            w_sums[2] -= window[w_head, 3]
            w_head += 1
        w_index[W_HEAD] = w_head
        state[S_UNTIL_RESUM] -= 1.0
        n = w_tail - w_head
        fz, tau2_k, arm = w_sums[0] / n, w_sums[1] / n, w_sums[2] / n
        fz_on, tau2_on = state[S_FZ_ON], state[S_TAU2_ON]
        if touching:
            # The active branch: the last sample above the release level; an end (the merge gap
            # passed, or the cut) is the general path's.
            if abs(fz) > release * fz_on or abs(tau2_k) > release * tau2_on or arm > release:
                state[S_LAST_K], state[S_LAST_T] = state[S_K], t_k
            if t_k - state[S_START_T] >= params[P_MAX_DURATION] or t_k - state[S_LAST_T] > params[P_MERGE_GAP]:
                stopped = True  # the touch ends here
                break
            # TouchSamples.append.
            n_touch = int(state[S_TOUCH_N])
            touch_t[n_touch] = t_k
            for c in range(channels):
                touch_x[n_touch, c] = corrected[k - 1, c]
            for j in range(NUM_JOINTS):
                touch_q[n_touch, j] = q[k - 1, j]
            state[S_TOUCH_N] = n_touch + 1
            continue
        above_start = abs(fz) > fz_on or abs(tau2_k) > tau2_on or arm > 1.0
        light = abs(fz) > release * fz_on
        state[S_ABOVE_RELEASE] = 1.0 if (light and not above_start) else 0.0
        if above_start:
            stopped = True  # a touch starts here
            break
        if not light:
            # Segmenter._learn_noise and _update_thresholds.
            if state[S_HAS_VAR] == 0.0:
                state[S_VAR_FZ], state[S_VAR_TAU2], state[S_HAS_VAR] = fz * fz, tau2_k * tau2_k, 1.0
            else:
                weight = seg_dt / noise_tc
                if weight > 1.0:
                    weight = 1.0
                v_fz, v_tau2 = state[S_VAR_FZ], state[S_VAR_TAU2]
                state[S_VAR_FZ] = v_fz + weight * (fz * fz - v_fz)
                state[S_VAR_TAU2] = v_tau2 + weight * (tau2_k * tau2_k - v_tau2)
            # _update_thresholds: a fixed threshold unless NaN (none), else max(k σ, floor), the first of
            # the two unless the floor is larger (Python's max).
            for slot, fixed, floor, variance in (
                (S_FZ_ON, params[P_FZ_FIXED], params[P_FZ_FLOOR], state[S_VAR_FZ]),
                (S_TAU2_ON, params[P_TAU2_FIXED], params[P_TAU2_FLOOR], state[S_VAR_TAU2]),
            ):
                if fixed == fixed:
                    state[slot] = fixed
                else:
                    value = k_sigma * math.sqrt(variance)
                    state[slot] = floor if floor > value else value
    if stopped:
        # The sample k − 1 needs the general path: the state back to before it, which takes it from there.
        b_index[:], b_sum[:], b_value[:] = saved_b_index, saved_b_sum, saved_b_value
        w_index[:], w_sums[:] = saved_w_index, saved_w_sums
        j_var[:], j_level2[:], state[:] = saved_j_var, saved_j_level2, saved_state
        return k - 1
    return k


_A1, _A2 = "float64[:]", "float64[:, :]"
advance_quiet = compiled(
    f"int64({_A1}, {_A2}, {_A1}, {_A2}, int64, int64, {_A2}, "  # t, raw, motion, q, start, stop, corrected
    f"{_A1}, {_A2}, int64[:], {_A1}, {_A1}, "  # the baseline's times, values, index, sum, value
    f"{_A2}, int64[:], {_A1}, "  # the detection window, its index and sums
    f"{_A1}, {_A1}, {_A1}, {_A1}, {_A2}, {_A2}, {_A1}, {_A1})"  # joints, the touch's buffers, state, params
)(_advance_quiet)


@warms_up
def _warm_up_advance_quiet() -> None:
    """``advance_quiet`` with a run of one idle sample."""
    channels = 13
    state, params = np.zeros(STATE_SIZE), np.zeros(PARAMS_SIZE)
    state[S_UNTIL_RESUM] = 2.0
    params[P_FZ_FIXED] = params[P_TAU2_FIXED] = math.nan
    params[P_NOISE_TC] = 1.0
    advance_quiet(
        np.zeros(1), np.zeros((1, channels)), np.zeros(1), np.zeros((1, NUM_JOINTS)), 0, 1,
        np.zeros((1, channels)), np.zeros(2), np.zeros((2, channels)), np.zeros(4, np.int64),
        np.zeros(channels), np.zeros(channels), np.zeros((2, 4)), np.zeros(2, np.int64), np.zeros(3),
        np.zeros(NUM_JOINTS), np.ones(NUM_JOINTS), np.ones(NUM_JOINTS),
        np.zeros(1), np.zeros((1, channels)), np.zeros((1, NUM_JOINTS)), state, params,
    )  # fmt: skip
