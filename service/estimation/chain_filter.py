"""A critically damped low-pass of any order whose state carries the filtered signal's derivatives.

``ChainFilter`` runs n identical first-order lags in series, H(s) = ωⁿ/(s + ω)ⁿ,
on m channels at once. With x₁ … xₙ the stages' outputs, y = xₙ = H[u] and

    ẏ = ω (xₙ₋₁ − xₙ) = H[u̇],      ÿ = ω² (xₙ₋₂ − 2xₙ₋₁ + xₙ) = H[ü],

so one pass over joint positions gives a position, a velocity and an
acceleration that are the *same* filter applied to q, q̇ and q̈, with no
numerical differentiation: the noise of q is amplified by |s² H(s)|, which
falls off as ω⁴/|s|² for n = 4 instead of growing. The same H applied to
another signal (a torque) stays in step with them exactly, which is what the
split estimator (``split_observer``) relies on while the arm moves.

Each step is the exact discretization of the chain for an input that runs
linearly from one sample to the next (first-order hold, ``chain_coefficients``),
so non-uniform and dropped samples are handled without approximation. A held
(staircase) input would not do: the second derivative of a staircase is a
train of doublets, and H of it drifts out of step with H applied to another
held signal as ω·dt grows (measured: 1 N·m on a swinging arm at 15 Hz and
100 samples/s); with linear pieces the mismatch is of order (ω·dt)².
"""

import functools
import math

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from digitact.service.compiled import COMPILED, compiled, fma, warms_up

__all__ = [
    "ChainFilter",
    "acceleration_noise_gain",
    "chain_coefficients",
    "difference_matrix",
    "readout_noise_gain",
]


def _lower_gammas(count: int, z: float) -> list[float]:
    """[P(1, z), …, P(count, z)], P(k, z) = 1 − e^{−z} Σ_{m<k} z^m / m! the regularized lower incomplete
    gamma function: one pass, each sum the previous one plus its next term."""
    decay = math.exp(-z)
    term, total = 1.0, 1.0
    out = [1.0 - decay * total]
    for m in range(1, count):
        term *= z / m
        total += term
        out.append(1.0 - decay * total)
    return out


def chain_coefficients(order: int, omega: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, g₀, g₁): x_new = Φ @ x + g₀ ⊗ u_old + g₁ ⊗ u_new over a step ``dt`` [s], the input running
    linearly from u_old to u_new.

    The chain is ẋ = ω(−I + S)x + ω e₁ u with S the shift down one stage. Its matrix exponential
    is e^{−ωdt} Σ_k (ωdt S)^k / k!, a lower-triangular Toeplitz matrix. Stage i's weight of a
    constant input is γᵢ = P(i + 1, ωdt) and of the input's slope (per step) γ¹ᵢ = γᵢ −
    (i + 1) P(i + 2, ωdt) / (ωdt), with P the regularized lower incomplete gamma function; then
    g₀ = γ − γ¹ and g₁ = γ¹. Φ: (order, order); g₀, g₁: (order,).

    Evaluated at every sample of a jittery stream (no two steps alike), so built from one pass of
    scalar arithmetic, three arrays made at the end.
    """
    z = omega * dt
    c = [math.exp(-z)]
    for k in range(1, order):
        c.append(c[-1] * z / k)
    # Φ[i, j] = c[i − j] below the diagonal, 0 above: built as Python floats, one array at the end.
    zeros = [0.0] * order
    phi = np.array([c[i::-1] + zeros[: order - 1 - i] for i in range(order)])
    gammas = _lower_gammas(order + 1, z)
    # The same correctly rounded operations as on arrays (a division, then a difference), per float.
    slope = [gammas[i] - (i + 1) * gammas[i + 1] / z for i in range(order)]
    return phi, np.array([gammas[i] - slope[i] for i in range(order)]), np.array(slope)


@functools.cache
def _lower_triangle(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, columns, row − column) of an (order, order) matrix's lower triangle."""
    rows, columns = np.tril_indices(order)
    return rows, columns, rows - columns


def chain_coefficients_for_steps(order: int, omega: float, steps: list[float]) -> list[tuple]:
    """``chain_coefficients(order, omega, dt)`` for each dt of ``steps``, computed for all of them at
    once: the same operations in the same order on arrays (e^{−z} from ``math.exp`` per step, every
    other operation a correctly rounded +, −, × or ÷), so the same numbers bit for bit."""
    z = omega * np.array(steps, dtype=float)
    n = z.size
    decay = np.array([math.exp(-value) for value in z.tolist()])
    c = np.empty((order, n))
    c[0] = decay
    for k in range(1, order):
        c[k] = c[k - 1] * z / k
    # _lower_gammas, a row per count: its running product and sum are accumulations along the rows
    # (sequential, in its order), not reductions (which numpy sums pairwise).
    counts = np.arange(1, order + 1, dtype=float)[:, None]
    terms = np.multiply.accumulate(z / counts, axis=0)
    totals = np.add.accumulate(np.vstack([np.ones(n), terms]), axis=0)
    gammas = 1.0 - decay * totals
    slope = gammas[:order] - counts * gammas[1:] / z
    held = np.ascontiguousarray((gammas[:order] - slope).T)  # (n, order): a row per step
    slope = np.ascontiguousarray(slope.T)
    rows, columns, diagonals = _lower_triangle(order)
    phi = np.zeros((n, order, order))
    phi[:, rows, columns] = c[diagonals].T
    return list(zip(phi, held, slope, strict=True))


class ChainFilter:
    """``order`` identical first-order lags of bandwidth ``bandwidth_hz`` in series, on m channels.

    Starts at rest at its first input (every stage equal to it: zero derivatives).
    """

    def __init__(self, order: int, bandwidth_hz: float) -> None:
        if order < 3:
            # ÿ needs three stages; with exactly three it has a direct path from the held input's
            # jumps and does not stay in step with H applied to another signal (measured: n = 4).
            raise ValueError(f"order must be at least 3, got {order}")
        if not bandwidth_hz > 0:
            raise ValueError(f"bandwidth_hz must be positive, got {bandwidth_hz}")
        self.order = order
        self.omega = 2.0 * math.pi * bandwidth_hz
        self.state: np.ndarray | None = None
        """(order, m) the stages' outputs; None before the first input."""
        self.last_input: np.ndarray | None = None
        """(m,) the last input: where the next linear piece starts."""
        self._cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.difference_matrix = difference_matrix(order, self.omega)
        """(order, order): row k reads the k-th derivative of the output off the state."""

    @property
    def delay_s(self) -> float:
        """Group delay at low frequencies [s]: n/ω."""
        return self.order / self.omega

    def reset(self, u: np.ndarray | None = None) -> None:
        """Forgets the history; with ``u``, starts at rest there."""
        self.state = None if u is None else np.tile(np.asarray(u, float), (self.order, 1))
        self.last_input = None if u is None else np.array(u, dtype=float)

    def coefficients(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``chain_coefficients`` for this filter, cached per step length (streams repeat a few)."""
        cached = self._cache.get(dt)
        if cached is None:
            if len(self._cache) > 4096:  # a jittery stream: keep the cache bounded
                self._cache.clear()
            cached = self._cache[dt] = chain_coefficients(self.order, self.omega, dt)
        return cached

    def prepare(self, steps: list[float]) -> None:
        """Computes the coefficients of the step lengths ``steps`` that are not cached yet, together
        (``chain_coefficients_for_steps``): a block of a jittery stream, whose steps all differ, then
        costs one pass of array arithmetic instead of one of scalar arithmetic per sample."""
        cache = self._cache
        missing = [dt for dt in dict.fromkeys(steps) if dt not in cache and dt > 0]
        if len(missing) < 2:
            return  # step() computes a single one as cheaply
        if len(cache) + len(missing) > 4096:
            cache.clear()
        computed = chain_coefficients_for_steps(self.order, self.omega, missing)
        cache.update(zip(missing, computed, strict=True))

    def run(self, steps: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """``step`` for each of ``steps`` (n,) [s, each > 0] and ``inputs`` (n, m) in turn; returns the n states
        (n, order, m), the filter left at the last. Compiled where that gives ``step``'s numbers bit for bit
        on this machine for this shape (``compiled_run_matches``), else step by step."""
        if self.state is None or not compiled_run_matches(self.order, inputs.shape[1]):
            return np.array([self.step(dt, u).copy() for dt, u in zip(steps.tolist(), inputs, strict=True)])
        states = np.empty((len(steps), self.order, inputs.shape[1]))
        chain_run(self.order, self.omega, steps, self.state, self.last_input, inputs, states)
        self.state, self.last_input = states[-1].copy(), inputs[-1].copy()
        return states

    def step(self, dt: float, u: np.ndarray) -> np.ndarray:
        """Feeds ``u`` (m,), reached linearly over the ``dt`` [s] since the previous input; returns the state."""
        if self.state is None:
            self.reset(u)
        else:
            phi, g0, g1 = self.coefficients(dt)
            state = phi @ self.state  # then + g₀ ⊗ u_old + g₁ ⊗ u_new, in that order, in place
            state += g0[:, None] * self.last_input
            state += g1[:, None] * u
            self.state = state
            self.last_input = np.array(u, dtype=float)
        return self.state

    def output(self) -> np.ndarray:
        """y = H[u] (m,)."""
        return self.state[-1]

    def derivatives(self, count: int = 3) -> np.ndarray:
        """(count, m): H[u], H[u̇], H[ü], … (at most ``order`` of them)."""
        return self.difference_matrix[:count] @ self.state


@compiled("void(int64, float64, float64[:], float64[:, :], float64[:], float64[:, :], float64[:, :, :])")
def chain_run(
    order: int,
    omega: float,
    steps: np.ndarray,
    state: np.ndarray,
    last_input: np.ndarray,
    inputs: np.ndarray,
    states: np.ndarray,
) -> None:
    """``ChainFilter.step`` over a block, from ``state`` (order, m) and ``last_input`` (m,): the state after
    each of ``steps`` (n,) [s] and ``inputs`` (n, m) into ``states`` (n, order, m). Each step's coefficients
    by ``chain_coefficients``' operations in its order; Φ @ x as the BLAS kernel numpy calls accumulates it
    (one fused multiply-add per term, in column order, from zero), then + g₀ u_old and + g₁ u_new, each
    product rounded and added. So the same numbers, where the BLAS kernel accumulates so
    (``compiled_run_matches`` checks)."""
    m = state.shape[1]
    c = np.empty(order)
    gammas = np.empty(order + 1)
    held = np.empty(order)
    slope = np.empty(order)
    for s in range(steps.shape[0]):
        z = omega * steps[s]
        decay = math.exp(-z)
        c[0] = decay
        for k in range(1, order):
            c[k] = c[k - 1] * z / k
        term, total = 1.0, 1.0
        gammas[0] = 1.0 - decay * total
        for k in range(1, order + 1):
            term = term * (z / k)
            total = total + term
            gammas[k] = 1.0 - decay * total
        for i in range(order):
            slope[i] = gammas[i] - (i + 1) * gammas[i + 1] / z
            held[i] = gammas[i] - slope[i]
        u = inputs[s]
        for i in range(order):
            for j in range(m):
                accumulated = 0.0
                for k in range(order):
                    previous = states[s - 1, k, j] if s > 0 else state[k, j]
                    accumulated = fma(c[i - k] if k <= i else 0.0, previous, accumulated)
                old = inputs[s - 1, j] if s > 0 else last_input[j]
                accumulated = accumulated + held[i] * old
                states[s, i, j] = accumulated + slope[i] * u[j]


_run_matches: dict[tuple[int, int], bool] = {}


@warms_up  # compiles the run and checks it at the split observer's shape
def compiled_run_matches(order: int = 4, channels: int = 14) -> bool:
    """Whether ``chain_run`` gives ``ChainFilter.step``'s numbers bit for bit here for a chain of ``order``
    on ``channels``: checked once per process and shape on jittery steps of random inputs. BLAS picks its
    kernel by machine and shape; it holds where the kernel accumulates the small product Φ @ x with fused
    multiply-adds in order (OpenBLAS's Haswell kernel at the split observer's 4 × 14, measured). False
    with the loops off."""
    shape = (order, channels)
    found = _run_matches.get(shape)
    if found is None:
        found = _run_matches[shape] = COMPILED and _check_run(order, channels)
    return found


def _check_run(order: int, channels: int) -> bool:
    rng = np.random.default_rng(7)
    n = 64
    stepped = ChainFilter(order, 20.0)
    stepped.reset(rng.normal(size=channels))
    stepped.step(1e-3, rng.normal(size=channels))
    start, last = stepped.state.copy(), stepped.last_input.copy()
    steps = rng.uniform(2e-4, 1e-2, n)
    inputs = rng.normal(size=(n, channels)) * np.logspace(-3, 3, channels)
    expected = np.array([stepped.step(dt, u).copy() for dt, u in zip(steps.tolist(), inputs, strict=True)])
    states = np.empty((n, order, channels))
    chain_run(order, stepped.omega, steps, start, last, inputs, states)
    return bool(np.array_equal(states, expected))


def difference_matrix(order: int, omega: float) -> np.ndarray:
    """(order, order) D with D[k] @ x = the k-th derivative of the chain's output y = xₙ.

    d^k y / dt^k = ωᵏ Σᵢ (−1)ⁱ C(k, i) x_{n−k+i}: a k-th difference down the stages (x_{n−1} − xₙ for
    the velocity, x_{n−2} − 2x_{n−1} + xₙ for the acceleration).
    """
    D = np.zeros((order, order))
    for k in range(order):
        D[k, order - 1 - k :] = omega**k * np.array([(-1) ** i * math.comb(k, i) for i in range(k + 1)])
    return D


def readout_noise_gain(order: int, omega: float, dt: float, row: np.ndarray) -> float:
    """Standard deviation of ``row`` @ state per unit of white noise on the input (std 1 per sample).

    For u sampled every ``dt`` [s]: the chain's state and its last input, z = [x; u], evolve as
    z_new = F z + h u_new with F = [[Φ, g₀], [0, 0]] and h = [g₁; 1], so the stationary covariance P
    of z solves P = F P Fᵀ + h hᵀ (a discrete Lyapunov equation), and the readout's variance is
    c P cᵀ with c = [row, 0]. Exact for the discretized filter, with no simulation.
    """
    phi, g0, g1 = chain_coefficients(order, omega, dt)
    F = np.zeros((order + 1, order + 1))
    F[:order, :order], F[:order, order] = phi, g0
    h = np.append(g1, 1.0)
    covariance = solve_discrete_lyapunov(F, np.outer(h, h))
    c = np.append(np.asarray(row, float), 0.0)
    return float(np.sqrt(max(c @ covariance @ c, 0.0)))


def acceleration_noise_gain(order: int, omega: float, dt: float) -> float:
    """``readout_noise_gain`` of the acceleration H[ü]."""
    return readout_noise_gain(order, omega, dt, difference_matrix(order, omega)[2])
