"""Second-order reference models (eq. 38 for position, eq. 53 for attitude).

G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2), state [y, y_dot], driven by the command r.
``discretize`` gives the exact zero-order-hold discretisation at any sample time h, so the
reference model is the same whatever rate a controller runs at.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class ReferenceModel:
    wn: float
    zeta: float

    @property
    def A(self) -> np.ndarray:
        return np.array([[0.0, 1.0], [-self.wn**2, -2.0 * self.zeta * self.wn]])

    @property
    def B(self) -> np.ndarray:
        return np.array([0.0, self.wn**2])

    def denominator(self) -> tuple[float, float, float]:
        """Coefficients of s^2 + a1 s + a0 as printed in the paper: (1, a1, a0)."""
        return 1.0, 2.0 * self.zeta * self.wn, self.wn**2

    def discretize(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(Ad, Bd) with x[k+1] = Ad x[k] + Bd r[k] exact for r held over [k h, (k+1) h)."""
        if not h > 0:
            raise ValueError(f"reference-model sample time must be > 0, got {h!r}")
        ad, bd = _discretize(self, float(h))
        return ad.copy(), bd.copy()

    def _discretize_uncached(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        m = np.zeros((3, 3))
        m[:2, :2] = self.A
        m[:2, 2] = self.B
        e = expm(m * h)
        return e[:2, :2], e[:2, 2].copy()

    def step_response(self, t: np.ndarray) -> np.ndarray:
        """Unit-step response y(t) (analytic), for zeta in (0, 1] or > 1."""
        t = np.asarray(t, dtype=float)
        wn, z = self.wn, self.zeta
        if z < 1.0:
            wd = wn * np.sqrt(1 - z * z)
            return 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
        if z == 1.0:
            return 1 - np.exp(-wn * t) * (1 + wn * t)
        s1 = -wn * (z - np.sqrt(z * z - 1))
        s2 = -wn * (z + np.sqrt(z * z - 1))
        return 1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)

    def overshoot(self) -> float:
        """Peak overshoot of the step response, as a fraction (0.05 = 5 %)."""
        if self.zeta >= 1.0:
            return 0.0
        return float(np.exp(-np.pi * self.zeta / np.sqrt(1 - self.zeta**2)))

    def settling_time(self, band: float = 0.02) -> float:
        """Last time the step response leaves the +-band around 1 (computed, not approximated)."""
        t = np.linspace(0.0, 40.0 / (self.zeta * self.wn), 400001)
        outside = np.nonzero(np.abs(self.step_response(t) - 1.0) > band)[0]
        return float(t[outside[-1] + 1]) if outside.size else 0.0


@lru_cache(maxsize=64)
def _discretize(model: ReferenceModel, h: float):
    return model._discretize_uncached(h)


POSITION_MODEL = ReferenceModel(wn=2.0, zeta=0.69)  # eq. 38: 4 / (s^2 + 2.76 s + 4)
ATTITUDE_MODEL = ReferenceModel(wn=2.0, zeta=1.0)  # eq. 53: 4 / (s^2 + 4 s + 4)
