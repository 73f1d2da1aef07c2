"""Follow one sender, switch when it falls silent: the rule every reader of a shared topic keeps.

Any publisher may send on a topic: a duplicate node, a second twin on the domain, a
restarted node under a new identity, a second supervisor.  A reader that must act on one
of them -- a lockstep participant on its peer's samples, the motor's command gate on the
supervisor's statuses, a supervisor's seat standing by for an older supervisor -- follows
one :class:`FollowedSender`: the first it hears (or the one it is told to follow), and
takes another's messages only once the one followed has been silent for ``silence`` s of
wall time (it died, stalled, or was restarted).  What a reader does with another's
messages meanwhile (ignore and count them, keep the newest, stand by) is its own.

No ROS: :mod:`sommer_twin.cosim.participant` and :mod:`sommer_twin.supervision.seat` use it
with the wall clock their node gives them.  Times are s of a monotonic wall clock.
"""
from __future__ import annotations

import math

__all__ = ["FollowedSender"]


class FollowedSender:
    """The one sender a reader follows, and how long it has been silent.

    Parameters
    ----------
    silence : float
        s of silence of the sender followed after which another may be followed.
    identity : str, optional
        The sender to follow (default: the first one heard, :meth:`follows`).
    heard_at : float
        s (wall clock) at which it was last heard (default: never).
    """

    def __init__(self, silence: float, identity: str | None = None, heard_at: float = -math.inf):
        self.silence = float(silence)
        #: the sender followed (None: nobody yet)
        self.identity = identity
        #: s (wall clock): when it was last heard
        self.heard_at = float(heard_at)

    def follows(self, identity: str) -> bool:
        """Is a message from ``identity`` one of the sender followed?  With nobody followed
        yet, the first sender heard is."""
        if self.identity is None:
            self.identity = identity
        return identity == self.identity

    def heard(self, now: float) -> None:
        """The sender followed was heard at ``now``."""
        self.heard_at = float(now)

    def silent_for(self, now: float) -> float:
        """s since the sender followed was last heard."""
        return now - self.heard_at

    def silent(self, now: float) -> bool:
        """Has the sender followed been silent ``silence`` s at ``now``: may another be followed?"""
        return self.silent_for(now) >= self.silence

    def switch(self, identity: str, now: float | None = None) -> None:
        """Follow ``identity`` from now on (heard at ``now``, if given)."""
        self.identity = identity
        if now is not None:
            self.heard_at = float(now)

    def forget(self) -> None:
        """Follow nobody: the next sender heard is followed."""
        self.identity = None
