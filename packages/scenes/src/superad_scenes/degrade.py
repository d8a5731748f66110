"""Image degradations with a severity in [0, 1]: fog, rain, night, glare, plus motion blur, sensor noise
and partial lens occlusion. Depth-dependent terms make long range harder than short range.

``degrade`` returns the images and each pixel's *clarity* in [0, 1]: the share of the clean scene's
contrast that the degradations leave in that pixel (the factor that multiplies the scene radiance J in
each step's formula, times the share of the dynamic range a veil leaves, times what a lens blob leaves).
Clarity is the sensor half of the BEV visibility target (``superad_scenes.visibility``); blur and noise
do not enter it, since they hide fine texture but leave a surface's class readable at this resolution."""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Clear-air haze extinction (1/m): even clear scenes lose a little contrast far away.
CLEAR_EXTINCTION = 0.004


def _rgb(x: np.ndarray) -> np.ndarray:
    """``(H, W)`` -> ``(H, W, 3)``, the map repeated per channel (same dtype, contiguous).

    Multiplying an image by the repeated map gives the same floats as by ``x[..., None]``, but numpy
    broadcasts a trailing axis of length 1 with short strided inner loops, several times slower."""
    return cv2.merge([x, x, x])


def _haze(img: np.ndarray, t: np.ndarray, airlight: np.ndarray) -> np.ndarray:
    """Koschmieder's law: I = J t + A (1 - t) with the transmission ``t`` ``(H, W)`` of ``_transmission``;
    sky (t = 0) becomes airlight. A new array; ``img`` is left as it is.

    The float32 products and sum of ``img * t + airlight * (1.0 - t)``, written into two buffers instead
    of four temporaries (products commute exactly)."""
    t = _rgb(t)
    out = np.multiply(img, t)
    np.subtract(1.0, t, out=t)
    np.multiply(t, airlight, out=t)
    return np.add(out, t, out=out)


def _transmission(depth: np.ndarray, beta: float) -> np.ndarray:
    """Koschmieder's t = exp(-beta d) ``(H, W)``: the share of the scene's contrast the haze keeps (float32,
    as the float32 depth makes it). The haze and the clarity share one evaluation.

    ``np.exp(-beta * np.minimum(depth, 1e4))`` evaluated in one buffer (the same float32 operations on
    the same contiguous array, so the same SIMD code)."""
    t = np.minimum(depth, 1e4)
    np.multiply(t, -beta, out=t)
    return np.exp(t, out=t)


def _sensor_noise(rng: np.random.Generator, sigma: float, shape: tuple[int, ...]) -> np.ndarray:
    """float32 ``rng.normal(0.0, sigma, shape)``: the same draws (numpy's normal is loc + scale * z over
    standard normals z, here 0.0 + sigma * z in the same double arithmetic), then rounded to float32."""
    z = rng.standard_normal(shape)
    np.multiply(z, sigma, out=z)
    np.add(z, 0.0, out=z)
    return z.astype(np.float32)


#: Share of the 0..255 range a glare veil may take before the pixel saturates and keeps no detail: the
#: veil adds up to 255 * severity grey levels on top of a scene of about 60..200.
GLARE_SATURATION = 0.6


def degrade(
    images: np.ndarray,
    depths: np.ndarray,
    weather: str,
    severity: float,
    speed: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Degraded uint8 images ``(N, H, W, 3)`` and float32 clarity ``(N, H, W)`` in [0, 1] (module
    docstring) of clean float images ``(N, H, W, 3)`` with per-pixel depth ``(N, H, W)`` (inf = sky)."""
    if not 0.0 <= severity <= 1.0:
        raise ValueError(f"degradation severity must be in [0, 1], got {severity}")
    out = np.empty(images.shape, np.uint8)
    n, h, w, _ = images.shape
    clarity = np.empty((n, h, w), np.float32)
    scale = w / 128.0
    for i in range(n):
        img = images[i]
        d = depths[i]
        t = _transmission(d, CLEAR_EXTINCTION)
        img = _haze(img, t, np.array([200.0, 205.0, 215.0], np.float32))
        kept = t.copy()
        sev = severity
        if weather == "fog":
            grey = np.float32(rng.uniform(170, 215))
            beta = 0.005 + 0.07 * sev
            t = _transmission(d, beta)
            img = _haze(img, t, np.array([grey, grey, grey + 5], np.float32))
            kept *= t
        elif weather == "rain":
            beta = 0.01 + 0.06 * sev
            t = _transmission(d, beta)
            img = _haze(img, t, np.array([140.0, 145.0, 150.0], np.float32))
            img = img * (1.0 - 0.25 * sev)
            kept *= t * np.float32(1.0 - 0.25 * sev)
            streaks = np.zeros((h, w), np.float32)
            for _ in range(int(120 * sev * scale * scale)):
                x, y = rng.uniform(0, w), rng.uniform(0, h)
                length = rng.uniform(3, 9) * scale
                cv2.line(streaks, (int(x), int(y)), (int(x + length * 0.2), int(y + length)), 1.0, 1)
            img = img + _rgb(streaks * 30.0 * sev)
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
                    # A drop smears everything under it into one blob: little of the scene survives.
                    kept[roi] *= 0.25
        elif weather == "night":
            gain = 1.0 - 0.9 * math.sqrt(sev)
            # Headlight pool: bright near the ground ahead, falling off with distance.
            falloff = 1.0 / (1.0 + (np.minimum(d, 1e4) / (12.0 + 10.0 * (1 - sev))) ** 2)
            lit = gain + (1 - gain) * 0.8 * falloff
            img = img * _rgb(lit)
            img = img * np.array([0.9, 0.95, 1.1], np.float32)
            kept *= lit.astype(np.float32)
        elif weather == "glare":
            cx = rng.uniform(0.1, 0.9) * w
            cy = rng.uniform(0.1, 0.45) * h
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (0.35 * w) ** 2
            spot = np.exp(-r2)
            spot3 = _rgb(spot)
            veil = spot3 * 255.0 * sev
            img = img * (1.0 - 0.5 * sev * spot3) + veil
            t = _transmission(d, 0.02 * sev)
            img = _haze(img, t, np.array([235.0, 230.0, 215.0], np.float32))
            # The veil washes out the middle of the glare: where it takes GLARE_SATURATION of the range
            # the pixel is blank.
            headroom = np.clip(1.0 - veil[..., 0] / (255.0 * GLARE_SATURATION), 0.0, 1.0)
            kept *= (1.0 - 0.5 * sev * spot) * t * headroom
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
            mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, 2.0 * scale))
            # Opaque dirt: the blob's core shows nothing of the scene.
            mask3 = _rgb(mask)
            img = img * (1 - mask3) + 25.0 * mask3
            kept *= 1.0 - mask
        sigma = 2.0 + (14.0 * sev if weather == "night" else 6.0 * sev)
        img = img + _sensor_noise(rng, sigma, img.shape)
        # Clipped in place, then cast on assignment (the float32 -> uint8 conversion astype makes).
        out[i] = np.clip(img, 0, 255, out=img)
        np.clip(kept, 0.0, 1.0, out=clarity[i])
    return out, clarity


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
