"""The record a mechanism check returns, and how a failed identity is raised."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MechanismCheckError


@dataclass
class CheckReport:
    """Largest error seen per identity (dimensionless or in the units stated)."""

    mechanism: str
    samples: int
    errors: dict[str, float] = field(default_factory=dict)
    tolerances: dict[str, float] = field(default_factory=dict)

    def __str__(self) -> str:
        rows = [f"check_mechanism({self.mechanism}): {self.samples} configurations"]
        for k, v in self.errors.items():
            rows.append(f"  {k:22s} {v:10.3e}  (tolerance {self.tolerances[k]:.1e})  ok")
        return "\n".join(rows)


def _fail(name: str, err: float, tol: float, qe) -> None:
    raise MechanismCheckError(
        name, f"error {err:.3e} > tolerance {tol:.1e} at qe = {np.round(qe, 6).tolist()}"
    )
