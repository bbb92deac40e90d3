"""mastsway: rigid multibody sway simulation of forklift masts.

The package separates, as PyBaMM does, the *model* (:mod:`mastsway.model`:
bodies, joints, chains, motions from a TOML file), the *parameter values*
(the torsion parameters kappa1..N, c1..N), the *experiment* (a script of
steps, :mod:`mastsway.simulation.script`) and the *solvers*
(:mod:`mastsway.solvers`).
"""
__version__ = "0.1.0"
