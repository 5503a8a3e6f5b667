"""Compiler settings shared by the Numba kernels.

FASTMATH: the LLVM fast-math flags of the pair and element kernels
(`numba.njit(fastmath=FASTMATH)`): no signed zeros, reciprocals, approximate functions and
reassociation (vectorised neighbour sums), but **no `contract`** (fused multiply–add).

With `contract`, the code that a process compiles and runs and the object code that Numba
writes to its cache for the same function fused multiply–adds differently: a run that
compiled its kernels (empty cache, or edited sources) and a run that loaded them from the
cache parted at round-off (the 12 µm quickstart at step 3506, in one particle's correction
matrix) and then diverged, so the same config gave one of two histories depending on the
state of the cache. Without `contract` both are bit-identical (docs/engine.md "Blocks,
health, determinism, checkpoints", "Reproducibility across the compile cache").
"""

FASTMATH = {"nsz", "arcp", "afn", "reassoc"}
