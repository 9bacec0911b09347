"""Bead and wall materials (the paper's Table 1 and whatever plugins add)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Material:
    """An isotropic elastic material.

    ``density`` in kg/m³, ``youngs_modulus`` in Pa, ``poisson_ratio`` dimensionless.
    """

    name: str
    density: float
    youngs_modulus: float
    poisson_ratio: float

    def __post_init__(self) -> None:
        if not (self.density > 0 and self.youngs_modulus > 0 and -1 < self.poisson_ratio < 0.5):
            raise ValueError(
                f"material {self.name!r}: need density > 0, youngs_modulus > 0 and "
                f"-1 < poisson_ratio < 0.5, got {self}"
            )

    @property
    def compliance(self) -> float:
        """(1 − ν²)/E, the material's share of a Hertz contact's compliance, in 1/Pa."""
        return (1.0 - self.poisson_ratio**2) / self.youngs_modulus

    def sphere_mass(self, radius: float) -> float:
        """Mass of a sphere of this material and ``radius`` (m), in kg."""
        import math

        return self.density * 4.0 / 3.0 * math.pi * radius**3
