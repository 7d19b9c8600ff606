"""Parameters of Olfati-Saber's flocking laws, named after the paper's symbols.

The paper fixes the shapes (``d, r, eps, a, b, h_alpha, h_beta, d', r'``) but gives only the
ordering ``c1_alpha < c1_gamma < c1_beta`` for the gains. The defaults 8 < 10 < 100 were chosen on
the built-in scenarios (see the README, "Choosing the gains"): ``c1_gamma`` sets the cruise speed
(about ``sqrt(c1_gamma) / 2`` m/s), ``c1_alpha`` is large enough that agents which collide while the
flock brakes at a static destination do not stay stacked (the sigma-norm potential is bounded), and
``c1_beta`` an order above the others so that the obstacle repulsion beats the pressure of the
flock behind an agent. Each ``c2 = 2 sqrt(c1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from flocking.base.errors import FlockingError
from flocking.core.potentials import sigma_norm_of_length


class ParameterError(FlockingError):
    """A parameter value outside its domain."""


@dataclass(frozen=True)
class OlfatiSaberParams:
    """Shapes and gains of ``u = u_alpha + u_beta + u_gamma`` (FMOA paper eq. 1-4).

    Attributes
    ----------
    d : float, [m]
        Lattice distance (desired inter-agent distance).
    r : float, [m]
        Interaction (communication) range; the FMOA paper uses 8.8.
    eps : float, [1/m]
        Sigma-norm parameter.
    a, b : float, [dimensionless]
        Shape of the uneven sigmoid ``phi``, ``0 < a <= b``.
    h_alpha, h_beta : float in (0, 1)
        Bump-function plateaus for ``phi_alpha`` and ``phi_beta``.
    d_prime : float, [m]
        Desired distance to obstacles; ``None`` means ``0.6 d``.
    r_prime : float, [m]
        Interaction range with obstacles; ``None`` means ``1.2 d_prime``.
    c1_alpha, c2_alpha, c1_beta, c2_beta, c1_gamma, c2_gamma : float, [1/s^2] and [1/s]
        Gains; each ``c2`` left ``None`` becomes ``2 sqrt(c1)``.
    """

    d: float = 7.0
    r: float = 8.8
    eps: float = 0.1
    a: float = 5.0
    b: float = 5.0
    h_alpha: float = 0.2
    h_beta: float = 0.9
    # None: derived from the others in __post_init__, so every instance holds floats (the
    # annotations say what the attributes are, the ignores that None is accepted as "derive it")
    d_prime: float = None  # type: ignore[assignment]  # None -> 0.6 d
    r_prime: float = None  # type: ignore[assignment]  # None -> 1.2 d_prime
    c1_alpha: float = 8.0
    c2_alpha: float = None  # type: ignore[assignment]  # None -> 2 sqrt(c1_alpha)
    c1_beta: float = 100.0
    c2_beta: float = None  # type: ignore[assignment]  # None -> 2 sqrt(c1_beta)
    c1_gamma: float = 10.0
    c2_gamma: float = None  # type: ignore[assignment]  # None -> 2 sqrt(c1_gamma)

    def __post_init__(self) -> None:
        def fill(name: str, value: float) -> None:
            if getattr(self, name) is None:
                object.__setattr__(self, name, float(value))

        fill("d_prime", 0.6 * self.d)
        fill("r_prime", 1.2 * self.d_prime)
        for term in ("alpha", "beta", "gamma"):
            fill(f"c2_{term}", 2.0 * math.sqrt(max(getattr(self, f"c1_{term}"), 0.0)))
        for f in fields(OlfatiSaberParams):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ParameterError(f"{f.name} must be finite, got {v}")
        for name in ("d", "r", "eps", "a", "b", "d_prime", "r_prime"):
            if getattr(self, name) <= 0:
                raise ParameterError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("h_alpha", "h_beta"):
            if not 0 < getattr(self, name) < 1:
                raise ParameterError(f"{name} must lie in (0, 1), got {getattr(self, name)}")
        if self.a > self.b:
            raise ParameterError(f"need a <= b for phi(0) = 0, got a={self.a}, b={self.b}")
        for term in ("alpha", "beta", "gamma"):
            for c in ("c1", "c2"):
                if getattr(self, f"{c}_{term}") < 0:
                    raise ParameterError(f"{c}_{term} must be >= 0")

    @property
    def r_alpha(self) -> float:
        """``||r||_sigma``, [m]."""
        return float(sigma_norm_of_length(self.r, self.eps))

    @property
    def d_alpha(self) -> float:
        """``||d||_sigma``, [m]."""
        return float(sigma_norm_of_length(self.d, self.eps))

    @property
    def d_beta(self) -> float:
        """``||d'||_sigma``, [m]."""
        return float(sigma_norm_of_length(self.d_prime, self.eps))
