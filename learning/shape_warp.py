"""Training augmentation for writers we never modelled: each digit's shape through a random affine map
and a random smooth bend, its timing through a random smooth warp and its press scaled, the wrench kept
physically consistent.

Rotation and reversal (``service.recognition.augmentation``) cover how a digit is turned; a writer's own
hand also stretches it (wider, taller), slants it and speeds up or slows down within the stroke. The
writer model draws such variation from its knobs, but only within the ranges it was given; a random
affine map of every case, drawn afresh each epoch, teaches the network that proportions and slant vary
beyond them.

The affine map A acts on the touch path about the digit's centre of pressure c, p̃ = c + A(p − c), with
A = diag(e^{a}, e^{b}) · [[1, h], [0, 1]] (a, b the log-scales of width and height, h the shear). The
press Fz is kept; friction follows the finger, so the tangential force turns with the path's tangent
(A F_t, scaled back to |F_t|: the friction's size is the press's, not the path's); the moments are those
of the new path (Mx = ỹ·Fz, My = −x̃·Fz, Mz = x̃·F̃y − ỹ·F̃x + torsion) where the finger presses, and
unchanged elsewhere (ramps and noise carry no path).

The elastic warp bends parts of a digit on their own: a smooth random displacement field D (a few plane
waves) moves the stroke u ↦ u + D(u), and the friction turns with the stroke's new direction, (I + ∇D) F_t
scaled back to |F_t|. The stroke u is the one the friction draws (the sum of its unit directions,
``stroke_shape``), not the touch path from the moments, which wanders by tens of millimetres when the wrench
comes from joint torques; the touch points stay, and Mz follows the turned friction.

The time warp resamples the series at w(u) = u + α(cos φ − cos(2πu + φ))/(2π), u ∈ [0, 1]: the
speed w'(u) = 1 + α sin(2πu + φ) varies by ±α along the stroke and the ends stay where they are.

A grippier or slicker finger scales the friction alone: Fx, Fy and Mz (the friction's moment about the
pad's origin and the torsion, both friction) by the same k where the finger presses, the press and the
touch points kept. The writer model's finger has one coefficient (0.45); a real finger's runs from about
0.2 (dry, on smooth plastic) to 1 and beyond (moist skin), and another simulator's may be its default of 1.

A firmer or lighter press scales every force and moment by the same k (the path p = (−My, Mx)/Fz is
kept): people press harder than our writer model's 1–4 N on a rigid pad, and another simulator's
finger may too.
"""

import numpy as np

from digitact.service.recognition.augmentation import centre_of_pressure, finger_torsion, pressure_centre

__all__ = ["scale_friction", "scale_press", "stroke_shape", "warp_elastic", "warp_shapes", "warp_time"]


def warp_shapes(W: np.ndarray, rng: np.random.Generator, *, log_scale: float, shear: float) -> np.ndarray:
    """Each wrench series of W (n, T, 6) through its own random affine map (module docstring): log-scales
    of width and height uniform within ±``log_scale``, shear uniform within ±``shear``. A new array."""
    n = len(W)
    a, b = rng.uniform(-log_scale, log_scale, (2, n))
    h = rng.uniform(-shear, shear, n)
    # A = diag(e^a, e^b) @ [[1, h], [0, 1]], one per case.
    A = np.zeros((n, 2, 2))
    A[:, 0, 0] = np.exp(a)
    A[:, 0, 1] = np.exp(a) * h
    A[:, 1, 1] = np.exp(b)
    p, weights = centre_of_pressure(W)
    centre = pressure_centre(p, weights)  # (n, 2)
    p_new = centre[:, None, :] + np.einsum("nij,ntj->nti", A, p - centre[:, None, :])
    return _moved_path(W, p, weights, p_new, A[:, None, :, :])


ELASTIC_WAVES = 3
"""Plane waves summed into an elastic warp's displacement field."""
ELASTIC_WAVE_NUMBERS = (1.0, 3.0)
"""Their wave numbers, times the stroke's RMS radius r: wavelengths from 2r to 6r (a loop, half the digit)."""
ELASTIC_MAX_STRAIN = 0.6
"""The largest the displacement's gradient may be (so that the map never folds the stroke over)."""


def stroke_shape(W: np.ndarray) -> np.ndarray:
    """(n, T, 2) each series' stroke as the friction draws it: the sum of the unit vectors along the
    tangential force (the finger drags the pad along its travel) where the finger presses, about its mean and
    scaled to an RMS radius of 1. The touch path from the moments wanders by tens of millimetres when
    the wrench comes from joint torques; the friction's direction keeps the digit's shape (at a steady
    speed: the sum is over samples, not over distance)."""
    return _stroke_shape(W, centre_of_pressure(W)[1])


def _stroke_shape(W: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``stroke_shape`` with the press ``weights`` (n, T) that ``centre_of_pressure`` gave for W."""
    f_t = W[..., 0:2].astype(np.float64)
    size = np.linalg.norm(f_t, axis=-1)
    moving = (weights > 0) & (size > 1e-9)
    steps = np.where(moving[..., None], f_t / np.maximum(size, 1e-9)[..., None], 0.0)
    shape = np.cumsum(steps, axis=-2)
    count = np.maximum(moving.sum(axis=-1), 1)[:, None]
    centre = (shape * moving[..., None]).sum(axis=-2) / count
    relative = shape - centre[:, None, :]
    radius = np.sqrt(((relative**2).sum(axis=-1) * moving).sum(axis=-1) / count[:, 0])
    return relative / np.maximum(radius, 1e-9)[:, None, None]


def warp_elastic(W: np.ndarray, rng: np.random.Generator, *, amount: float) -> np.ndarray:
    """Each wrench series of W (n, T, 6) with its stroke through its own smooth random distortion: the
    stroke's shape u (``stroke_shape``, RMS radius 1) moved by D(u) = Σₖ aₖ sin(ωₖ·u + φₖ), a sum of
    ``ELASTIC_WAVES`` plane waves, |aₖ| uniform within [0, ``amount``] in a random direction, |ωₖ| within
    ``ELASTIC_WAVE_NUMBERS``, the waves scaled down where their gradient could exceed
    ``ELASTIC_MAX_STRAIN``. Where an affine map changes a whole digit's proportions, this bends parts of it
    on their own (a loop larger, a stem curved, a corner moved), as one writer's digits differ from
    another's (Simard et al. 2003 distort handwriting so). The friction turns with the stroke's new local
    direction (the field's Jacobian I + ∇D at u), its size and the press kept; Mz follows the new friction
    about the same touch points (recovered from joint torques, they are too rough to bend). A new array."""
    if not 0.0 <= amount <= 0.5:
        raise ValueError(f"amount must be within [0, 0.5], got {amount!r}")
    n = len(W)
    p, weights = centre_of_pressure(W)
    u = _stroke_shape(W, weights)
    angle = rng.uniform(0.0, 2.0 * np.pi, (n, ELASTIC_WAVES, 2))  # the wave's and the displacement's direction
    number = rng.uniform(*ELASTIC_WAVE_NUMBERS, (n, ELASTIC_WAVES))
    size = rng.uniform(0.0, amount, (n, ELASTIC_WAVES))
    phase = rng.uniform(0.0, 2.0 * np.pi, (n, ELASTIC_WAVES))
    # Σ |aₖ||ωₖ| bounds the gradient's norm: scaled down to the strain limit where it is larger.
    strain = (size * number).sum(axis=-1)
    size = size * np.minimum(1.0, ELASTIC_MAX_STRAIN / np.maximum(strain, 1e-12))[:, None]
    omega = number[..., None] * np.stack([np.cos(angle[..., 0]), np.sin(angle[..., 0])], axis=-1)  # (n, K, 2)
    a = size[..., None] * np.stack([np.cos(angle[..., 1]), np.sin(angle[..., 1])], axis=-1)  # (n, K, 2)
    argument = np.einsum("ntj,nkj->ntk", u, omega) + phase[:, None, :]  # (n, T, K)
    jacobian = np.eye(2) + np.einsum("ntk,nki,nkj->ntij", np.cos(argument), a, omega)
    return _moved_path(W, p, weights, p, jacobian)


def _moved_path(W: np.ndarray, p: np.ndarray, weights: np.ndarray, p_new: np.ndarray, jacobian: np.ndarray):
    """W (n, T, 6) with its touch path ``p`` moved to ``p_new`` (n, T, 2) by a map whose Jacobian at each
    sample is ``jacobian`` (n, T or 1, 2, 2): the press kept, friction turned with the tangent and kept in
    size, the moments those of the new path, where the finger presses (``weights`` > 0); elsewhere as it was."""
    f_t = W[..., 0:2].astype(np.float64)
    turned = np.einsum("ntij,ntj->nti", np.broadcast_to(jacobian, (*f_t.shape[:2], 2, 2)), f_t)
    size, new_size = np.linalg.norm(f_t, axis=-1), np.linalg.norm(turned, axis=-1)
    f_new = turned * (size / np.maximum(new_size, 1e-12))[..., None]
    fz = W[..., 2]
    torsion = finger_torsion(W, p)
    touched = weights > 0
    out = np.array(W, dtype=np.result_type(W.dtype, np.float64))
    out[..., 0:2] = np.where(touched[..., None], f_new, W[..., 0:2])
    out[..., 3] = np.where(touched, p_new[..., 1] * fz, W[..., 3])
    out[..., 4] = np.where(touched, -p_new[..., 0] * fz, W[..., 4])
    out[..., 5] = np.where(touched, p_new[..., 0] * out[..., 1] - p_new[..., 1] * out[..., 0] + torsion, W[..., 5])
    return out.astype(W.dtype)


def warp_time(X: np.ndarray, rng: np.random.Generator, *, amount: float) -> np.ndarray:
    """Each series of X (n, T, c) resampled along its own random smooth time warp (module docstring),
    the speed varying by up to ±``amount`` (< 1, so time never runs backwards). A new array."""
    if not 0.0 <= amount < 1.0:
        raise ValueError(f"amount must be within [0, 1), got {amount!r}")
    n, length = X.shape[:2]
    alpha = rng.uniform(-amount, amount, n)[:, None]
    phase = rng.uniform(0.0, 2.0 * np.pi, n)[:, None]
    u = np.linspace(0.0, 1.0, length)[None, :]
    warped = u + alpha * (np.cos(phase) - np.cos(2.0 * np.pi * u + phase)) / (2.0 * np.pi)
    positions = np.clip(warped, 0.0, 1.0) * (length - 1)
    low = np.clip(np.floor(positions).astype(int), 0, length - 2)
    weight = (positions - low)[..., None]
    rows = np.arange(n)[:, None]
    return ((1.0 - weight) * X[rows, low] + weight * X[rows, low + 1]).astype(X.dtype)


def scale_press(W: np.ndarray, rng: np.random.Generator, *, log_scale: float) -> np.ndarray:
    """Each wrench series of W (n, T, 6) with its forces and moments times its own e^u, u uniform within
    ±``log_scale`` (module docstring). A new array."""
    k = np.exp(rng.uniform(-log_scale, log_scale, len(W)))
    return (W * k[:, None, None]).astype(W.dtype)


def scale_friction(W: np.ndarray, rng: np.random.Generator, *, log_scale: float) -> np.ndarray:
    """Each wrench series of W (n, T, 6) with its friction (Fx, Fy, Mz where the finger presses) times its
    own e^u, u uniform within ±``log_scale`` (module docstring). A new array."""
    k = np.exp(rng.uniform(-log_scale, log_scale, len(W)))[:, None]
    _, weights = centre_of_pressure(W)
    factor = np.where(weights > 0, k, 1.0)[..., None]  # (n, T, 1)
    out = np.array(W, copy=True)
    out[..., [0, 1, 5]] = (W[..., [0, 1, 5]] * factor).astype(W.dtype)
    return out
