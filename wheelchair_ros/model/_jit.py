"""Shared numba options of the fast path.

No ZeroDivisionError checks (numpy error model); allow FMA contraction and reassociation, but
keep exact sin/cos/sqrt and NaN semantics (no 'afn', 'nnan', 'ninf'). ``cache=True`` stores the
compiled code next to the sources.
"""

JIT = dict(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
