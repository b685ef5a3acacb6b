"""Joystick-style input for ``artimo play``: the keyboard map of the passive viewer and a gamepad thread.

The passive viewer's ``key_callback`` fires on key PRESS only, with the raw GLFW keycode (no
release, no repeat), so keys cannot be "held to walk": each press *steps* a persistent command
(:class:`CommandState`): the stick's forward amount, the heading, run, the style mix. Keys are
chosen off MuJoCo's own shortcuts (letters, digits 0-5, Space, Backspace, Tab and ``[ ]`` act on
the viewer itself). A gamepad (pygame with ``SDL_VIDEODRIVER=dummy``, so no window is opened) is
polled at about 100 Hz in a thread: the left stick is the stick (dead zone 0.1), the right stick
turns the heading, button A toggles run, the shoulder buttons step the style mix, Back resets and
Start toggles recording. Both write into the same :class:`CommandState`, which the live loop
reads once per frame with :meth:`CommandState.control`.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from artimo.control.command import Control

__all__ = [
    "KEYMAP",
    "CommandState",
    "Gamepad",
    "GamepadConfig",
    "InputConfig",
    "KeyBinding",
    "apply_dead_zone",
    "describe_keymap",
    "open_gamepad",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InputConfig:
    """Steps of the keyboard command.

    Attributes:
        speed_step: stick forward amount per Up/Down press (the stick's y, in [-max_back, 1]).
        max_back: largest backward stick amount (walking backwards keeps facing the heading).
        heading_step: radians per Left/Right press (Left turns left: positive yaw about +Y).
        style_step: weight moved to the next style per Insert/Delete press (style mixing).
        turn_rate: rad/s of heading change at full right stick (gamepad).
    """

    speed_step: float = 0.25
    max_back: float = 0.5
    heading_step: float = math.radians(22.5)
    style_step: float = 0.25
    turn_rate: float = math.radians(120.0)


@dataclass(frozen=True)
class KeyBinding:
    """One key: its GLFW keycode, the name xdotool and people use, and the action it triggers."""

    keycode: int
    key: str
    action: str
    help: str
    short: str = ""


#: The keyboard map (GLFW keycodes). Printed at start and shown in the viewer's overlay.
KEYMAP: tuple[KeyBinding, ...] = (
    KeyBinding(265, "Up", "faster", "speed up (stick forward +0.25)", "faster"),
    KeyBinding(264, "Down", "slower", "slow down / walk backwards (-0.25)", "slower / back"),
    KeyBinding(263, "Left", "turn_left", "turn heading left 22.5 deg", "turn left"),
    KeyBinding(262, "Right", "turn_right", "turn heading right 22.5 deg", "turn right"),
    KeyBinding(257, "Return", "toggle_run", "toggle walk / run", "walk/run"),
    KeyBinding(268, "Home", "stop", "stop (stick to zero)", "stop"),
    KeyBinding(266, "Page_Up", "next_style", "next style (one-hot)", "next style"),
    KeyBinding(267, "Page_Down", "previous_style", "previous style (one-hot)", "prev. style"),
    KeyBinding(260, "Insert", "mix_more", "mix +0.25 of the following style", "mix more"),
    KeyBinding(261, "Delete", "mix_less", "mix -0.25 of the following style", "mix less"),
    KeyBinding(269, "End", "reset", "reset the character", "reset"),
    KeyBinding(298, "F9", "toggle_record", "start / stop recording a clip", "record on/off"),
    KeyBinding(299, "F10", "toggle_follow", "camera follows the heading on / off", "follow cam"),
    KeyBinding(297, "F8", "toggle_ghost", "reference ghost on / off", "ghost"),
)

_BY_CODE = {b.keycode: b for b in KEYMAP}


def describe_keymap() -> str:
    """The key map as aligned lines (for the terminal and the overlay)."""
    return "\n".join(f"{b.key:<10} {b.help}" for b in KEYMAP)


def apply_dead_zone(value: float, dead_zone: float) -> float:
    """An axis value in [-1, 1] with the dead zone removed and the rest rescaled to [-1, 1]."""
    v = max(-1.0, min(1.0, float(value)))
    if abs(v) <= dead_zone:
        return 0.0
    return math.copysign((abs(v) - dead_zone) / (1.0 - dead_zone), v)


class CommandState:
    """The user's persistent command, shared by the keyboard, the gamepad and the live loop (thread-safe).

    Args:
        styles: the style names the generator knows (may be empty: a playback source has none).
        config: the steps.
    """

    def __init__(self, styles: Sequence[str] = (), config: InputConfig = InputConfig()) -> None:
        self.styles = tuple(styles)
        self.config = config
        self._lock = threading.Lock()
        self.forward = 0.0  # stick y from the keyboard
        self.heading = 0.0  # rad
        self.run = False
        self.style = 0  # index of the primary style
        self.mix = 0.0  # weight of the style after it
        self.pad_stick: tuple[float, float] | None = None  # the gamepad's stick while it is off centre
        self.requests: list[str] = []  # "reset", "toggle_record", "toggle_follow", "toggle_ghost": for the app

    def set_heading(self, heading: float) -> None:
        with self._lock:
            self.heading = math.remainder(float(heading), 2 * math.pi)

    def apply(self, action: str) -> None:
        """Apply one named action (the actions of :data:`KEYMAP`)."""
        c = self.config
        with self._lock:
            if action == "faster":
                self.forward = min(1.0, round(self.forward + c.speed_step, 6))
            elif action == "slower":
                self.forward = max(-c.max_back, round(self.forward - c.speed_step, 6))
            elif action == "turn_left":
                self.heading = math.remainder(self.heading + c.heading_step, 2 * math.pi)
            elif action == "turn_right":
                self.heading = math.remainder(self.heading - c.heading_step, 2 * math.pi)
            elif action == "toggle_run":
                self.run = not self.run
            elif action == "stop":
                self.forward = 0.0
            elif action in ("next_style", "previous_style"):
                if self.styles:
                    self.style = (self.style + (1 if action == "next_style" else -1)) % len(self.styles)
                self.mix = 0.0
            elif action in ("mix_more", "mix_less"):
                step = c.style_step if action == "mix_more" else -c.style_step
                self.mix = min(1.0, max(0.0, round(self.mix + step, 6))) if len(self.styles) > 1 else 0.0
            elif action in ("reset", "toggle_record", "toggle_follow", "toggle_ghost"):
                if action == "reset":
                    self.forward, self.run, self.mix = 0.0, False, 0.0
                self.requests.append(action)
            else:
                raise ValueError(f"unknown input action {action!r}; expected one of {[b.action for b in KEYMAP]}")

    def on_key(self, keycode: int) -> str | None:
        """The viewer's key callback: applies the bound action; returns its name (None: not ours)."""
        b = _BY_CODE.get(int(keycode))
        if b is None:
            return None
        self.apply(b.action)
        log.debug("key %s -> %s", b.key, b.action)
        return b.action

    def take_requests(self) -> list[str]:
        """The pending reset/record requests, oldest first (cleared)."""
        with self._lock:
            out, self.requests = self.requests, []
        return out

    def weights(self) -> dict[str, float]:
        """Style name -> weight (the primary style and, when mixing, the next one)."""
        with self._lock:
            return self._weights()

    def _weights(self) -> dict[str, float]:
        if not self.styles:
            return {}
        a = self.styles[self.style]
        if self.mix <= 0 or len(self.styles) < 2:
            return {a: 1.0}
        b = self.styles[(self.style + 1) % len(self.styles)]
        return {a: round(1.0 - self.mix, 6), b: round(self.mix, 6)}

    def control(self) -> Control:
        """This frame's :class:`~artimo.control.command.Control`.

        The gamepad's stick wins while it is off centre; walking backwards (negative forward) keeps
        the body facing the heading instead of turning round.
        """
        with self._lock:
            stick = self.pad_stick if self.pad_stick is not None else (0.0, self.forward)
            facing = self.heading if stick[1] < 0 else None
            return Control(stick=(float(stick[0]), float(stick[1])), heading=self.heading, facing=facing,
                           run=self.run, styles=self._weights())

    def snapshot(self) -> dict:
        """JSON-ready state for the overlay and the telemetry."""
        with self._lock:
            return {"forward": self.forward, "heading_deg": math.degrees(self.heading), "run": self.run,
                    "styles": self._weights(), "gamepad": self.pad_stick is not None}


@dataclass(frozen=True)
class GamepadConfig:
    """The gamepad mapping (SDL's game-controller numbering, as an Xbox pad reports under pygame).

    Attributes:
        dead_zone: stick values below it are zero (then rescaled).
        poll_hz: polling rate of the thread.
        left_x, left_y, right_x: axis indices (y axes point down on pads: pushed forward is negative).
        run_button, reset_button, record_button: buttons (A, Back, Start).
        style_down, style_up: shoulder buttons (LB, RB): mix less / more of the next style; both
            pressed together step the primary style.
    """

    dead_zone: float = 0.1
    poll_hz: float = 100.0
    left_x: int = 0
    left_y: int = 1
    right_x: int = 3
    run_button: int = 0
    reset_button: int = 6
    record_button: int = 7
    style_down: int = 4
    style_up: int = 5


class Gamepad:
    """Polls a joystick in a daemon thread and writes it into a :class:`CommandState`.

    Args:
        joystick: an object with ``get_numaxes()``, ``get_axis(i)``, ``get_numbuttons()``,
            ``get_button(i)`` (a ``pygame.joystick.Joystick``, or a fake in tests).
        state: the command to write.
        config: the mapping.
        pump: called before each poll (``pygame.event.pump``), or None.
        wait: called with the poll period (s) before each poll of the thread (injectable for tests);
            None: wait on the stop event, so that :meth:`stop` ends a wait at once.
    """

    def __init__(self, joystick, state: CommandState, config: GamepadConfig = GamepadConfig(),
                 pump: Callable[[], None] | None = None, wait: Callable[[float], object] | None = None) -> None:
        self.joystick, self.state, self.config, self.pump = joystick, state, config, pump
        self.wait = wait
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._buttons: dict[int, bool] = {}
        self.polls = 0

    def _axis(self, i: int) -> float:
        return float(self.joystick.get_axis(i)) if i < self.joystick.get_numaxes() else 0.0

    def _pressed(self, i: int) -> bool:
        """True on the poll where button ``i`` goes down (edge, so holding does not repeat)."""
        down = bool(i < self.joystick.get_numbuttons() and self.joystick.get_button(i))
        was = self._buttons.get(i, False)
        self._buttons[i] = down
        return down and not was

    def poll(self, dt: float) -> None:
        """Read the pad once; ``dt`` seconds since the last poll (for the turn rate)."""
        c, s = self.config, self.state
        if self.pump is not None:
            self.pump()
        x = apply_dead_zone(self._axis(c.left_x), c.dead_zone)
        y = -apply_dead_zone(self._axis(c.left_y), c.dead_zone)
        norm = math.hypot(x, y)
        if norm > 1.0:
            x, y = x / norm, y / norm
        turn = apply_dead_zone(self._axis(c.right_x), c.dead_zone)
        with s._lock:
            s.pad_stick = (x, y) if (x or y) else None
        if turn:
            s.set_heading(s.heading - turn * s.config.turn_rate * dt)  # right stick right turns right
        up, down = self._pressed(c.style_up), self._pressed(c.style_down)
        if up and down:
            s.apply("next_style")
        elif up:
            s.apply("mix_more")
        elif down:
            s.apply("mix_less")
        for button, action in ((c.run_button, "toggle_run"), (c.reset_button, "reset"),
                               (c.record_button, "toggle_record")):
            if self._pressed(button):
                s.apply(action)
        self.polls += 1

    def start(self) -> Gamepad:
        """Start the polling thread (daemon; :meth:`stop` ends it)."""
        period = 1.0 / self.config.poll_hz
        wait = self._stop.wait if self.wait is None else self.wait

        def loop() -> None:
            while True:
                wait(period)
                if self._stop.is_set():
                    return
                try:
                    self.poll(period)
                except Exception as exc:  # noqa: BLE001 (an unplugged pad must not kill the viewer)
                    log.warning("gamepad polling stopped: %s", exc)
                    return

        self._thread = threading.Thread(target=loop, name="artimo-gamepad", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)


def open_gamepad(state: CommandState, config: GamepadConfig = GamepadConfig()) -> Gamepad | None:
    """The first connected gamepad (pygame, headless), started; None when pygame or a pad is missing."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    # SDL otherwise takes SIGTERM (and SIGINT where Python left it at the default) and turns it into
    # a quit event that nobody reads: `artimo play` under `timeout` never ended (issue 20)
    os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")
    try:
        import pygame
    except ImportError:
        log.info("pygame is not installed: no gamepad (keyboard only)")
        return None
    pygame.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        log.info("no gamepad connected (keyboard only)")
        return None
    pad = pygame.joystick.Joystick(0)
    pad.init()
    log.info("gamepad: %s (%d axes, %d buttons)", pad.get_name(), pad.get_numaxes(), pad.get_numbuttons())
    return Gamepad(pad, state, config, pump=pygame.event.pump).start()

