"""Settings of the run-time controller: LMP's blend curves and :class:`ControllerConfig`."""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from artimo.control.command import ControlConfig
from artimo.errors import ControlError
from artimo.policy.runtime.command_ramp import CommandRamp

__all__ = ["STYLE_MIXING", "BlendCurve", "ControllerConfig", "activate_curve"]

#: the values of :attr:`ControllerConfig.style_mixing`
STYLE_MIXING = ("labels", "outputs", "rollouts")


def activate_curve(x: np.ndarray, bias: float, start: float = 0.0, end: float = 1.0) -> np.ndarray:
    """LMP's ActivateCurve: ``start + (end - start) * (1 - (1 - x^(1 - bias))^bias)`` for x in [0, 1].

    ``bias`` in (0, 1): small values rise late (toward the horizon), large values early.
    """
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return start + (end - start) * (1.0 - (1.0 - x ** (1.0 - bias)) ** bias)


@dataclasses.dataclass(frozen=True)
class BlendCurve:
    """One :func:`activate_curve` (bias in (0, 1), weights from ``start`` at the pivot to ``end``)."""

    bias: float = 0.5
    start: float = 0.0
    end: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.bias < 1.0 or not (0.0 <= self.start <= 1.0 and 0.0 <= self.end <= 1.0):
            raise ControlError(f"blend curve: need 0 < bias < 1 and start, end in [0, 1], got {self}")

    def __call__(self, r: np.ndarray) -> np.ndarray:
        return activate_curve(r, self.bias, self.start, self.end)


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Settings of the control loop (saved beside every generated clip).

    Attributes:
        control: speeds and the out-of-range policy of the user's control.
        position, direction, velocity, actions, styles: weight of the user's command per future
            key (blend curves over ``r``). LMP's curves rise from 0 at the pivot; here the direction is
            the command's at every key (start 1) and positions and velocities start at half of it, which
            cut the heading lag in turns from 8-10 to about 3 degrees (``docs/tuning.md#transitions``).
        correction: the network's weight per future key when reading is ``1 - correction(r)``.
        pose_blend: weight of the predicted joint positions against the velocity-integrated
            previous ones (LMP: 0.5).
        phase_blend: weight of the predicted phase state against the advanced previous phase.
        phase_amplitude_floor: the phase amplitudes never fall below this fraction of their typical
            value (the RMS at the pivot in the checkpoint's statistics; 0: no floor). On the
            Bandai data 0.5 lies near the 10th percentile. A network that is unsure of the phase
            predicts a shorter ``A (sin, cos)`` vector, and fed back frame after frame that
            shrinkage compounds until the pose freezes (measured on a short training run).
        standing_rotation_damping: share of the yaw update removed when fully standing (the
            translation is always fully damped by the standing weight).
        standing_engage_s: seconds the standing damping takes to engage fully after a stop command
            (it releases at once when the character is told to move). Damping at once stopped a
            running character dead, from 2.8 m/s to 0 in one frame, a pop in every clip with a
            stop; over 0.5 s the root slows from a run to rest in about 0.6 s (the network's own
            deceleration included), a hard but human stop.
        align_bones: turn single-child bones toward their child's predicted position.
        conform_to_root: keep the data's definition of the root exact: after each frame the
            pose is turned about the vertical through the hips until its facing (from hips and
            shoulders) equals the root's yaw, and shifted so the hips sit above the root. In the
            data these hold by construction (some state channels vary by about a millimetre),
            so a pose that drifted from its root would look far out of distribution.
        input_clip: the normalized condition is clipped to ``[-input_clip, input_clip]`` standard
            deviations (0: off). Channels the data barely varies (the Bandai takes never stand, so
            ``standing`` has a std of 2e-4) would otherwise reach thousands of standard deviations
            and throw the network far out of its training distribution.
        default_style: style used when a control names none (None: ``normal`` if the model has
            it, else its first style).
        stochastic: latent models draw ``z ~ N(0, 1)`` each frame from the seeded generator
            (else ``z = 0``); the transformer has no latent and is deterministic.
        seed: seed of those draws.
        variation: scale of the latent draws, ``z ~ N(0, variation^2)`` (1: the training distribution;
            0 is the same as ``stochastic=False``; latent models only).
        latent_hold: draw the latent once (the first frame) and hold it for the rollout, so that a seed is
            one consistent performance, instead of a new draw every frame (latent models only; a held
            draw tripled the between-seed spread of the best-of-K fine-tune: docs/tuning.md).
        style_speeds: a full stick moves at the walking or running speed of the style asked for (a
            mix: the weighted mean), from the checkpoint's per-style gaits
            (:attr:`~artimo.policy.data.layout.Layout.style_gaits`), unless ``control.style_speeds``
            is given; False (or a checkpoint without them): ``control.walk_speed`` / ``run_speed``.
        command_ramp: rate limit of the commanded velocity (:mod:`~artimo.policy.runtime.command_ramp`;
            ``CommandRamp()``: none): 4 m/s² up, 3 m/s² down, 0.6 m/s² under 0.7 m/s, which removed the
            pops of starts and stops (``docs/tuning.md#transitions``).
        style_mixing: how a control with two or more styles of nonzero weight is made (a single style,
            or none, is the labels call whatever this says, bit for bit). ``"labels"`` (the paper's):
            their weights are the style channels of the network's input, one network call.
            ``"outputs"``: one batched call with one row per style of the mix, each with that style's
            one-hot label on every key, all on the same state, and the normalized outputs blended with
            the normalized weights and read as one output (the shared state keeps the parents in
            phase). ``"rollouts"``: one rollout per style of the mix, each that style alone with its
            own state and speed, registered in time by their phases and their poses blended
            (:mod:`~artimo.policy.runtime.style_blend`); the only one of the three whose mixes' gait
            statistics lie between the parents' (19 of 21 pairs, strictly and with the noise-aware margin,
            on this release's defaults, where labels give 1 and outputs 0 / 2: docs/tuning.md, "Style
            mixing"), hence the default.
            The run-time frame graph (crowds, ``export-onnx --controller``) has labels mixing only and
            refuses the others; the crowd loader and the export use labels.
    """

    control: ControlConfig = dataclasses.field(default_factory=ControlConfig)
    position: BlendCurve = BlendCurve(0.5, 0.5)
    direction: BlendCurve = BlendCurve(0.6, 1.0)
    velocity: BlendCurve = BlendCurve(0.7, 0.5)
    actions: BlendCurve = BlendCurve(0.7)
    styles: BlendCurve = BlendCurve(0.8, 0.5, 1.0)
    correction: BlendCurve = BlendCurve(0.5)
    pose_blend: float = 0.5
    phase_blend: float = 0.5
    phase_amplitude_floor: float = 0.5
    standing_rotation_damping: float = 0.5
    standing_engage_s: float = 0.5
    align_bones: bool = True
    conform_to_root: bool = True
    input_clip: float = 5.0
    default_style: str | None = None
    stochastic: bool = True
    seed: int = 0
    variation: float = 1.0
    latent_hold: bool = False
    style_speeds: bool = True
    command_ramp: CommandRamp = CommandRamp(4.0, 3.0, 0.6, 0.7)
    style_mixing: Literal["labels", "outputs", "rollouts"] = "rollouts"

    def __post_init__(self) -> None:
        if not self.variation >= 0.0 or not np.isfinite(self.variation):
            raise ControlError(f"controller: variation must be a finite number >= 0, got {self.variation}")
        if self.style_mixing not in STYLE_MIXING:
            raise ControlError(f"ControllerConfig.style_mixing must be one of {list(STYLE_MIXING)}, "
                               f"got {self.style_mixing!r}")
