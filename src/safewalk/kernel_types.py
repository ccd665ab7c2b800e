"""Numba argument types of the compiled entry points, in one place.

Kernels that the control tick or the runner call carry explicit signatures built from these,
so that they compile (or load from numba's cache) at import and no episode ever pays for a
compilation. An entry point declares every layout it is called with: with explicit signatures
numba compiles nothing else, and a call with another layout fails loudly instead of compiling
inside a timed run.
"""

from __future__ import annotations

from numba import types as nt

#: float64 vector, C-contiguous.
F1 = nt.float64[::1]
#: float64 matrix, C-contiguous.
F2 = nt.float64[:, ::1]
#: float64 3-d array, C-contiguous (a stack of matrices, one per leg).
F3 = nt.float64[:, :, ::1]
#: float64 matrix, any layout (a strided view such as MuJoCo's per-contact frames).
F2_ANY = nt.float64[:, :]
#: Read-only float64 vector, C-contiguous (arrays whose write flag the caller cleared).
F1_RO = nt.Array(nt.float64, 1, "C", readonly=True)
#: Read-only float64 matrix, C-contiguous.
F2_RO = nt.Array(nt.float64, 2, "C", readonly=True)
#: int64 vector, C-contiguous (index arrays).
I1 = nt.int64[::1]
#: int64 matrix, C-contiguous.
I2 = nt.int64[:, ::1]
#: int32 vector, any layout (MuJoCo's own index fields, such as a contact's geoms).
I1_32_ANY = nt.int32[:]
#: bool vector, C-contiguous.
B1 = nt.boolean[::1]
#: Scalars.
F8 = nt.float64
I8 = nt.int64
BOOL = nt.boolean
