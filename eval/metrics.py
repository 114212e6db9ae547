"""Text-to-motion metrics on evaluator embeddings, computed as the field computes them
(Guo et al. 2022, as in T2M-GPT's utils/eval_trans.py), so numbers are comparable with published ones.

All inputs are numpy arrays of embeddings, one row per motion (or text). Distances are plain Euclidean
on the raw embeddings (no normalisation).

Protocol details kept from the reference code (write them down next to any reported number):
- R-Precision and MMDist use consecutive batches of `batch_size` (32) rows *in the order given*: the
  caller shuffles. The last incomplete batch is dropped, as T2M-GPT's evaluation loader does
  (drop_last=True), so both are averaged over the floor(N / batch_size) * batch_size rows used.
- Diversity draws `times` first indices and `times` second indices, each without replacement and
  independently of each other (so a pair may repeat an index and contribute 0), exactly like the
  reference; it uses min(times, N - 1) pairs when fewer than times + 1 motions exist (the reference
  asserts N > times and its callers drop to 100 pairs for small sets).
- MultiModality does the same within each text's K generations with one shared index draw for all
  texts, using min(times, K - 1) pairs.
- The reference uses the global numpy RNG; here each call takes a `seed` (np.random.default_rng).
- `mean_ci` uses std with ddof=0 (np.std's default, as the reference's get_metric_statistics).

Also the intervals of the deploy table: `wilson` (a rate k/n) and `bootstrap_mean` (a mean over groups of values,
resampling whole groups).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg

from motiongen.core.errors import MotionGenError

DEFAULT_BATCH_SIZE = 32
DIVERSITY_TIMES = 300
MULTIMODALITY_TIMES = 10


def _emb(x, what: str, ndim: int = 2, min_rows: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MotionGenError(f"{what}: not a numeric array ({exc})") from None
    if arr.ndim != ndim:
        want = "(N, D)" if ndim == 2 else "(N, K, D)"
        raise MotionGenError(f"{what}: expected shape {want}, got {tuple(arr.shape)}")
    if arr.shape[0] < min_rows:
        raise MotionGenError(f"{what}: needs at least {min_rows} row(s), got {arr.shape[0]}")
    if arr.shape[-1] < 1:
        raise MotionGenError(f"{what}: embedding dimension is 0")
    if not np.isfinite(arr).all():
        raise MotionGenError(f"{what}: contains NaN or inf")
    return arr


def euclidean_distance_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N1, D), (N2, D) -> (N1, N2) with dist[i, j] = ||a_i - b_j||_2 (the reference's expansion,
    clipped at 0 before the square root so rounding cannot give NaN)."""
    d2 = np.sum(a * a, axis=1, keepdims=True) - 2.0 * a @ b.T + np.sum(b * b, axis=1)
    return np.sqrt(np.maximum(d2, 0.0))


# --------------------------------------------------------------------------------------------------
# FID


def activation_statistics(emb) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance (np.cov, rowvar=False, i.e. ddof=1) of an (N, D) embedding set."""
    arr = _emb(emb, "embeddings", min_rows=2)
    return arr.mean(axis=0), np.atleast_2d(np.cov(arr, rowvar=False))


def frechet_distance(mu1, sigma1, mu2, sigma2, eps: float = 1e-6) -> float:
    """||mu1 - mu2||^2 + Tr(S1 + S2 - 2 sqrt(S1 S2)), with the reference's numerical handling: if the
    matrix square root is not finite, add eps to both diagonals and retry; drop an imaginary part that
    is only rounding (diagonal |imag| <= 1e-3), otherwise fail."""
    mu1, mu2 = np.atleast_1d(mu1), np.atleast_1d(mu2)
    sigma1, sigma2 = np.atleast_2d(sigma1), np.atleast_2d(sigma2)
    if mu1.shape != mu2.shape or sigma1.shape != sigma2.shape:
        raise MotionGenError(
            f"FID: statistics differ in dimension (means {mu1.shape} vs {mu2.shape}, "
            f"covariances {sigma1.shape} vs {sigma2.shape})"
        )
    diff = mu1 - mu2
    covmean = linalg.sqrtm(sigma1 @ sigma2)
    if not np.isfinite(covmean).all():
        offset = np.eye(sigma1.shape[0]) * eps
        covmean = linalg.sqrtm((sigma1 + offset) @ (sigma2 + offset))
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3):
            raise MotionGenError(f"FID: matrix square root has imaginary component {np.max(np.abs(covmean.imag)):.3g}")
        covmean = covmean.real
    return float(diff @ diff + np.trace(sigma1) + np.trace(sigma2) - 2.0 * np.trace(covmean))


def fid(gen, real) -> float:
    """Fréchet distance between Gaussian fits of generated and real embeddings, each (N, D), N >= 2."""
    g = _emb(gen, "FID: generated embeddings", min_rows=2)
    r = _emb(real, "FID: real embeddings", min_rows=2)
    if g.shape[1] != r.shape[1]:
        raise MotionGenError(f"FID: embedding dimensions differ ({g.shape[1]} vs {r.shape[1]})")
    mu_g, cov_g = activation_statistics(g)
    mu_r, cov_r = activation_statistics(r)
    return frechet_distance(mu_r, cov_r, mu_g, cov_g)


# --------------------------------------------------------------------------------------------------
# R-Precision and MMDist


def _paired_batches(text_emb, motion_emb, batch_size: int):
    t = _emb(text_emb, "text embeddings")
    m = _emb(motion_emb, "motion embeddings")
    if t.shape != m.shape:
        raise MotionGenError(f"text and motion embeddings must have the same shape, got {t.shape} and {m.shape}")
    if batch_size < 1:
        raise MotionGenError(f"batch_size must be >= 1, got {batch_size}")
    n_batches = len(t) // batch_size
    if n_batches == 0:
        raise MotionGenError(f"need at least batch_size={batch_size} text/motion pairs, got {len(t)}")
    n = n_batches * batch_size  # the incomplete last batch is dropped
    return t[:n].reshape(n_batches, batch_size, -1), m[:n].reshape(n_batches, batch_size, -1)


def matching_stats(text_emb, motion_emb, batch_size: int = DEFAULT_BATCH_SIZE, top_k: int = 3):
    """R-Precision [top1..top_k] and MMDist in one pass over the batches (see r_precision, mm_dist)."""
    if not 1 <= top_k <= batch_size:
        raise MotionGenError(f"top_k must be in 1..batch_size={batch_size}, got {top_k}")
    tb, mb = _paired_batches(text_emb, motion_emb, batch_size)
    hits = np.zeros(top_k)
    dist_sum = 0.0
    for t, m in zip(tb, mb):
        dist = euclidean_distance_matrix(t, m)  # (B, B): text i vs motion j; i's own motion is j == i
        dist_sum += float(np.trace(dist))
        # Stable sort so ties rank by index deterministically (the reference's default sort leaves
        # tie order unspecified).
        order = np.argsort(dist, axis=1, kind="stable")[:, :top_k]
        found = order == np.arange(len(t))[:, None]  # (B, top_k)
        hits += np.cumsum(found, axis=1).astype(bool).sum(axis=0)  # cumulative over k
    n = tb.shape[0] * batch_size
    return [float(h / n) for h in hits], dist_sum / n


def r_precision(text_emb, motion_emb, batch_size: int = DEFAULT_BATCH_SIZE, top_k: int = 3) -> list[float]:
    """[top1, ..., top_k]: fraction of texts whose own motion (same row) is among the k motions nearest
    to the text within its batch of `batch_size` (1 match + batch_size - 1 others). Rows are batched
    consecutively in the given order; the incomplete last batch is dropped."""
    return matching_stats(text_emb, motion_emb, batch_size, top_k)[0]


def mm_dist(text_emb, motion_emb, batch_size: int = DEFAULT_BATCH_SIZE) -> float:
    """MMDist: mean Euclidean distance from each text to its own motion, over the same rows that
    r_precision uses (the incomplete last batch dropped)."""
    return matching_stats(text_emb, motion_emb, batch_size, top_k=1)[1]


# --------------------------------------------------------------------------------------------------
# Diversity and MultiModality


def diversity(emb, times: int = DIVERSITY_TIMES, seed: int = 0) -> float:
    """Mean distance over `times` random pairs (min(times, N - 1) when N <= times); see module notes."""
    arr = _emb(emb, "diversity: embeddings", min_rows=2)
    times = min(int(times), len(arr) - 1)
    if times < 1:
        raise MotionGenError(f"diversity: times must be >= 1, got {times}")
    rng = np.random.default_rng(seed)
    first = rng.choice(len(arr), times, replace=False)
    second = rng.choice(len(arr), times, replace=False)
    return float(np.linalg.norm(arr[first] - arr[second], axis=1).mean())


def multimodality(emb, times: int = MULTIMODALITY_TIMES, seed: int = 0) -> float:
    """emb (N texts, K generations, D): mean distance of `times` random pairs of generations within
    each text (one index draw shared by all texts, as the reference), averaged over texts."""
    arr = _emb(emb, "multimodality: embeddings", ndim=3)
    K = arr.shape[1]
    if K < 2:
        raise MotionGenError(f"multimodality: needs at least 2 generations per text, got {K}")
    times = min(int(times), K - 1)
    if times < 1:
        raise MotionGenError(f"multimodality: times must be >= 1, got {times}")
    rng = np.random.default_rng(seed)
    first = rng.choice(K, times, replace=False)
    second = rng.choice(K, times, replace=False)
    return float(np.linalg.norm(arr[:, first] - arr[:, second], axis=2).mean())


# --------------------------------------------------------------------------------------------------
# Repetitions


def mean_ci(values):
    """(mean, 1.96 * std / sqrt(n)) over the first axis of `values` (n repetitions, e.g. 20), with
    std ddof=0 as the reference's get_metric_statistics. Floats for 1-D input, arrays otherwise
    (e.g. n x 3 R-Precision rows)."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MotionGenError(f"mean_ci: values are not a numeric array ({exc})") from None
    if arr.ndim < 1 or len(arr) < 1:
        raise MotionGenError(f"mean_ci: needs at least one value, got shape {tuple(arr.shape)}")
    if not np.isfinite(arr).all():
        raise MotionGenError("mean_ci: values contain NaN or inf")
    mean = arr.mean(axis=0)
    ci = 1.96 * arr.std(axis=0) / np.sqrt(len(arr))
    if arr.ndim == 1:
        return float(mean), float(ci)
    return mean, ci


# --------------------------------------------------------------------------------------------------
# Intervals of rates and of means over groups (the deploy table's)


Z95 = 1.959963984540054  # the two-sided 95% normal quantile
BOOTSTRAP_RESAMPLES = 2000


def wilson(k: int, n: int, z: float = Z95) -> dict | None:
    """Rate k/n with its Wilson score interval: {"mean", "lo", "hi", "k", "n"}; None for n = 0."""
    k, n = int(k), int(n)
    if n < 0 or k < 0 or k > n:
        raise MotionGenError(f"wilson: need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return None
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (no 0.9999999999999999)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return {"mean": p, "lo": lo, "hi": hi, "k": k, "n": n}


def bootstrap_mean(groups: list[list[float]], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0) -> dict | None:
    """Mean of all values pooled over `groups` (one group per sequence), with a percentile-bootstrap 95% interval
    that resamples whole groups. {"mean", "lo", "hi", "n" (values), "groups"}; lo/hi None when fewer than two
    groups hold values (a figure computed once has no interval); None when there is no value at all."""
    groups = [[float(v) for v in g] for g in groups if len(g)]
    n = sum(len(g) for g in groups)
    if n == 0:
        return None
    sums = np.array([sum(g) for g in groups])
    counts = np.array([len(g) for g in groups], dtype=np.float64)
    out = {"mean": float(sums.sum() / counts.sum()), "lo": None, "hi": None, "n": n, "groups": len(groups)}
    if len(groups) >= 2:
        idx = np.random.default_rng(seed).integers(len(groups), size=(resamples, len(groups)))
        means = sums[idx].sum(1) / counts[idx].sum(1)
        lo, hi = np.percentile(means, [2.5, 97.5])
        out.update(lo=float(lo), hi=float(hi))
    return out
