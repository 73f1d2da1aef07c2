"""From three state streams to control-period blocks (what the detector node does with its topics).

``motor/state``, ``rotor/state`` and ``rotor/whirl`` arrive as separate messages, in any
order across topics, one per exchange instant k.  :class:`BlockAssembler` keeps them by
k and hands out a :class:`~.detector.SampleBlock` once every instant up to the next
control instant (k a multiple of ``period_exchanges``) is complete: the first block is
instant 0 alone, then (k_c - N, k_c].  ROS-free; the node only decodes and feeds it.
"""
from __future__ import annotations

import numpy as np

from .detector import SampleBlock

__all__ = ["BlockAssembler"]


class BlockAssembler:
    """Collect per-instant samples of the three state topics into control-period blocks.

    Parameters
    ----------
    period_exchanges : int
        N, exchanges per control period.
    step : float
        Exchange interval h in s.
    n_joints, n_whirl : int
        Lengths of ``rotor/state``'s velocity and ``rotor/whirl``'s position arrays.
    """

    def __init__(self, period_exchanges: int, step: float, n_joints: int, n_whirl: int):
        self.n = int(period_exchanges)
        self.h = float(step)
        self.n_joints, self.n_whirl = int(n_joints), int(n_whirl)
        self.motor: dict = {}
        self.rotor: dict = {}
        self.whirl: dict = {}
        self.next_instant = 0  #: the control instant the next block ends at
        self.done = -1         #: the last instant handed out

    def add_motor(self, k: int, voltage: float, current: float) -> None:
        if k > self.done:
            self.motor[k] = (voltage, current)

    def add_rotor(self, k: int, joint_velocity) -> None:
        if k > self.done and len(joint_velocity) == self.n_joints:
            self.rotor[k] = tuple(joint_velocity)

    def add_whirl(self, k: int, whirl_position) -> None:
        if k > self.done and len(whirl_position) == self.n_whirl:
            self.whirl[k] = tuple(whirl_position)

    def blocks(self):
        """Yield every block now complete, oldest first."""
        while True:
            end = self.next_instant
            if end not in self.motor or end not in self.rotor or end not in self.whirl:
                return  # each topic arrives in order: its block ends when its last instant is in
            ks = range(self.done + 1, end + 1)
            if not all(k in self.motor and k in self.rotor and k in self.whirl for k in ks):
                return
            m = np.array([self.motor.pop(k) for k in ks])
            r = np.array([self.rotor.pop(k) for k in ks])
            w = np.array([self.whirl.pop(k) for k in ks])
            t = np.array([k * self.h for k in ks])
            self.done = end
            self.next_instant = end + self.n
            yield SampleBlock(t, m[:, 0], m[:, 1], r, w)
