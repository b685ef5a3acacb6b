"""Causal versions of the whole-clip labels, for poses streamed one at a time.

The whole-clip path (:meth:`artimo.retarget.op3_retarget.Op3Retargeter.prepare`) looks at the whole
clip twice: it lifts a swinging foot by ``clearance * sin(pi * phase)`` over each swing
(:func:`artimo.retarget.targets.swing_lift`), which needs the swing's length, known only at touchdown;
and it smooths the support centre with a centred Gaussian, so the body moves over the next stance foot
before the swing foot lands. Both lean on the gait's rhythm here: :class:`StreamSwing` takes the length
of the last completed swing (a walk's swings repeat), :class:`StreamSupport` predicts the frames ahead
from it. No future frame is read: a streamed frame's result is final when it is returned.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StreamSupport", "StreamSwing"]


class StreamSwing:
    """Causal swing lift of each foot.

    Args:
        feet: number of feet (their contact points are consecutive pairs of the contact flags).
        frames: the expected swing length (frames) before a swing has been seen.
    """

    def __init__(self, feet: int, frames: float) -> None:
        self.feet = feet
        self._expected = np.full(feet, float(frames))
        self._in_air = np.zeros(feet, dtype=int)  # frames since lift-off (0: down)
        self._seen_down = np.zeros(feet, dtype=bool)

    def frames_to_touchdown(self, foot: int) -> int:
        """Frames until a swinging ``foot`` is due to land (at least 1), by the last swing's length."""
        return max(round(self._expected[foot] - self._in_air[foot]), 1)

    def update(self, contacts: np.ndarray, clearance: float) -> np.ndarray:
        """(2 * feet,) bool contacts of this frame -> (feet,) m lift of each foot this frame."""
        out = np.zeros(self.feet)
        for foot in range(self.feet):
            if contacts[2 * foot] or contacts[2 * foot + 1]:
                if self._in_air[foot] > 0 and self._seen_down[foot]:
                    self._expected[:] = self._in_air[foot]  # the latest whole swing, for both feet
                self._in_air[foot] = 0
                self._seen_down[foot] = True
                continue
            self._in_air[foot] += 1
            phase = min(self._in_air[foot] / (self._expected[foot] + 1.0), 1.0)
            out[foot] = clearance * np.sin(np.pi * phase)
        return out


class StreamSupport:
    """Causal support centre: the whole clip's Gaussian-smoothed centre of the feet in contact
    (:func:`artimo.retarget.targets.support_centres`), its future half predicted.

    The clip's centred Gaussian moves the centre of mass towards the next stance foot before the
    swing foot lands; a causal average would only follow it afterwards (and the robot falls over
    the foot about to lift). Here the frames ahead are predicted from the gait's own rhythm: the feet
    now in contact stay so until the swinging foot is due to land (the last swing's length, see
    :class:`StreamSwing`), from then on the centre is where it lands (its current place moved on by
    ``landing_gain`` times its current velocity over the frames left).

    Args:
        sigma_frames: the Gaussian's standard deviation (frames), as the clip's.
        fps: frames per second.
        landing_gain: share of the swing foot's current velocity kept until touchdown (it slows down).
    """

    def __init__(self, sigma_frames: float, fps: float, landing_gain: float = 0.5) -> None:
        self.sigma = float(sigma_frames)
        self.fps = float(fps)
        self.landing_gain = landing_gain
        self.reach = int(np.ceil(3.0 * self.sigma)) if self.sigma > 0 else 0
        j = np.arange(-self.reach, self.reach + 1)
        w = np.exp(-0.5 * (j / self.sigma) ** 2) if self.sigma > 0 else np.ones(1)
        self._weights = w / w.sum()  # (2 * reach + 1,)
        self._history: list[np.ndarray] = []  # past raw centres, newest last
        self._last_points: np.ndarray | None = None

    def update(self, points: np.ndarray, contacts: np.ndarray, swing: StreamSwing) -> np.ndarray | None:
        """(4, 3) m robot-world foot points and (4,) bool contacts of this frame (after
        ``swing.update``) -> (2,) m support centre, or None while no foot touches."""
        contacts = np.asarray(contacts, dtype=bool)
        last, self._last_points = self._last_points, np.array(points, dtype=np.float64)
        if not contacts.any():
            if self._history:
                self._history.append(self._history[-1])  # held (the clip interpolates; no term here)
                del self._history[: -self.reach - 1]
            return None
        raw = points[contacts, :2].mean(axis=0)
        if not self._history:
            self._history = [raw] * (self.reach + 1)  # as the clip's "nearest" edge
        self._history.append(raw)
        del self._history[: -self.reach - 1]
        future = np.repeat(raw[None], self.reach, axis=0)
        down = contacts.reshape(-1, 2).any(axis=1)
        if self.reach and down.sum() == 1 and last is not None:
            foot = int(np.argmin(down))  # the swinging foot
            left = swing.frames_to_touchdown(foot)
            pts = points[2 * foot : 2 * foot + 2, :2].mean(axis=0)
            vel = pts - last[2 * foot : 2 * foot + 2, :2].mean(axis=0)  # m per frame
            if left <= self.reach:
                future[left - 1 :] = pts + self.landing_gain * vel * left
        window = np.concatenate([np.stack(self._history), future])
        return self._weights @ window
