"""``artimo prepare``: motion capture folder -> prepared dataset (X, Y, split, normalization, layout).

Pipeline: discover and label the takes (:mod:`artimo.policy.data.labels`); per take, in ``workers``
processes, read the BVH, compute the samples of the take and of its mirror image
(:func:`artimo.motion.mirror_motion` with the profile's symmetry; the mirror reuses the take's
local phases with left and right sensors swapped, since mirroring swaps the feet and keeps heights
and speeds), cached per take under a key hashed from the file's bytes, every setting that affects
the features and the feature code itself (:mod:`artimo.policy.data.feature_version`); then split by
take (whole takes, with their mirrors, on one side; stratified by style; seeded), normalization
statistics over the training split, and an atomic write of the ``.npz`` with the resolved config
beside it (``DATASET.json``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import logging
import multiprocessing
import time
import zlib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import artimo
from artimo.atomic import atomic_path
from artimo.config import config_to_dict, save_config
from artimo.errors import ConfigError, DatasetError
from artimo.motion import BVHConfig, Motion, Skeleton, SkeletonProfile, detect_profile, get_profile, parse_bvh
from artimo.motion.mirror import mirror_corrections, mirror_motion
from artimo.policy.data.dataset import TRAIN, VALIDATION, PreparedDataset, save_dataset
from artimo.policy.data.feature_version import FEATURE_VERSION, feature_code_hash
from artimo.policy.data.features import FeatureConfig
from artimo.policy.data.labels import Take, discover_takes
from artimo.policy.data.layout import Layout
from artimo.policy.data.normalization import Normalization
from artimo.policy.data.style_gaits import measure_style_gaits
from artimo.policy.data.take_features import take_features, take_layout

__all__ = ["PrepareConfig", "PrepareReport", "default_cache_dir", "prepare_dataset", "split_takes", "write_prepared"]

log = logging.getLogger(__name__)


def default_cache_dir() -> Path:
    """``~/.cache/artimo/features``."""
    return Path.home() / ".cache" / "artimo" / "features"


@dataclasses.dataclass(frozen=True)
class PrepareConfig:
    """Settings of ``artimo prepare``.

    Attributes:
        features: the feature settings.
        styles: keep only these styles (empty: all styles found).
        mapping: JSON mapping file labelling takes of other data (see :mod:`artimo.policy.data.labels`).
        profile: built-in skeleton profile name; None = detect from the first take.
        bvh: BVH reading settings.
        mirror: add the mirrored copy of every take.
        validation_fraction: fraction of each style's takes held out for validation.
        seed: seed of the split.
        workers: worker processes (1 = in this process).
        cache_dir: per-take feature cache (None = :func:`default_cache_dir`).
        use_cache: read and write the cache.
    """

    features: FeatureConfig = dataclasses.field(default_factory=FeatureConfig)
    styles: tuple[str, ...] = ()
    mapping: Path | None = None
    profile: str | None = None
    bvh: BVHConfig = dataclasses.field(default_factory=BVHConfig)
    mirror: bool = True
    validation_fraction: float = 0.1
    seed: int = 0
    workers: int = 2
    cache_dir: Path | None = None
    use_cache: bool = True

    def __post_init__(self) -> None:
        if not 0 <= self.validation_fraction < 1:
            raise ConfigError(f"prepare: validation_fraction must lie in [0, 1), got {self.validation_fraction}")
        if self.workers < 1:
            raise ConfigError(f"prepare: workers must be >= 1, got {self.workers}")


@dataclasses.dataclass
class PrepareReport:
    """What a prepare run did.

    Attributes:
        takes: takes prepared; frames: their frames (one copy); samples: rows of X.
        cache_hits: takes read from the cache.
        timings: seconds per stage, summed over takes (``load``, ``mirror``, ``fk``,
            ``root_trajectory``, ``actions_contacts``, ``phases``, ``state``, ``assembly``), and
            ``wall`` (the whole run, including the split and normalization).
    """

    takes: int
    frames: int
    samples: int
    cache_hits: int
    timings: dict[str, float]


def split_takes(takes: list[Take], fraction: float, seed: int) -> np.ndarray:
    """``(T,)`` int8 split per take: per style, ``round(fraction * n)`` takes (at least 1 when a
    style has 2 or more and ``fraction > 0``) drawn by a generator seeded from ``seed`` and the style."""
    split = np.full(len(takes), TRAIN, dtype=np.int8)
    by_style: dict[str, list[int]] = {}
    for i, t in enumerate(takes):
        by_style.setdefault(t.style, []).append(i)
    for style, idx in sorted(by_style.items()):
        n = len(idx)
        k = round(fraction * n)
        if fraction > 0 and n >= 2:
            k = min(max(k, 1), n - 1)
        rng = np.random.default_rng([seed, zlib.crc32(style.encode())])
        split[np.array(idx)[rng.permutation(n)[:k]]] = VALIDATION
    return split


def _cache_key(
    data: bytes, take: Take, style_weights: np.ndarray, layout_json: str, cfg: PrepareConfig, profile: str, code: str
) -> str:
    """Cache key of one take: the file's bytes, its settings and ``code`` (:func:`feature_code_hash`)."""
    h = hashlib.sha256()
    h.update(data)
    meta = {
        "version": FEATURE_VERSION,
        "artimo": artimo.__version__,
        "code": code,
        "start": take.start,
        "stop": take.stop,
        "style": style_weights.tolist(),
        "features": config_to_dict(cfg.features),
        "bvh": config_to_dict(cfg.bvh),
        "mirror": cfg.mirror and take.mirror,
        "profile": profile,
        "layout": hashlib.sha256(layout_json.encode()).hexdigest(),
    }
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()[:32]


def _load_motion(data: bytes, take: Take, cfg: PrepareConfig) -> Motion:
    motion = parse_bvh(data, str(take.path), cfg.bvh)
    if take.start or take.stop is not None:
        motion = motion.slice(take.start, take.stop)
    return motion


@functools.lru_cache(maxsize=8)
def _corrections(skeleton: Skeleton, profile: SkeletonProfile) -> np.ndarray:
    """Mirror corrections of a skeleton (the same for every take of it; computed once per process)."""
    return mirror_corrections(skeleton, profile)


def _process_take(job: tuple) -> dict:
    """Worker: the samples of one take (and its mirror); from the cache when possible."""
    take, style_weights, layout_json, cfg, profile_name, code = job
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    data = take.path.read_bytes()
    cache_dir = cfg.cache_dir or default_cache_dir()
    key = _cache_key(data, take, style_weights, layout_json, cfg, profile_name, code)
    cache_file = cache_dir / f"{key}.npz"
    if cfg.use_cache and cache_file.exists():
        try:
            with np.load(cache_file, allow_pickle=False) as f:
                out = {k: f[k] for k in ("x", "y", "frame", "mirrored")}
            out.update(name=take.name, cached=True, timings={"cache_read": time.perf_counter() - t0})
            return out
        except (OSError, ValueError, KeyError):
            log.warning("%s: unreadable cache entry, recomputing", cache_file)
    profile = get_profile(profile_name)
    layout = Layout.from_json(layout_json)
    motion = _load_motion(data, take, cfg)
    timings["load"] = time.perf_counter() - t0
    feats = take_features(motion, profile, style_weights, layout, cfg.features)
    parts = [(feats, False)]
    if cfg.mirror and take.mirror:
        t1 = time.perf_counter()
        mirrored = mirror_motion(motion, profile, _corrections(motion.skeleton, profile))
        timings["mirror"] = time.perf_counter() - t1
        sensors = list(profile.contact_joints)
        swap = {a: b for a, b in profile.symmetry} | {b: a for a, b in profile.symmetry}
        cols = np.array([sensors.index(swap.get(s, s)) for s in sensors])
        parts.append(
            (take_features(mirrored, profile, style_weights, layout, cfg.features, feats.phases.take(cols)), True)
        )
    for tf, _ in parts:
        for k, v in tf.timings.items():
            timings[k] = timings.get(k, 0.0) + v
    n = len(feats.x)
    out = {
        "x": np.concatenate([tf.x for tf, _ in parts]),
        "y": np.concatenate([tf.y for tf, _ in parts]),
        "frame": np.concatenate([np.arange(n, dtype=np.int32) for _ in parts]),
        "mirrored": np.concatenate([np.full(n, m) for _, m in parts]),
    }
    if cfg.use_cache:
        with atomic_path(cache_file) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **out)
    out.update(name=take.name, cached=False, timings=timings)
    return out


def _normalization(x: np.ndarray, y: np.ndarray, rows: np.ndarray, chunk: int = 65536) -> Normalization:
    """As :meth:`Normalization.fit` over ``x[rows], y[rows]``, accumulated in float64 chunks."""
    if len(rows) == 0:
        raise DatasetError("cannot compute normalization statistics: the training split is empty")

    def stats(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.zeros(a.shape[1])
        for i in range(0, len(rows), chunk):
            s += a[rows[i : i + chunk]].sum(0, dtype=np.float64)
        mean = s / len(rows)
        q = np.zeros(a.shape[1])
        for i in range(0, len(rows), chunk):
            q += ((a[rows[i : i + chunk]].astype(np.float64) - mean) ** 2).sum(0)
        std = np.sqrt(q / len(rows))
        std = np.where(std < 1e-6, 1.0, std)
        return mean.astype(np.float32), std.astype(np.float32)

    xm, xs = stats(x)
    ym, ys = stats(y)
    return Normalization(xm, xs, ym, ys)


def prepare_dataset(
    data_dir: str | Path,
    config: PrepareConfig = PrepareConfig(),
    on_take: Callable[[str, bool], None] | None = None,
    on_start: Callable[[int], None] | None = None,
) -> tuple[PreparedDataset, PrepareReport]:
    """Build the prepared dataset of a data folder.

    Args:
        data_dir: the motion folder (Bandai, 100STYLE, or labelled by ``config.mapping``).
        config: settings.
        on_take: called with (take name, from cache) after each take (progress display).
        on_start: called once with the number of takes.

    Returns:
        the dataset and a :class:`PrepareReport`.
    """
    t_start = time.perf_counter()
    takes = discover_takes(data_dir, config.styles or None, config.mapping)
    if not takes:
        raise DatasetError(f"{data_dir}: no takes to prepare")
    styles = tuple(sorted({t.style for t in takes}))
    first = _load_motion(takes[0].path.read_bytes(), takes[0], config)
    profile: SkeletonProfile = get_profile(config.profile) if config.profile else detect_profile(first.skeleton)
    profile.check(first.skeleton)
    layout = take_layout(first, profile, styles, config.features)
    layout_json = layout.to_json()
    eye = np.eye(len(styles))
    code = feature_code_hash() if config.use_cache else ""
    jobs = [(t, eye[styles.index(t.style)], layout_json, config, profile.name, code) for t in takes]
    if on_start:
        on_start(len(jobs))
    log.info(
        "preparing %d takes (%d styles, profile %s) with %d workers",
        len(takes),
        len(styles),
        profile.name,
        config.workers,
    )
    results: list[dict] = []
    if config.workers == 1:
        for job in jobs:
            results.append(_process_take(job))
            if on_take:
                on_take(results[-1]["name"], results[-1]["cached"])
    else:
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=config.workers, mp_context=ctx) as pool:
            for res in pool.map(_process_take, jobs, chunksize=1):
                results.append(res)
                if on_take:
                    on_take(res["name"], res["cached"])
    split_t = split_takes(takes, config.validation_fraction, config.seed)
    counts = [len(r["x"]) for r in results]
    x = np.concatenate([r["x"] for r in results])
    y = np.concatenate([r["y"] for r in results])
    take_idx = np.repeat(np.arange(len(takes), dtype=np.int32), counts)
    frame = np.concatenate([r["frame"] for r in results]).astype(np.int32)
    mirrored = np.concatenate([r["mirrored"] for r in results]).astype(bool)
    split = split_t[take_idx]
    norm = _normalization(x, y, np.flatnonzero(split == TRAIN))
    ru = layout.y["root_update"].slice
    gaits = measure_style_gaits(y[:, ru], take_idx, frame, mirrored, [t.style for t in takes],
                                [t.content for t in takes], layout.fps)
    layout = dataclasses.replace(layout, style_gaits=gaits)
    ds = PreparedDataset(x, y, take_idx, frame, mirrored, split, tuple(t.name for t in takes), layout, norm)
    timings: dict[str, float] = {}
    for r in results:
        for k, v in r["timings"].items():
            timings[k] = timings.get(k, 0.0) + v
    timings["wall"] = time.perf_counter() - t_start
    frames = int(sum(len(r["frame"]) - int(r["mirrored"].sum()) + 1 for r in results))
    report = PrepareReport(len(takes), frames, len(x), sum(r["cached"] for r in results), timings)
    log.info("prepared %d samples (X %s, Y %s) in %.1f s", len(x), x.shape, y.shape, timings["wall"])
    return ds, report


def write_prepared(path: str | Path, ds: PreparedDataset, config: PrepareConfig) -> Path:
    """Write the dataset (atomically) and the resolved config beside it (``<stem>.json``); returns that path."""
    path = Path(path)
    save_dataset(path, ds)
    cfg_path = path.with_suffix(".json")
    save_config(cfg_path, config)
    return cfg_path
