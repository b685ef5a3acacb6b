"""Where the live loop's kinematic poses come from: :class:`PoseSource` (the interface) and the
run-time generator as a source (:class:`ControllerSource`). The mocap playback source is
:class:`artimo.sim.live.playback.PlaybackSource`.
"""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING

import numpy as np

from artimo.control.command import Control, ControlConfig
from artimo.motion import SkeletonProfile

if TYPE_CHECKING:
    from artimo.motion.skeleton import Skeleton

__all__ = ["ControllerSource", "PoseSource"]


class PoseSource(abc.ABC):
    """Gives one kinematic pose per frame for a control (a skeleton, its profile and rate)."""

    skeleton: Skeleton
    profile: SkeletonProfile
    fps: float
    scale: float
    styles: tuple[str, ...]
    control_config: ControlConfig
    trained: bool = True
    default_style: str | None = None  # the style of a control that names none

    @abc.abstractmethod
    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Back to the start; returns the starting pose: rotations (J, 4) wxyz, translations (J, 3) m."""

    @abc.abstractmethod
    def step(self, control: Control) -> tuple[np.ndarray, np.ndarray]:
        """The next pose under ``control``: rotations (J, 4), translations (J, 3)."""

    @property
    def contacts(self) -> np.ndarray | None:
        """(C,) bool, the source's own foot contacts for its last pose, in ``profile.contact_joints``
        order; None: the source has none (the retargeting labels them from the pose)."""
        return None


class ControllerSource(PoseSource):
    """The run-time generator (:class:`artimo.policy.runtime.controller.Controller`) as a pose source.

    Its poses come with the generator's own foot contacts (its contact outputs above
    ``contact_threshold``): the generated feet skate on stance faster than the retargeting's
    kinematic contact test allows (0.15 m/s), so that test finds no stance for a third of a turn and
    the OP3 falls; with the generator's labels the OP3 stance feet stay planted (measured: the shipped
    model's walk with a turn, no fall, assist 0.21 -> 0.07 body weights).
    """

    contact_threshold: float = 0.5

    def __init__(self, controller, trained: bool = True) -> None:
        self.controller = controller
        ch = controller.character
        self.skeleton, self.profile, self.scale = ch.skeleton, ch.profile, ch.scale
        self.fps, self.styles = float(controller.fps), tuple(controller.styles)
        self.control_config = controller.config.control
        self.default_style = controller.default_style
        self.trained = trained
        self._order = controller.profile_contact_index
        self._contacts: np.ndarray | None = None

    def reset(self) -> tuple[np.ndarray, np.ndarray]:
        self.controller.reset()
        p = self.controller.pose()
        self._keep_contacts(p.contacts)
        return p.rotations, p.translations

    def step(self, control: Control) -> tuple[np.ndarray, np.ndarray]:
        p = self.controller.step(control)
        self._keep_contacts(p.contacts)
        return p.rotations, p.translations

    def _keep_contacts(self, values: np.ndarray) -> None:
        if self._order is None:
            return
        self._contacts = np.asarray(values)[self._order] > self.contact_threshold

    @property
    def contacts(self) -> np.ndarray | None:
        return None if self._contacts is None else self._contacts.copy()
