"""A PX4-like offboard state machine (PX4 v1.13, simplified): the realtime simulator's PX4 + mavros.

Pure Python; every method takes the time ``t`` explicitly. OFFBOARD is accepted after
``offboard_warmup_s`` of setpoints faster than ``offboard_min_rate_hz``; a setpoint gap over
``offboard_loss_timeout_s`` (COM_OF_LOSS_T) falls back to ``hold_mode``; the vehicle follows the
world ENU velocity setpoint only while armed and in OFFBOARD, else holds (docs/flight.md).
"""
from __future__ import annotations

import math

#: PX4 custom modes as mavros names them (mavros_msgs/State MODE_PX4_*).
MANUAL = "MANUAL"
ACRO = "ACRO"
ALTCTL = "ALTCTL"
POSCTL = "POSCTL"
OFFBOARD = "OFFBOARD"
STABILIZED = "STABILIZED"
RATTITUDE = "RATTITUDE"
AUTO_MISSION = "AUTO.MISSION"
AUTO_LOITER = "AUTO.LOITER"
AUTO_RTL = "AUTO.RTL"
AUTO_LAND = "AUTO.LAND"
AUTO_RTGS = "AUTO.RTGS"
AUTO_READY = "AUTO.READY"
AUTO_TAKEOFF = "AUTO.TAKEOFF"

KNOWN_MODES = (
    MANUAL, ACRO, ALTCTL, POSCTL, OFFBOARD, STABILIZED, RATTITUDE, AUTO_MISSION, AUTO_LOITER,
    AUTO_RTL, AUTO_LAND, AUTO_RTGS, AUTO_READY, AUTO_TAKEOFF,
)
#: Modes in which a pilot's sticks would be in control (mavros_msgs/State.manual_input).
MANUAL_INPUT_MODES = (MANUAL, ACRO, ALTCTL, POSCTL, STABILIZED, RATTITUDE)

ZERO_COMMAND = (0.0, 0.0, 0.0, 0.0)
#: ``COM_OBL_RC_ACT``-like offboard-loss actions (with RC): the mode PX4 falls back to. PX4's
#: default is Position mode (0); Hold (5) and Land (4) are the other ones modelled here. In every
#: one the modelled vehicle holds still (sticks centred; no descent is modelled for Land).
OFFBOARD_LOSS_ACTIONS = {"position": POSCTL, "hold": AUTO_LOITER, "land": AUTO_LAND}


class PX4Model(object):
    """PX4-like arming / mode / offboard-setpoint logic.

    :param offboard_min_rate_hz: setpoints must arrive faster than this for the stream to count
        (PX4 needs > 2 Hz); a longer gap restarts the warm-up.
    :param offboard_warmup_s: how long the stream must have lasted before OFFBOARD is accepted.
    :param offboard_loss_timeout_s: ``COM_OF_LOSS_T``: setpoint gap that triggers the failsafe.
    :param hold_mode: the failsafe mode after an offboard loss; None: the one of
        ``offboard_loss_action``.
    :param initial_mode: mode at start-up.
    :param offboard_loss_action: ``COM_OBL_RC_ACT``: a key of :data:`OFFBOARD_LOSS_ACTIONS`
        ("position", PX4's default: POSCTL; "hold": AUTO.LOITER; "land": AUTO.LAND).
    """

    def __init__(self, offboard_min_rate_hz=2.0, offboard_warmup_s=1.0,
                 offboard_loss_timeout_s=1.0, hold_mode=None, initial_mode=MANUAL,
                 offboard_loss_action="position"):
        if offboard_loss_action not in OFFBOARD_LOSS_ACTIONS:
            raise ValueError("offboard_loss_action must be one of %s, got %r"
                             % (sorted(OFFBOARD_LOSS_ACTIONS), offboard_loss_action))
        if hold_mode is None:
            hold_mode = OFFBOARD_LOSS_ACTIONS[offboard_loss_action]
        if not offboard_min_rate_hz > 0:
            raise ValueError("offboard_min_rate_hz must be > 0, got %r" % (offboard_min_rate_hz,))
        if not offboard_warmup_s >= 0:
            raise ValueError("offboard_warmup_s must be >= 0, got %r" % (offboard_warmup_s,))
        if not offboard_loss_timeout_s > 0:
            raise ValueError(
                "offboard_loss_timeout_s must be > 0, got %r" % (offboard_loss_timeout_s,))
        for name, mode in (("hold_mode", hold_mode), ("initial_mode", initial_mode)):
            if mode not in KNOWN_MODES or mode == OFFBOARD:
                raise ValueError("%s must be a non-OFFBOARD PX4 mode, got %r" % (name, mode))
        self.max_gap_s = 1.0 / float(offboard_min_rate_hz)
        self.warmup_s = float(offboard_warmup_s)
        self.loss_timeout_s = float(offboard_loss_timeout_s)
        self.hold_mode = hold_mode
        self.armed = False
        self.mode = initial_mode
        self.connected = True
        self._setpoint = ZERO_COMMAND
        self._last_sp_t = None  # time of the latest setpoint
        self._stream_start_t = None  # first setpoint of the current unbroken stream
        #: (t, text) of every state change, oldest first; the node logs and clears it.
        self.events = []

    # -- inputs --------------------------------------------------------------------------------
    def setpoint(self, command, t):
        """A velocity setpoint ``(vx, vy, vz, yaw_rate)`` (world ENU) arrived at time ``t``.

        Non-finite setpoints are dropped (PX4 ignores invalid setpoints; they do not feed the
        stream either).
        """
        cmd = tuple(float(c) for c in command)
        if len(cmd) != 4:
            raise ValueError("setpoint must have 4 values (vx, vy, vz, yaw_rate), got %d"
                             % len(cmd))
        if not all(math.isfinite(c) for c in cmd):
            return False
        self.update(t)
        if self._last_sp_t is None or t - self._last_sp_t > self.max_gap_s:
            self._stream_start_t = t
        self._last_sp_t = t
        self._setpoint = cmd
        return True

    def arm(self, value, t):
        """Arming (``value`` True) or disarming request; returns whether it was accepted."""
        self.update(t)
        if not value:
            if self.armed:
                self._event(t, "disarmed")
            self.armed = False
            return True
        if self.mode == OFFBOARD and not self.stream_alive(t):
            self._event(t, "arming rejected: OFFBOARD without a setpoint stream")
            return False
        if not self.armed:
            self._event(t, "armed")
        self.armed = True
        return True

    def set_mode(self, mode, t):
        """Mode request (PX4 custom-mode string); returns whether the mode is now ``mode``."""
        self.update(t)
        mode = str(mode).strip().upper()
        if mode not in KNOWN_MODES:
            self._event(t, "mode %r rejected: unknown" % mode)
            return False
        if mode == OFFBOARD and not self.stream_ready(t):
            self._event(t, "OFFBOARD rejected: setpoints must stream at > %.3g Hz for > %.3g s"
                        % (1.0 / self.max_gap_s, self.warmup_s))
            return False
        if mode != self.mode:
            self._event(t, "mode %s -> %s" % (self.mode, mode))
        self.mode = mode
        return True

    # -- time ----------------------------------------------------------------------------------
    def update(self, t):
        """Apply the offboard-loss failsafe at time ``t``; call it every control period."""
        if self.mode == OFFBOARD and (
                self._last_sp_t is None or t - self._last_sp_t > self.loss_timeout_s):
            self._event(t, "offboard setpoints lost for > %.3g s (COM_OF_LOSS_T): %s -> %s"
                        % (self.loss_timeout_s, self.mode, self.hold_mode))
            self.mode = self.hold_mode
        return self.mode

    # -- queries -------------------------------------------------------------------------------
    def stream_alive(self, t):
        """A setpoint arrived within the last ``1 / offboard_min_rate_hz`` seconds."""
        return self._last_sp_t is not None and t - self._last_sp_t <= self.max_gap_s

    def stream_ready(self, t):
        """The stream is alive and has lasted more than ``offboard_warmup_s``."""
        return self.stream_alive(t) and t - self._stream_start_t > self.warmup_s

    def in_control(self, t):
        """Whether the vehicle follows the setpoints now (armed and OFFBOARD, after ``update``)."""
        self.update(t)
        return self.armed and self.mode == OFFBOARD

    def command(self, t):
        """The velocity command the vehicle flies at ``t``: the latest setpoint when armed and in
        OFFBOARD, else zero (hold position)."""
        return self._setpoint if self.in_control(t) else ZERO_COMMAND

    @property
    def guided(self):
        """mavros's ``guided`` flag (MAV_MODE_FLAG_GUIDED_ENABLED): OFFBOARD and AUTO modes."""
        return self.mode == OFFBOARD or self.mode.startswith("AUTO.")

    @property
    def manual_input(self):
        return self.mode in MANUAL_INPUT_MODES

    def _event(self, t, text):
        self.events.append((float(t), text))
        if len(self.events) > 100:
            del self.events[:-100]
