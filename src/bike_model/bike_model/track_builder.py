"""Trajectories from straight and circular-arc primitives with exact geometry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bike_model.trajectory import TrackError, Trajectory


@dataclass
class _Seg:
    kind: str  # "line" or "arc"
    length: float
    radius: float = math.inf
    sign: float = 1.0  # +1 left, -1 right


class TrackBuilder:
    """Turtle-style builder from straight and circular-arc primitives (exact geometry).

    Start pose ``(x0, y0, psi0)``; ``straight(L)``; ``arc(R, angle_rad)`` with ``angle > 0``
    turning left (counter-clockwise). :meth:`end_pose` gives the exact final pose.
    """

    def __init__(self, x0=0.0, y0=0.0, psi0=0.0):
        self.pose0 = (float(x0), float(y0), float(psi0))
        self.segs: list[_Seg] = []

    def straight(self, length):
        if length < 0:
            raise ValueError(f"straight length must be >= 0, got {length}")
        if length > 0:
            self.segs.append(_Seg("line", float(length)))
        return self

    def arc(self, radius, angle):
        if radius <= 0:
            raise ValueError(f"arc radius must be > 0, got {radius}")
        if angle != 0:
            self.segs.append(_Seg("arc", float(radius) * abs(angle), float(radius),
                                  1.0 if angle > 0 else -1.0))
        return self

    @property
    def length(self) -> float:
        return float(sum(sg.length for sg in self.segs))

    @staticmethod
    def _advance(pose, sg, d):
        x, y, psi = pose
        if sg.kind == "line":
            return x + d * math.cos(psi), y + d * math.sin(psi), psi
        k = sg.sign / sg.radius
        dpsi = k * d
        return (x + (math.sin(psi + dpsi) - math.sin(psi)) / k,
                y - (math.cos(psi + dpsi) - math.cos(psi)) / k,
                psi + dpsi)

    def end_pose(self):
        pose = self.pose0
        for sg in self.segs:
            pose = self._advance(pose, sg, sg.length)
        return pose

    def build(self, ds=0.1, closed=False, name="", datum=None) -> Trajectory:
        """Sample uniformly in arc length with exact heading and curvature."""
        L = self.length
        if L <= 0:
            raise TrackError("track builder has no segments")
        if closed:
            n = max(3, int(round(L / ds)))
            s = np.arange(n) * (L / n)
        else:
            n = max(2, int(round(L / ds)) + 1)
            s = np.linspace(0.0, L, n)
        out = np.empty((n, 4))
        pose = self.pose0
        s_start = 0.0
        j = 0
        for i_seg, sg in enumerate(self.segs):
            s_end = s_start + sg.length
            last = i_seg == len(self.segs) - 1
            k = 0.0 if sg.kind == "line" else sg.sign / sg.radius
            while j < n and (s[j] < s_end - 1e-12 or last):
                x, y, psi = self._advance(pose, sg, s[j] - s_start)
                out[j] = (x, y, psi, k)
                j += 1
            pose = self._advance(pose, sg, sg.length)
            s_start = s_end
        t = Trajectory.from_samples(out[:, :2], out[:, 2], out[:, 3], closed, name, datum)
        t.length = L
        t.s = s
        return t
