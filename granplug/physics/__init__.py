"""The physics layer: the granular crystal as an ODE problem.

Basin geometry, materials, contact laws and their overlaps, the compiled force kernels, system
assembly, the sparse Jacobian, the measures of a run (front speed, energies) and the striker
base class. It builds on :mod:`granplug.ode` and the utilities, and knows nothing of scenarios,
plugins or output files (:mod:`granplug.app`). See ``docs/architecture.md``.
"""
