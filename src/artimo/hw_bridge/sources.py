"""Target sources for the streamer: a recorded clip folder, or a live callable.

A source yields :class:`TargetSample` objects: joint names, joint targets (rad) and the clock time at
which the target was produced (so that the safety filter can reject stale ones). ``sample(t, now)``
takes the playback time ``t`` (s since streaming started, frozen during the start-up ramp) and the
monotonic clock ``now``; it returns ``None`` when the source is finished.
"""

from __future__ import annotations

import abc
import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from artimo.errors import ServoError

__all__ = ["ClipSource", "LiveSource", "TargetSample", "TargetSource", "write_clip"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TargetSample:
    """Joint ``names`` (J,), ``targets`` (J,) rad (None: no target yet), ``time`` (clock s when produced)."""

    names: tuple[str, ...]
    targets: np.ndarray | None
    time: float | None = None


class TargetSource(abc.ABC):
    """Where joint targets come from. ``joint_names`` are the names its samples carry."""

    joint_names: tuple[str, ...] = ()

    @abc.abstractmethod
    def sample(self, t: float, now: float) -> TargetSample | None:
        """The target at playback time ``t`` (s); ``None`` once the source is finished."""

    def close(self) -> None:  # noqa: B027 - an optional hook: most sources hold nothing to release
        """Release resources (default: nothing)."""


class ClipSource(TargetSource):
    """A folder written by ``artimo record --robot op3``: ``op3.npz`` with ``joint_names (J,)``,
    ``targets (F, J)`` rad and ``fps``. Linear interpolation between frames; optional looping.

    A clip whose simulation fell (``fallen`` true in the file, see :func:`artimo.sim.op3.clip.write_op3`)
    is refused unless ``allow_fallen`` (then streamed with a warning): its targets drove a robot that
    ended on the floor. A file that does not say (an older ``op3.npz``) is streamed with a warning.
    Non-finite frames are kept (and logged): the safety filter refuses them on the way out.

    Attributes:
        fallen: the simulation the clip came from fell (False when the file does not say).
        fall_time_s: when, s (None without a fall).
    """

    def __init__(self, clip_dir: str | Path, loop: bool = False, allow_fallen: bool = False) -> None:
        clip_dir = Path(clip_dir)
        path = clip_dir / "op3.npz" if clip_dir.is_dir() else clip_dir
        if not path.exists():
            raise ServoError(
                f"{path}: no op3.npz in the clip folder (record one with `artimo record --robot op3`)"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in ("joint_names", "targets", "fps") if k not in data.files]
                if missing:
                    raise ServoError(f"{path}: missing arrays {missing}; expected joint_names, targets, fps")
                names = tuple(str(n) for n in data["joint_names"])
                targets = np.asarray(data["targets"], dtype=np.float64)
                fps = float(data["fps"])
                fall = {k: data[k].item() for k in ("fallen", "fall_time_s", "fall_cause") if k in data.files}
        except (OSError, ValueError) as exc:
            raise ServoError(f"{path}: not a readable npz file ({exc})") from exc
        self.fallen, self.fall_time_s = _check_fall(path, fall, allow_fallen)
        if targets.ndim != 2 or targets.shape[1] != len(names) or targets.shape[0] < 1:
            raise ServoError(
                f"{path}: targets: expected shape (F, {len(names)}) with F >= 1, got {targets.shape}"
            )
        if not fps > 0:
            raise ServoError(f"{path}: fps: expected a positive number, got {fps}")
        bad = ~np.isfinite(targets).all(axis=1)
        if bad.any():
            log.warning(
                "%s: %d frames hold non-finite targets (first at frame %d); they will not be sent",
                path,
                int(bad.sum()),
                int(np.flatnonzero(bad)[0]),
            )
        self.path = path
        self.joint_names = names
        self.targets = targets
        self.fps = fps
        self.loop = loop

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (len(self.targets) - 1) / self.fps

    def sample(self, t: float, now: float) -> TargetSample | None:
        f = t * self.fps
        n = len(self.targets)
        if self.loop and n > 1:
            f = f % (n - 1)
        elif f > n - 1:
            return None
        i = int(np.floor(f))
        a = f - i
        j = min(i + 1, n - 1)
        q = self.targets[i] if a == 0.0 else (1.0 - a) * self.targets[i] + a * self.targets[j]
        return TargetSample(self.joint_names, q, now)


def _check_fall(path: Path, fall: dict, allow: bool) -> tuple[bool, float | None]:
    """``(fallen, fall_time_s)`` of a clip file's fall record; refuses a fallen clip unless ``allow``."""
    if "fallen" not in fall:
        log.warning("%s: the file does not say whether its simulation fell (an op3.npz from before artimo recorded "
                    "falls); check \"fell\" under \"op3\" in the clip's metrics.json before streaming it to a robot",
                    path)
        return False, None
    if not bool(fall["fallen"]):
        return False, None
    t = float(fall.get("fall_time_s", float("nan")))
    when = f"at {t:.2f} s" if np.isfinite(t) else "(time unknown)"
    cause = f" (fall criterion: {fall['fall_cause']})" if fall.get("fall_cause") else ""
    if not allow:
        raise ServoError(
            f"{path}: recorded from an OP3 simulation that fell {when}{cause}; its targets after that drove a "
            "robot on the floor. Refusing to stream it: record a motion the OP3 can follow, or pass "
            "--allow-fallen (allow_fallen=True) to stream it anyway"
        )
    log.warning("%s: streaming a clip whose OP3 simulation fell %s%s (--allow-fallen)", path, when, cause)
    return True, t if np.isfinite(t) else None


class LiveSource(TargetSource):
    """Targets from a running producer: a callable ``fn()`` or an iterator, giving
    ``(joint_names, targets (J,) rad, time s)``, or None while it has no target yet.

    ``time`` must be on the same clock as the streamer (``time.monotonic`` by default): a producer that
    stalls yields stale samples, which the safety filter refuses. An iterator that ends finishes the
    stream; ``fn`` raising stops it (torque off).
    """

    def __init__(
        self,
        fn: Callable[[], tuple[Sequence[str], np.ndarray, float] | None]
        | Iterator[tuple[Sequence[str], np.ndarray, float] | None],
        joint_names: Sequence[str] = (),
    ) -> None:
        self.fn = fn
        self.joint_names = tuple(joint_names)

    def sample(self, t: float, now: float) -> TargetSample | None:
        if callable(self.fn):
            out = self.fn()
        else:
            try:
                out = next(self.fn)
            except StopIteration:
                return None
        if out is None:
            return TargetSample(self.joint_names, None, None)
        names, targets, produced = out
        names = tuple(names)
        if not self.joint_names:
            self.joint_names = names
        return TargetSample(names, np.asarray(targets, dtype=np.float64), float(produced))

    def close(self) -> None:
        close = getattr(self.fn, "close", None)  # a generator: let it clean up
        if callable(close) and not callable(self.fn):
            close()


class ThreadedSource(TargetSource):
    """A producer stepped at ``rate_hz`` in a background thread; samples are its latest result.

    ``step()`` returns ``(joint_names, targets (J,) rad)`` for one frame (e.g. one frame of the live
    simulation); each result is stamped with ``clock()`` when it was produced, so that a producer that
    falls behind yields stale samples, which the safety filter refuses. An exception in ``step``
    stops the stream at the next sample (torque off). The thread starts at the first sample.
    """

    def __init__(
        self,
        step: Callable[[], tuple[Sequence[str], np.ndarray]],
        rate_hz: float,
        joint_names: Sequence[str] = (),
        clock: Callable[[], float] | None = None,
    ) -> None:
        import threading
        import time

        if not rate_hz > 0:
            raise ServoError(f"rate_hz: expected a positive rate, got {rate_hz}")
        self.step, self.rate_hz = step, float(rate_hz)
        self.joint_names = tuple(joint_names)
        self.clock = clock or time.monotonic
        self.frames = 0
        self._latest: TargetSample | None = None
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="live-producer", daemon=True)

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = self.clock()
        while not self._stop.is_set():
            try:
                names, targets = self.step()
            except BaseException as exc:  # noqa: BLE001 (handed to the streamer's thread at the next sample)
                self._error = exc
                return
            sample = TargetSample(tuple(names), np.asarray(targets, dtype=np.float64).copy(), self.clock())
            with self._lock:
                self._latest = sample
                self.frames += 1
            next_t += period
            delay = next_t - self.clock()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = self.clock()  # behind: re-phase

    def sample(self, t: float, now: float) -> TargetSample | None:
        if not self._thread.is_alive() and self._error is None and self.frames == 0:
            self._thread.start()
        if self._error is not None:
            raise ServoError(
                f"the live target producer failed: {type(self._error).__name__}: {self._error}"
            ) from self._error
        with self._lock:
            latest = self._latest
        if latest is None:
            return TargetSample(self.joint_names, None, None)
        if not self.joint_names:
            self.joint_names = latest.names
        return latest

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


def write_clip(clip_dir: str | Path, joint_names: Sequence[str], targets: np.ndarray, fps: float, *,
               fall_time_s: float | None = None) -> Path:
    """Write ``op3.npz`` in the layout :class:`ClipSource` reads (atomic); return its path.

    ``fall_time_s``: when the simulation the targets come from fell (s; ``fallen`` true), or None: no
    fall (``fallen`` false, ``fall_time_s`` NaN).
    """
    from artimo.atomic import atomic_path

    path = Path(clip_dir) / "op3.npz"
    with atomic_path(path) as tmp:
        np.savez(
            tmp,
            joint_names=np.asarray(list(joint_names), dtype=str),
            targets=np.asarray(targets, dtype=np.float64),
            fps=np.float64(fps),
            fallen=np.bool_(fall_time_s is not None),
            fall_time_s=np.float64(np.nan if fall_time_s is None else fall_time_s),
        )
    return path
