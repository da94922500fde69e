"""Data augmentation for reversed and rotated digits: the paper's equations and our physical versions.

All functions take wrench series ``W`` (..., T, 6) = [Fx, Fy, Fz, Mx, My, Mz] in
``touchpad_surface`` (force of the finger on the pad, moment about the pad
centre) and return new arrays.

The paper (Eq. 1) reverses a digit by time reversal 𝒯 with the signs of Fx,
Fy, Mx and Mz flipped — Mx "experimentally"; (Eq. 2) rotates it by R_z(θ)
applied to the force and to the moment.

Ours follow from the pad's geometry. A finger at p = (x, y, 0) pushing with
F gives M = p × F + τ_n ẑ (τ_n: torsion, ~0 for a fingertip), so
Mx = y·Fz, My = −x·Fz, Mz = x·Fy − y·Fx + τ_n.

- Reversed: the same path backwards, p̃(t) = p(T − t); friction follows the
  finger, F̃_t = −F_t(T − t); the press is the same, F̃z = Fz(T − t). Hence
  M̃x = ỹ F̃z = 𝒯(Mx) and M̃y = 𝒯(My) keep their sign, M̃z = −𝒯(Mz) flips:
  signs (−, −, +, +, +, −). Physics says Mx keeps its sign, where the paper
  flipped it; our simulation (which draws reversed digits for real) agrees
  with physics (tests/test_augmentation.py).
- Rotated by θ about the digit's own centre c (where the writer writes, not
  necessarily the pad centre): p̃ = c + R(p − c), F̃_t = R F_t, F̃z = Fz,
  M̃ = p̃ × F̃ + τ_n ẑ. About the pad centre (c = 0) this is exactly the paper's
  R_z(θ) on F and M (a rotation preserves the cross product); for a digit
  drawn off-centre the paper's version also moves the digit around the pad.
  c is estimated from the touch path (centre of pressure, x = −My/Fz,
  y = Mx/Fz) weighted by the press.
"""

import numpy as np

__all__ = [
    "PAPER_REVERSAL_SIGNS",
    "PHYSICAL_REVERSAL_SIGNS",
    "centre_of_pressure",
    "finger_torsion",
    "pressure_centre",
    "reverse_paper",
    "reverse_physical",
    "rotate_paper",
    "rotate_physical",
    "rotation_z",
    "rotations_physical",
]

PAPER_REVERSAL_SIGNS = np.array([-1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
PHYSICAL_REVERSAL_SIGNS = np.array([-1.0, -1.0, 1.0, 1.0, 1.0, -1.0])


def rotation_z(theta_deg) -> np.ndarray:
    """Rotation(s) by ``theta_deg`` about z (anticlockwise seen from +z, the writer's view): (..., 3, 3)."""
    a = np.deg2rad(np.asarray(theta_deg, float))
    c, s = np.cos(a), np.sin(a)
    zero, one = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2)


def _apply(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R (..., 3, 3) applied to vectors v (..., T, 3), one rotation per leading index."""
    return np.einsum("...ij,...tj->...ti", R, v)


def reverse_paper(W: np.ndarray) -> np.ndarray:
    """The paper's Eq. (1): time reversal with Fx, Fy, Mx, Mz negated."""
    return W[..., ::-1, :] * PAPER_REVERSAL_SIGNS


def reverse_physical(W: np.ndarray) -> np.ndarray:
    """Time reversal with Fx, Fy, Mz negated (friction follows the finger; Mx, My follow the press)."""
    return W[..., ::-1, :] * PHYSICAL_REVERSAL_SIGNS


def rotate_paper(W: np.ndarray, theta_deg) -> np.ndarray:
    """The paper's Eq. (2): R_z(θ) on the force and on the moment (θ a scalar or one per case)."""
    R = rotation_z(theta_deg)
    out = np.empty_like(W)
    out[..., :3] = _apply(R, W[..., :3])
    out[..., 3:] = _apply(R, W[..., 3:])
    return out


def centre_of_pressure(W: np.ndarray, *, min_press: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """(p (..., T, 2) the touch path, weights (..., T) = the press where it exceeds ``min_press``, else 0)."""
    fz = W[..., 2]
    press = -fz
    weights = np.where(press > min_press, press, 0.0)
    safe = np.where(np.abs(fz) > 1e-9, fz, -1e-9)
    p = np.stack([-W[..., 4] / safe, W[..., 3] / safe], axis=-1)
    return np.where(weights[..., None] > 0, p, 0.0), weights


def pressure_centre(p: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(..., 2) the press-weighted centre of each touch path ``p`` (..., T, 2) with ``weights`` (..., T), as
    ``centre_of_pressure`` gives them: where the writer wrote the digit."""
    total = weights.sum(axis=-1, keepdims=True)
    return (p * weights[..., None]).sum(axis=-2) / np.maximum(total, 1e-12)


def finger_torsion(W: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(..., T) the torsion τ_n of wrench series ``W`` about the touch point ``p`` (..., T, 2): what of Mz the
    force's moment p × F does not explain (kept when the path moves)."""
    return W[..., 5] - (p[..., 0] * W[..., 1] - p[..., 1] * W[..., 0])


def rotate_physical(W: np.ndarray, theta_deg) -> np.ndarray:
    """Rotation by θ (a scalar or one per case) about the digit's own centre of pressure (module docstring)."""
    p, weights = centre_of_pressure(W)
    centre = pressure_centre(p, weights)  # (..., 2)
    R = rotation_z(theta_deg)
    p3 = np.concatenate([p - centre[..., None, :], np.zeros((*p.shape[:-1], 1))], axis=-1)
    p_new = centre[..., None, :] + _apply(R, p3)[..., :2]
    f = _apply(R, W[..., :3])
    torsion = finger_torsion(W, p)
    touched = weights > 0
    out = np.empty_like(W)
    out[..., :3] = f
    # Where the finger presses, moments from the rotated path; elsewhere (ramps, noise) rotate as the paper.
    rotated_m = _apply(R, W[..., 3:])
    out[..., 3] = np.where(touched, p_new[..., 1] * f[..., 2], rotated_m[..., 0])
    out[..., 4] = np.where(touched, -p_new[..., 0] * f[..., 2], rotated_m[..., 1])
    out[..., 5] = np.where(touched, p_new[..., 0] * f[..., 1] - p_new[..., 1] * f[..., 0] + torsion, rotated_m[..., 2])
    return out


def rotations_physical(W: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
    """``rotate_physical`` of every series by every angle: W (n, T, 6), angles (K,) → (K, n, T, 6).

    The same numbers as K calls, with the centre of pressure found once (the classifier's hot path
    when it averages over rotations)."""
    p, weights = centre_of_pressure(W)
    centre = pressure_centre(p, weights)  # (n, 2)
    a = np.deg2rad(np.asarray(angles_deg, float))[:, None, None]  # (K, 1, 1) against (n, T)
    c, s = np.cos(a), np.sin(a)
    dx, dy = p[..., 0] - centre[:, None, 0], p[..., 1] - centre[:, None, 1]
    px, py = centre[:, None, 0] + c * dx - s * dy, centre[:, None, 1] + s * dx + c * dy
    fx, fy, fz = W[..., 0], W[..., 1], W[..., 2]
    mx, my, mz = W[..., 3], W[..., 4], W[..., 5]
    out = np.empty((len(a), *W.shape), dtype=np.result_type(W.dtype, np.float64))
    out[..., 0] = c * fx - s * fy
    out[..., 1] = s * fx + c * fy
    out[..., 2] = fz
    torsion = finger_torsion(W, p)
    touched = weights > 0
    # Where the finger presses, moments from the rotated path; elsewhere (ramps, noise) rotate as the paper.
    out[..., 3] = np.where(touched, py * fz, c * mx - s * my)
    out[..., 4] = np.where(touched, -px * fz, s * mx + c * my)
    out[..., 5] = np.where(touched, px * out[..., 1] - py * out[..., 0] + torsion, mz)
    return out
