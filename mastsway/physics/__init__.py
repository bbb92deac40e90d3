"""mastsway.physics: Adams functions, motion profiles and the compiled equations of motion.

Importing this package points numba's cache at a per-user folder keyed by the
compiled sources (:mod:`mastsway.runtime.kernel_cache`) before any kernel is defined;
every compiled module of mastsway lives here or imports from here first.
"""
from mastsway.runtime import kernel_cache as _kernel_cache

_kernel_cache.configure()
