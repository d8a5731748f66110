"""Image degradations with a severity in [0, 1]: fog, rain, night, glare, plus motion blur, sensor noise
and partial lens occlusion. Depth-dependent terms make long range harder than short range."""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Clear-air haze extinction (1/m): even clear scenes lose a little contrast far away.
CLEAR_EXTINCTION = 0.004


def _haze(img: np.ndarray, depth: np.ndarray, beta: float, airlight: np.ndarray) -> np.ndarray:
    """Koschmieder's law: I = J t + A (1 - t), t = exp(-beta d); sky (d = inf) becomes airlight."""
    t = np.exp(-beta * np.minimum(depth, 1e4))[..., None]
    return img * t + airlight * (1.0 - t)


def degrade(
    images: np.ndarray,
    depths: np.ndarray,
    weather: str,
    severity: float,
    speed: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Apply the weather and sensor effects to clean float images ``(N, H, W, 3)``; returns uint8."""
    if not 0.0 <= severity <= 1.0:
        raise ValueError(f"degradation severity must be in [0, 1], got {severity}")
    out = np.empty(images.shape, np.uint8)
    n, h, w, _ = images.shape
    scale = w / 128.0
    for i in range(n):
        img = images[i]
        d = depths[i]
        img = _haze(img, d, CLEAR_EXTINCTION, np.array([200.0, 205.0, 215.0], np.float32))
        sev = severity
        if weather == "fog":
            grey = np.float32(rng.uniform(170, 215))
            img = _haze(img, d, 0.005 + 0.07 * sev, np.array([grey, grey, grey + 5], np.float32))
        elif weather == "rain":
            img = _haze(img, d, 0.01 + 0.06 * sev, np.array([140.0, 145.0, 150.0], np.float32))
            img = img * (1.0 - 0.25 * sev)
            streaks = np.zeros((h, w), np.float32)
            for _ in range(int(120 * sev * scale * scale)):
                x, y = rng.uniform(0, w), rng.uniform(0, h)
                length = rng.uniform(3, 9) * scale
                cv2.line(streaks, (int(x), int(y)), (int(x + length * 0.2), int(y + length)), 1.0, 1)
            img = img + (streaks * 30.0 * sev)[..., None]
            k = 1 + 2 * int(round(1.5 * sev * scale))
            img = cv2.GaussianBlur(img, (k, k), 0) if k > 1 else img
            for _ in range(int(rng.poisson(6 * sev))):
                cx, cy, r = (
                    int(rng.uniform(0, w)),
                    int(rng.uniform(0, h)),
                    max(2, int(rng.uniform(2, 6) * scale)),
                )
                roi = (slice(max(cy - r, 0), min(cy + r, h)), slice(max(cx - r, 0), min(cx + r, w)))
                patch = img[roi]
                if patch.size:
                    img[roi] = cv2.GaussianBlur(patch, (0, 0), r / 1.5) * 0.9 + 20
        elif weather == "night":
            gain = 1.0 - 0.9 * math.sqrt(sev)
            # Headlight pool: bright near the ground ahead, falling off with distance.
            falloff = 1.0 / (1.0 + (np.minimum(d, 1e4) / (12.0 + 10.0 * (1 - sev))) ** 2)
            lit = gain + (1 - gain) * 0.8 * falloff
            img = img * lit[..., None]
            img = img * np.array([0.9, 0.95, 1.1], np.float32)
        elif weather == "glare":
            cx = rng.uniform(0.1, 0.9) * w
            cy = rng.uniform(0.1, 0.45) * h
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (0.35 * w) ** 2
            veil = np.exp(-r2)[..., None] * 255.0 * sev
            img = img * (1.0 - 0.5 * sev * np.exp(-r2)[..., None]) + veil
            img = _haze(img, d, 0.02 * sev, np.array([235.0, 230.0, 215.0], np.float32))
        elif weather != "clear":
            raise ValueError(f"unknown weather {weather!r}")
        if sev > 0 and speed > 1.0:
            k = int(round(1 + sev * speed * 0.15 * scale))
            if k > 1:
                kern = np.zeros((k, k), np.float32)
                kern[k // 2, :] = 1.0 / k
                img = cv2.filter2D(img, -1, kern)
        if sev > 0 and rng.random() < 0.35 * sev:
            # Dirt / a drop on the lens: a soft dark blob on part of the image.
            mask = np.zeros((h, w), np.float32)
            cv2.ellipse(
                mask, (int(rng.uniform(0, w)), int(rng.uniform(0.3, 1.0) * h)),
                (int(rng.uniform(0.08, 0.25) * w * sev + 2), int(rng.uniform(0.1, 0.3) * h * sev + 2)),
                float(rng.uniform(0, 180)), 0, 360, 1.0, -1,
            )  # fmt: skip
            mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, 2.0 * scale))[..., None]
            img = img * (1 - 0.85 * mask) + 25.0 * mask
        sigma = 2.0 + (14.0 * sev if weather == "night" else 6.0 * sev)
        img = img + rng.normal(0.0, sigma, img.shape).astype(np.float32)
        out[i] = np.clip(img, 0, 255).astype(np.uint8)
    return out


def _detail(image: np.ndarray) -> np.ndarray:
    grey = image.astype(np.float32).mean(axis=-1)
    return cv2.GaussianBlur(grey, (0, 0), 0.7) - cv2.GaussianBlur(grey, (0, 0), 3.0)


def contrast_by_distance(
    clean: np.ndarray, degraded: np.ndarray, depth: np.ndarray, bands: tuple[float, ...]
) -> list[float]:
    """Share of the clean image's local detail that survives in the degraded one, per distance band
    [b_k, b_k+1): the regression slope of band-passed degraded on band-passed clean grey levels. Noise and
    smooth veils are uncorrelated with the scene's detail, so only real contrast loss lowers it."""
    c, d = _detail(clean), _detail(degraded)
    out = []
    for lo, hi in zip(bands[:-1], bands[1:]):
        m = (depth >= lo) & (depth < hi)
        if m.sum() < 20 or c[m].var() < 1e-6:
            out.append(math.nan)
            continue
        cm, dm = c[m] - c[m].mean(), d[m] - d[m].mean()
        out.append(float((cm * dm).mean() / (cm * cm).mean()))
    return out
