"""The one trajectory type: samples of the double integrator and the inputs held between them.

Both MILPs (the tracking MILP and the monolithic STL MILP) return one, the pipeline carries it,
the independent check reads it, the JSON writes it and the plots draw it.

Examples
--------
>>> import numpy as np
>>> tr = Trajectory(t=np.array([0.0, 1.0]), x=np.array([0.0, 0.5]), y=np.zeros(2), vx=np.array([0.0, 1.0]),
...                 vy=np.zeros(2), ax=np.array([1.0]), ay=np.array([0.0]))
>>> tr.horizon, tr.positions.shape
(1, (2, 2))
>>> sorted(tr.to_json())
['ax', 'ay', 't', 'vx', 'vy', 'x', 'y']
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory", "TRAJECTORY_FIELDS", "CarriesTrajectory"]

#: The fields of a trajectory, in the order of the JSON's ``trajectory`` object.
TRAJECTORY_FIELDS = ("t", "x", "y", "vx", "vy", "ax", "ay")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples ``k = 0..H`` of the discrete double integrator, zero-order hold between them.

    Attributes
    ----------
    t : ndarray, shape (H+1,)
        Sample times in seconds.
    x, y : ndarray, shape (H+1,)
        Positions in metres.
    vx, vy : ndarray, shape (H+1,)
        Velocities in m/s.
    ax, ay : ndarray, shape (H,)
        Accelerations in m/s², held over ``[t_k, t_{k+1})``.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray

    @classmethod
    def from_states(cls, t, X, U) -> Trajectory:
        """From the state matrix ``X`` (H+1, 4: x, y, vx, vy) and the inputs ``U`` (H, 2)."""
        X = np.asarray(X, float)
        U = np.asarray(U, float).reshape(-1, 2)
        return cls(t=np.asarray(t, float), x=X[:, 0], y=X[:, 1], vx=X[:, 2], vy=X[:, 3], ax=U[:, 0], ay=U[:, 1])

    @classmethod
    def empty(cls) -> Trajectory:
        """The trajectory of no solution (every array empty)."""
        e = np.zeros(0)
        return cls(t=e, x=e, y=e, vx=e, vy=e, ax=e, ay=e)

    @property
    def horizon(self) -> int:
        """``H``, the number of steps (samples minus one; -1 when empty)."""
        return len(self.t) - 1

    @property
    def positions(self) -> np.ndarray:
        """Sample positions ``(H+1, 2)`` in metres."""
        return np.stack([self.x, self.y], axis=1)

    @property
    def velocities(self) -> np.ndarray:
        """Sample velocities ``(H+1, 2)`` in m/s."""
        return np.stack([self.vx, self.vy], axis=1)

    @property
    def inputs(self) -> np.ndarray:
        """Accelerations ``(H, 2)`` in m/s²."""
        return np.stack([self.ax, self.ay], axis=1)

    def to_json(self) -> dict[str, list[float]]:
        """The JSON's ``trajectory`` object: each field as a list of floats."""
        return {k: np.asarray(getattr(self, k), float).tolist() for k in TRAJECTORY_FIELDS}


class CarriesTrajectory:
    """The samples of a result's ``trajectory`` (a :class:`Trajectory`) read as its own attributes.

    Both MILPs' results carry one ``trajectory`` and inherit this, so ``result.x`` is
    ``result.trajectory.x`` (and so on for ``t, y, vx, vy, ax, ay, positions``): nothing is stored twice.
    """

    trajectory: Trajectory

    @property
    def t(self) -> np.ndarray:
        """Sample times ``(H+1,)`` in seconds."""
        return self.trajectory.t

    @property
    def x(self) -> np.ndarray:
        """Sample x positions ``(H+1,)`` in metres."""
        return self.trajectory.x

    @property
    def y(self) -> np.ndarray:
        """Sample y positions ``(H+1,)`` in metres."""
        return self.trajectory.y

    @property
    def vx(self) -> np.ndarray:
        """Sample x velocities ``(H+1,)`` in m/s."""
        return self.trajectory.vx

    @property
    def vy(self) -> np.ndarray:
        """Sample y velocities ``(H+1,)`` in m/s."""
        return self.trajectory.vy

    @property
    def ax(self) -> np.ndarray:
        """x accelerations ``(H,)`` in m/s², held over ``[t_k, t_{k+1})``."""
        return self.trajectory.ax

    @property
    def ay(self) -> np.ndarray:
        """y accelerations ``(H,)`` in m/s², held over ``[t_k, t_{k+1})``."""
        return self.trajectory.ay

    @property
    def positions(self) -> np.ndarray:
        """Sample positions ``(H+1, 2)`` in metres."""
        return self.trajectory.positions
