"""Generator of the unrolled fast-path kernels in ``_fast_kernels.py``.

The compiled fast path (:mod:`wheelchair_ros.model.fast`) solves Eq. 6.30 with loops over the
coordinates; for the small systems of this project that is dominated by loop overhead. This
module writes the same algorithm (Cholesky of M, forward/back substitution, Schur complement for
the multipliers) as straight-line code for each common structure (number of coordinates s and
the kinds of the constraint rows), so the compiler sees scalars only. The output is committed so
numba can cache it; a test checks it is current. Regenerate with
``python -m wheelchair_ros.model.fastgen``.
"""

from __future__ import annotations

import pathlib
from typing import Callable

from wheelchair_ros.model.constraints import COS, LINEAR, SIN

HEADER = 5
# (s, row kinds): the arm / trunk systems, free or with a joint lock, a fixed hub, or both.
STRUCTURES = tuple((s, kinds) for s in (2, 3, 4)
                   for kinds in ((), (LINEAR,), (COS, SIN), (COS, SIN, LINEAR)))
OUTPUT = pathlib.Path(__file__).with_name("_fast_kernels.py")


def _minus(head: str, products: list[str]) -> str:
    """``head - p1 - p2 ...`` in parentheses."""
    return "(" + head + "".join(f" - {x}" for x in products) + ")"


def _emit_cholesky(emit: Callable[[str], None], n: int, matrix: str, factor: str,
                   reciprocal: str) -> None:
    """Straight-line lower Cholesky factor of the scalars ``{matrix}ij`` (j <= i) into
    ``{factor}ij``, keeping the reciprocal diagonal in ``{reciprocal}j``."""
    for j in range(n):
        pivot = _minus(f"{matrix}{j}{j}", [f"{factor}{j}{m} * {factor}{j}{m}" for m in range(j)])
        emit(f"    {reciprocal}{j} = 1.0 / math.sqrt{pivot}")
        for i in range(j + 1, n):
            emit(f"    {factor}{i}{j} = "
                 + _minus(f"{matrix}{i}{j}", [f"{factor}{i}{m} * {factor}{j}{m}" for m in range(j)])
                 + f" * {reciprocal}{j}")


def _emit_forward(emit: Callable[[str], None], n: int, factor: str, reciprocal: str, rhs: str,
                  out: str) -> None:
    """Straight-line forward substitution ``{out} = L^-1 {rhs}`` (factor of _emit_cholesky)."""
    for i in range(n):
        products = [f"{factor}{i}{m} * {out}{m}" for m in range(i)]
        emit(f"    {out}{i} = " + _minus(f"{rhs}{i}", products) + f" * {reciprocal}{i}")


def kernel_name(s: int, kinds: tuple[int, ...], form: str = "accel") -> str:
    return f"{form}_s{s}_" + ("".join("lcs"[k] for k in kinds) or "free")


def generate_kernel(s: int, kinds: tuple[int, ...], form: str = "accel") -> str:
    """Source of one ``@njit`` kernel for s coordinates and rows, in one of two forms with the
    same arithmetic:

    * ``accel``: ``(p, theta, omega, out)``, p the packed system, out = [Theta-ddot, Lambda];
    * ``rows``: ``(p, Y, dY, aux)``, the integrator's right-hand side (``fast.model_rhs``) for
      every row of a batch: p is [len(packed), packed, scratch] (the packed system from p[1]),
      Y[r] = [theta, omega], dY[r] = [omega, Theta-ddot], aux[:len(aux)] = Lambda of row 0.  It
      indexes the arrays it is given and makes no views of them: on this scale a view, or a call,
      costs as much as the kernel."""
    k = len(kinds)
    base = 1 if form == "rows" else 0
    oc = HEADER
    og, ob = oc + s * s, oc + s * s + s
    oa = ob + s * s + k

    def P(i: int) -> str:
        return f"p[{i + base}]"

    if form == "rows":
        theta, omega, omega_iw = (lambda i: f"Y[r, {i}]"), (lambda i: f"Y[r, {s + i}]"), f"Y[r, {s} + iw]"
        args = "p, Y, dY, aux"
    else:
        theta, omega, omega_iw = (lambda i: f"theta[{i}]"), (lambda i: f"omega[{i}]"), "omega[iw]"
        args = "p, theta, omega, out"
    lines = ["@njit(**_JIT)", f"def {kernel_name(s, kinds, form)}({args}):"]
    if form == "rows":
        lines.append("    for r in range(Y.shape[0]):")
        emit = lambda line: lines.append("    " + line)  # noqa: E731 (the row loop's body)
    else:
        emit = lines.append
    for i in range(s):
        emit(f"    c{i} = math.cos({theta(i)})")
        emit(f"    s{i} = math.sin({theta(i)})")
        emit(f"    w{i} = {omega(i)}")
        emit(f"    q{i} = w{i} * w{i}")
    if form == "rows":
        for i in range(s):
            emit(f"    dY[r, {i}] = w{i}")
    emit(f"    iw = int({P(3)})")
    emit("    rr = 0.0")
    emit("    if iw >= 0:")
    emit(f"        if {omega_iw} > 0.0:")
    emit(f"            rr = {P(2)}")
    emit(f"        elif {omega_iw} < 0.0:")
    emit(f"            rr = -{P(2)}")
    for i in range(s):
        terms = [f"-c{i} * {P(og + i)}"]
        terms += [f"{P(oc + i * s + j)} * (s{i} * c{j} - c{i} * s{j}) * q{j}"
                  for j in range(s) if j != i]
        terms += [f"{P(ob + i * s + j)} * w{j}" for j in range(s)]
        emit(f"    f{i} = " + " - ".join(terms))
        emit(f"    if iw == {i}:")
        emit(f"        f{i} -= rr")
    for i in range(s):
        for j in range(i + 1):
            trig = "" if i == j else f" * (c{i} * c{j} + s{i} * s{j})"
            emit(f"    m{i}{j} = {P(oc + i * s + j)}{trig}")
    _emit_cholesky(emit, s, matrix="m", factor="l", reciprocal="r")
    _emit_forward(emit, s, factor="l", reciprocal="r", rhs="f", out="z")
    for r, kind in enumerate(kinds):
        hterms = []
        for i in range(s):
            a = P(oa + r * s + i)
            if kind == LINEAR:
                jv = a
            elif kind == COS:
                jv = f"{a} * s{i}"
                hterms.append(f"{a} * c{i} * q{i}")
            else:
                jv = f"-{a} * c{i}"
                hterms.append(f"{a} * s{i} * q{i}")
            emit(f"    y{i}_{r} = " + _minus(jv, [f"l{i}{m} * y{m}_{r}" for m in range(i)])
                 + f" * r{i}")
        h = " + ".join(hterms) if hterms else "0.0"
        emit(f"    b{r} = -({h})" + "".join(f" - y{i}_{r} * z{i}" for i in range(s)))
        for q in range(r + 1):
            emit(f"    n{r}{q} = " + " + ".join(f"y{i}_{r} * y{i}_{q}" for i in range(s)))
    _emit_cholesky(emit, k, matrix="n", factor="g", reciprocal="t")
    _emit_forward(emit, k, factor="g", reciprocal="t", rhs="b", out="u")
    for i in reversed(range(k)):
        emit(f"    v{i} = " + _minus(f"u{i}", [f"g{m}{i} * v{m}" for m in range(i + 1, k)])
             + f" * t{i}")
        if form == "rows":
            emit(f"    if r == 0 and aux.shape[0] > {i}:")
            emit(f"        aux[{i}] = v{i}")
        else:
            emit(f"    out[{s + i}] = v{i}")
    for i in range(s):
        if k:
            emit(f"    z{i} += " + " + ".join(f"y{i}_{r} * v{r}" for r in range(k)))
    for i in reversed(range(s)):
        emit(f"    a{i} = " + _minus(f"z{i}", [f"l{m}{i} * a{m}" for m in range(i + 1, s)])
             + f" * r{i}")
        emit(f"    dY[r, {s + i}] = a{i}" if form == "rows" else f"    out[{i}] = a{i}")
    return "\n".join(lines) + "\n"


def generate_module() -> str:
    """The whole generated module: imports, one kernel per structure in each form, ``dispatch``
    (the ``accel`` form), ``rows_dispatch`` (the ``rows`` form) and one right-hand side of
    RHS_SIGNATURE per structure (``rhs_*``, listed in ``RHS``)."""
    parts = [
        '"""GENERATED by wheelchair_ros.model.fastgen; do not edit. Unrolled Eq. 6.30 kernels."""',
        "",
        "import math",
        "",
        "from numba import njit",
        "",
        "from wheelchair_ros.model._jit import JIT as _JIT",
        "",
    ]
    for form in ("accel", "rows"):
        for s, kinds in STRUCTURES:
            parts += ["", generate_kernel(s, kinds, form)]
    parts += ["", "@njit(**_JIT)", "def dispatch(code, p, theta, omega, out):",
              '    """Run the unrolled ``accel`` kernel number ``code`` (index into fastgen.STRUCTURES)."""']
    for code, (s, kinds) in enumerate(STRUCTURES):
        word = "if" if code == 0 else "elif"
        parts += [f"    {word} code == {code}:",
                  f"        {kernel_name(s, kinds)}(p, theta, omega, out)"]
    parts += ["", "", "@njit(**_JIT)", "def rows_dispatch(code, p, Y, dY, aux):",
              '    """Run the unrolled ``rows`` kernel number ``code`` (index into fastgen.STRUCTURES)."""']
    for code, (s, kinds) in enumerate(STRUCTURES):
        word = "if" if code == 0 else "elif"
        parts += [f"    {word} code == {code}:",
                  f"        {kernel_name(s, kinds, 'rows')}(p, Y, dY, aux)"]
    for s, kinds in STRUCTURES:
        parts += ["", "", f"def {kernel_name(s, kinds, 'rhs')}(t, Y, p, out, aux):",
                  f'    """The integrator\'s right-hand side (RHS_SIGNATURE) of this structure alone: '
                  f'{kernel_name(s, kinds, "rows")}."""',
                  f"    {kernel_name(s, kinds, 'rows')}(p, Y, out, aux)"]
    names = [kernel_name(s, kinds, "rhs") for s, kinds in STRUCTURES]
    parts += ["", "", "RHS = ("] + ["    " + ", ".join(names[i:i + 4]) + "," for i in range(0, len(names), 4)] + [
        ")", '"""The right-hand sides above in the order of fastgen.STRUCTURES (plain functions:',
        'fast.system_rhs compiles each as a cfunc)."""']
    return "\n".join(parts) + "\n"


def main() -> None:
    """Write the generated module (its callers' cached code goes stale with it: see :mod:`._jit`)."""
    OUTPUT.write_text(generate_module(), encoding="utf-8")
    print(f"wrote {OUTPUT}")


if __name__ == "__main__":
    main()
