"""The paper's materials (Table 1): stainless steel 316 and polycarbonate."""

from granplug import Material, hookimpl

STEEL = Material("steel", density=8000.0, youngs_modulus=193e9, poisson_ratio=0.3)
POLYCARBONATE = Material("polycarbonate", density=1200.0, youngs_modulus=2.3e9, poisson_ratio=0.37)


@hookimpl
def register_materials(register):
    register(STEEL)
    register(POLYCARBONATE)
