"""What a structure model provides, written down once (:class:`StructureModel`).

Each model module (``lateral_rotor``, ``cardan_driveline``, ``jeffcott_shaft``) ends with
``MODEL = StructureModel(...)``; :mod:`sommer_twin.physics.models` is the registry.  The
simulation, the co-simulation steppers, the nodes and the views use only what is here,
never the model's name: its state layout, its compiled kernels, the spin joints it
publishes on ``rotor/state`` and the generalised whirl coordinates of ``rotor/whirl``.
(The reference speeds drawn in the views and used by the capture detector depend on
analyses of the model's parameters: :mod:`sommer_twin.analyses.zones`.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from operator import itemgetter
from typing import Any, Callable

import numpy as np

__all__ = ["StructureModel", "whirl_magnitude"]


def whirl_magnitude(positions):
    """Whirl magnitude from generalised whirl coordinates (last axis, in topic order).

    The radius sqrt(x^2 + y^2) in m from the first two coordinates (x, y), or |twist|
    in rad for a single (torsional) coordinate.  Works on scalars' tuples and on
    (N, n) arrays alike.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.shape[-1] == 1:
        return np.abs(p[..., 0])
    return np.hypot(p[..., 0], p[..., 1])


def _picker(indices):
    """``seq -> tuple(seq[i] for i in indices)``, as one C call (``itemgetter``)."""
    indices = tuple(indices)
    if len(indices) == 1:
        only = indices[0]
        return lambda seq: (seq[only],)
    return itemgetter(*indices)


@dataclass(frozen=True, eq=False)
class StructureModel:
    """One structure model: parameters, state layout, kernels and published joints.

    Parameters
    ----------
    name : str
        ``structure.model`` value in scenario files.
    parameters : type
        Frozen parameter dataclass (SI units in its field metadata).
    derivative : numba dispatcher
        ``derivative(t, s, drive_torque, p, ds) -> load_torque``: fills ``ds`` (state
        derivative) and returns the load torque on the drive shaft in N·m.
    state_names : tuple of str
        Structure states in order (m, rad, m/s, rad/s).
    spin_index : int
        Index of the drive-shaft speed (rad/s): what the motor sees.
    reported_speed_index : int
        Index of the speed the chapter reports (the output shaft of a driveline).
    spin_joints : tuple of str
        Joint names of ``rotor/state``, drive shaft first.
    spin_joint_index : tuple of (int, int)
        (angle, speed) state indices of each spin joint.
    joint_efforts : callable
        ``joint_efforts(state, load_torque, structure) -> tuple`` of N·m, one per joint.
    whirl_names : tuple of str
        Generalised whirl coordinates of ``rotor/whirl``.
    whirl_index : tuple of int
        State index of each whirl coordinate.
    whirl_rate_index : tuple of int or None
        State index of each coordinate's rate, None where the rate is not a state (the
        coupler twist rate follows from the shaft speeds).
    """

    name: str
    parameters: type
    derivative: Callable
    state_names: tuple
    spin_index: int
    reported_speed_index: int
    spin_joints: tuple
    spin_joint_index: tuple
    joint_efforts: Callable
    whirl_names: tuple
    whirl_index: tuple
    whirl_rate_index: tuple

    def __post_init__(self):
        n = len(self.state_names)
        if len(self.spin_joints) != len(self.spin_joint_index) or self.spin_joint_index[0][1] != self.spin_index:
            raise ValueError(f"{self.name}: spin joints must list the drive shaft first")
        if len(self.whirl_names) != len(self.whirl_index) or len(self.whirl_index) != len(self.whirl_rate_index):
            raise ValueError(f"{self.name}: whirl names, indices and rate indices must match")
        for i in (self.spin_index, self.reported_speed_index, *self.whirl_index):
            if not 0 <= i < n:
                raise ValueError(f"{self.name}: state index {i} out of range")

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def shaft_angle_index(self) -> int:
        """State index of the drive-shaft angle (rad)."""
        return self.spin_joint_index[0][0]

    @property
    def kernels(self):
        """:class:`~sommer_twin.physics.integrator.Kernels` (run, advance_structure,
        advance_motor) of this model, loaded from numba's disk cache on first call.

        The registry (:mod:`.models`, imported with the package) binds them: the kernels
        are built from the model modules, so this module, below those, cannot import them.
        """
        try:
            return self.__dict__["_kernels"]
        except KeyError:
            raise RuntimeError(f"structure model {self.name!r} has no kernels bound: it is not in "
                               "sommer_twin.physics.models") from None

    def bind_kernels(self, kernels) -> None:
        """Attach the compiled kernels of this model (once, by the registry)."""
        bound = self.__dict__.get("_kernels")
        if bound is not None and bound != kernels:
            raise ValueError(f"structure model {self.name!r} already has other kernels bound")
        self.__dict__["_kernels"] = kernels

    # -- what the rotor node publishes -----------------------------------------------------------
    @cached_property
    def _pickers(self):
        """Index getters of the spin angles, spin speeds and whirl coordinates (each returns a tuple)."""
        return tuple(_picker(idx) for idx in ([a for a, _ in self.spin_joint_index],
                                              [w for _, w in self.spin_joint_index], self.whirl_index))

    def joint_state(self, state, load_torque: float, structure) -> tuple[tuple, tuple, tuple]:
        """``rotor/state`` arrays: (angles rad, speeds rad/s, efforts N·m) of the spin joints.

        ``state``: a sequence of floats (a tuple or list; an array is converted first).
        """
        if isinstance(state, np.ndarray):
            state = state.tolist()
        angles, speeds, _ = self._pickers
        return angles(state), speeds(state), tuple(map(float, self.joint_efforts(state, load_torque, structure)))

    def whirl_state(self, state, state_rate) -> tuple[tuple, tuple]:
        """``rotor/whirl`` arrays: coordinates (m, rad) and their rates (m/s, rad/s), from the
        state and its time derivative (sequences of floats; arrays are converted first)."""
        if isinstance(state, np.ndarray):
            state = state.tolist()
        if isinstance(state_rate, np.ndarray):
            state_rate = state_rate.tolist()
        pick = self._pickers[2]
        return pick(state), pick(state_rate)

    def whirl_magnitude(self, state) -> float:
        """Whirl radius (m) or |twist| (rad) of a structure state (or of (N, n) states)."""
        idx = self.whirl_index
        if isinstance(state, np.ndarray) and state.ndim == 1:  # one state: the steppers' hot path
            if len(idx) == 1:
                return abs(float(state[idx[0]]))
            return math.hypot(float(state[idx[0]]), float(state[idx[1]]))
        s = np.asarray(state, dtype=np.float64)
        return whirl_magnitude(s[..., list(idx)])

    def state_from_topics(self, joint_position, joint_velocity, whirl_position, whirl_velocity) -> np.ndarray:
        """The full structure state from ``rotor/state`` and ``rotor/whirl`` (a node rejoining a run).

        Exact for every state the topics carry: spin angles and speeds, whirl coordinates
        and, where they are states, their rates.
        """
        s = np.zeros(self.n_states)
        for (a, w), p, v in zip(self.spin_joint_index, joint_position, joint_velocity, strict=True):
            s[a], s[w] = p, v
        for i, r, p, v in zip(self.whirl_index, self.whirl_rate_index, whirl_position, whirl_velocity, strict=True):
            s[i] = p
            if r is not None:
                s[r] = v
        return s

    def describe(self) -> dict[str, Any]:
        return {"model": self.name, "states": list(self.state_names), "spin_joints": list(self.spin_joints),
                "whirl": list(self.whirl_names)}
