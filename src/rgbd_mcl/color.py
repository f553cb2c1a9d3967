"""RGB <-> HSV and a hue-aware colour distance.

HSV triples are float32 in [0, 1]: hue is circular (0 and 1 are the same red), and hue means little when
saturation is low (greys), so hue differences are weighted by saturation everywhere in the package.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F32, F64, U8


def _as_unit_rgb(rgb: U8 | F32 | F64) -> F64:
    rgb = np.asarray(rgb)
    if rgb.shape[-1] != 3:
        raise ValueError(f"colours must have 3 channels in the last axis, got shape {rgb.shape}")
    if np.issubdtype(rgb.dtype, np.integer):
        return rgb.astype(np.float64) / 255.0
    return np.clip(rgb.astype(np.float64), 0.0, 1.0)


def hsv_from_rgb(rgb: U8 | F32 | F64) -> F32:
    """HSV (..., 3) float32 in [0, 1] from RGB (..., 3): uint8 in [0, 255] or floats in [0, 1]."""
    rgb = _as_unit_rgb(rgb)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    v = rgb.max(axis=-1)
    chroma = v - rgb.min(axis=-1)
    safe = np.where(chroma > 0, chroma, 1.0)
    h = np.where(v == r, (g - b) / safe, np.where(v == g, 2.0 + (b - r) / safe, 4.0 + (r - g) / safe))
    h = np.where(chroma > 0, (h / 6.0) % 1.0, 0.0)
    s = np.where(v > 0, chroma / np.where(v > 0, v, 1.0), 0.0)
    return np.stack([h, s, v], axis=-1).astype(np.float32)


def rgb_from_hsv(hsv: F32 | F64) -> F32:
    """RGB (..., 3) float32 in [0, 1] from HSV (..., 3) in [0, 1]."""
    hsv = np.asarray(hsv, np.float64)
    h, s, v = hsv[..., 0] % 1.0, hsv[..., 1], hsv[..., 2]
    k = (np.array([5.0, 3.0, 1.0]) + h[..., None] * 6.0) % 6.0
    rgb = v[..., None] - v[..., None] * s[..., None] * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return rgb.astype(np.float32)


def uint8_from_unit(rgb: F32 | F64) -> U8:
    """Colours in [0, 1] rounded to uint8."""
    return np.asarray(np.clip(np.rint(np.asarray(rgb) * 255.0), 0, 255), dtype=np.uint8)


def color_distance(hsv_a: F32 | F64, hsv_b: F32 | F64) -> F64:
    """Distance in [0, sqrt(3)] between HSV colours (..., 3).

    The circular hue difference (scaled to [0, 1]) is weighted by the smaller saturation, so two greys of
    different nominal hue are as close as their s and v say.
    """
    a, b = np.asarray(hsv_a, np.float64), np.asarray(hsv_b, np.float64)
    dh = np.abs(a[..., 0] - b[..., 0]) % 1.0
    dh = 2.0 * np.minimum(dh, 1.0 - dh) * np.minimum(a[..., 1], b[..., 1])
    ds = a[..., 1] - b[..., 1]
    dv = a[..., 2] - b[..., 2]
    return np.sqrt(dh * dh + ds * ds + dv * dv)


def mean_hsv(hsv: F32 | F64, groups: np.ndarray, n_groups: int) -> F32:
    """Per-group mean colour (n_groups, 3) of HSV rows labelled by ``groups``.

    Hue is averaged as a saturation-weighted unit vector (circular mean), so red at h=0.98 and h=0.02
    averages to red, and the hue of nearly grey points barely moves the result.
    """
    hsv = np.asarray(hsv, np.float64)
    counts = np.maximum(np.bincount(groups, minlength=n_groups), 1)
    angle = 2.0 * np.pi * hsv[:, 0]
    cx = np.bincount(groups, hsv[:, 1] * np.cos(angle), n_groups)
    cy = np.bincount(groups, hsv[:, 1] * np.sin(angle), n_groups)
    out = np.empty((n_groups, 3), np.float32)
    out[:, 0] = (np.arctan2(cy, cx) / (2.0 * np.pi)) % 1.0
    out[:, 1] = np.bincount(groups, hsv[:, 1], n_groups) / counts
    out[:, 2] = np.bincount(groups, hsv[:, 2], n_groups) / counts
    return out
