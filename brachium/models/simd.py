"""A batched kernel that evaluates N rows of a CasADi SX function with vector instructions.

CasADi writes an SX function as straight-line scalar C (``a012=(a008*a012);``,
``a015=pow(a015,a016);``). :func:`batch_source` rewrites that body so that every ``aNNN`` is a
GCC/Clang vector of ``W`` doubles (``vector_size``), one lane per row, at the widest ``W`` this
CPU runs (:func:`host_width`): 2 (SSE2, the x86-64 baseline), 4 (``target("avx2")``) or 8
(``target("avx512f")``). One width, not all three, because the compile time grows with the
body (a compliant model with 32 unrolled substeps is megabytes of C). The width is part of the
source, hence of the cache key, so a cache shared by different CPUs holds one entry per kind;
the entry point still checks ``__builtin_cpu_supports`` and runs the scalar code if the CPU
lacks the instructions.

- ``+ - * /`` and negation are the vector operators (IEEE, no reassociation, no contraction:
  the flags carry ``-ffp-contract=off``), bit-identical to the scalar code lane by lane.
- ``exp log pow sin cos`` (and, from glibc 2.35, ``tan atan atan2 tanh ...``) call glibc's vector
  math library libmvec by the vector-ABI names (``_ZGVdN4v_exp``, ``_ZGVdN4vv_pow``, ...), whose
  results differ from the scalar libm's by at most a few units in the last place.
- comparisons, ``!``, ``&&``, ``||``, ``c ? x : 0``, ``fmax``, ``fmin``, ``fabs`` are bit masks
  (no branches), with C's NaN semantics (``fmax(NaN, y) = y``).
- any other function (``sqrt``, ``floor``, CasADi's helpers, ...) is called lane by lane: the
  scalar result, exactly.

Rows are the C-order rows of ``(N, n)`` arrays, the layout ``CompiledModel.step_batch`` takes; a
parameter input may have row stride 0 (one vector shared by every row). The tail of a batch
whose N is not a multiple of W repeats its last row in the unused lanes and stores only the
valid ones. The entry point takes a row range ``[begin, end)`` so that threads can share one
call's arrays.

Only x86-64 with glibc is supported; elsewhere :func:`batch_source` returns None and the
caller keeps CasADi's serial ``map``.
"""

from __future__ import annotations

import platform
import re

import casadi as ca

__all__ = ["SIMD_FLAGS", "batch_source", "host_width", "supported"]

#: Extra compiler flags of the SIMD library (no ``-ffast-math``: no reassociation, no
#: finite-math assumptions; ``-fno-math-errno`` only lets libm calls be treated as pure).
SIMD_FLAGS = ("-fno-math-errno", "-ffp-contract=off")
_LIBMVEC_1 = ("exp", "log", "sin", "cos")
_LIBMVEC_2 = ("pow",)
_LIBMVEC_1_235 = ("tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "asinh", "acosh",
                  "atanh", "exp2", "exp10", "expm1", "log2", "log10", "log1p", "cbrt", "erf",
                  "erfc")
_LIBMVEC_2_235 = ("atan2", "hypot")
_WIDTHS = ((2, "b", None), (4, "d", "avx2"), (8, "e", "avx512f"))
_ID = r"a\d+"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_OPERATORS = ("+", "-", "*", "/", "<", "<=", "==", "!=")


def _operand(token: str) -> str:
    """A variable as it is, a literal as a broadcast vector, an operator as it is."""
    if re.fullmatch(_ID, token) or token in _OPERATORS:
        return token
    return f"BK_C({token})"


def supported() -> bool:
    """Whether this platform has the vector ABI and libmvec (x86-64 Linux with glibc)."""
    libc, _ = platform.libc_ver()
    return platform.machine() in ("x86_64", "AMD64") and libc == "glibc" \
        and platform.system() == "Linux"


def host_width() -> int:
    """The widest vector this CPU runs: 8 (AVX-512F), 4 (AVX2) or 2 (SSE2), from
    ``/proc/cpuinfo``."""
    try:
        with open("/proc/cpuinfo") as fh:
            flags = next((line.split(":", 1)[1].split() for line in fh
                          if line.startswith("flags")), [])
    except OSError:
        flags = []
    if "avx512f" in flags:
        return 8
    if "avx2" in flags:
        return 4
    return 2


def _libmvec() -> tuple[set[str], set[str]]:
    """The one- and two-argument functions libmvec provides on this glibc."""
    _, version = platform.libc_ver()
    try:
        major, minor = (int(v) for v in version.split(".")[:2])
    except ValueError:
        major, minor = 0, 0
    one, two = set(_LIBMVEC_1), set(_LIBMVEC_2)
    if (major, minor) >= (2, 35):
        one |= set(_LIBMVEC_1_235)
        two |= set(_LIBMVEC_2_235)
    return one, two


class _UnsupportedError(Exception):
    """A construct of the generated code this translator does not know."""


def _body(source: str) -> tuple[list[str], list[str]]:
    """The variable names and statements of the first generated function ``casadi_f0``."""
    m = re.search(r"static int casadi_f0\([^)]*\) \{\n(.*?)\n  return 0;\n\}", source, re.S)
    if m is None:
        raise _UnsupportedError("no casadi_f0")
    names: list[str] = []
    statements: list[str] = []
    for line in m.group(1).split("\n"):
        line = line.strip()
        if line.startswith("casadi_real "):
            names += [n.strip() for n in line[len("casadi_real "):].rstrip(";").split(",")]
        elif line:
            statements.append(line)
    return names, statements


def _translate(stmt: str, one: set[str], two: set[str]) -> str:
    """One statement of the scalar body as a statement on vectors (macros defined per W)."""
    m = re.fullmatch(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=(a\d+);", stmt)
    if m:
        return f"BK_ST({m[1]}, {m[2]}, {m[3]});"
    m = re.fullmatch(r"(a\d+)=(.*);", stmt)
    if m is None:
        raise _UnsupportedError(stmt)
    lhs, rhs = m[1], m[2]
    a = rf"({_ID}|{_NUM})"
    mm = re.fullmatch(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0", rhs)
    if mm:
        return f"{lhs}=BK_LD({mm[1]}, {mm[2]});"
    patterns: list[tuple[str, str]] = [
        (a, "{0}"),
        (rf"\({a}([-+*/]){a}\)", "({0}{1}{2})"),
        (rf"\(-{a}\)", "(-{0})"),
        (rf"\({a}(<|<=|==|!=){a}\)", "BK_B2D({0}{1}{2})"),
        (rf"\(!{a}\)", "BK_B2D({0}==BK_Z)"),
        (rf"\({a}&&{a}\)", "BK_B2D(({0}!=BK_Z)&({1}!=BK_Z))"),
        (rf"\({a}\|\|{a}\)", "BK_B2D(({0}!=BK_Z)|({1}!=BK_Z))"),
        (rf"\({a}\?{a}:0\)", "BK_IFZ({0}, {1})"),
        (rf"casadi_sq\({a}\)", "({0}*{0})"),
        (rf"(?:casadi_)?fabs\({a}\)", "BK_ABS({0})"),
        (rf"(?:casadi_)?fmax\({a},{a}\)", "BK_FMAX({0}, {1})"),
        (rf"(?:casadi_)?fmin\({a},{a}\)", "BK_FMIN({0}, {1})"),
    ]
    for pattern, template in patterns:
        mm = re.fullmatch(pattern, rhs)
        if mm:
            return f"{lhs}={template.format(*(_operand(g) for g in mm.groups()))};"
    mm = re.fullmatch(rf"(\w+)\({a}\)", rhs)
    if mm:
        fn, x = mm[1], _operand(mm[2])
        return f"{lhs}=BK_V1({fn}, {x});" if fn in one else f"{lhs}=BK_L1({fn}, {x});"
    mm = re.fullmatch(rf"(\w+)\({a},{a}\)", rhs)
    if mm:
        fn, x, y = mm[1], _operand(mm[2]), _operand(mm[3])
        return f"{lhs}=BK_V2({fn}, {x}, {y});" if fn in two else f"{lhs}=BK_L2({fn}, {x}, {y});"
    raise _UnsupportedError(stmt)


def _macros(width: int) -> str:
    lanes = range(width)
    ld = ", ".join(f"in[i][rw[{k}]*s[i]+j]" for k in lanes)
    return f"""
#define BK_C(c) ((bk_vd{width}){{{", ".join(["c"] * width)}}})
#define BK_Z BK_C(0.0)
#define BK_LD(i, j) ((bk_vd{width}){{{ld}}})
#define BK_ST(i, j, v) do {{ if (out[i]) for (int l_ = 0; l_ < nv; ++l_) \\
    out[i][rw[l_]*t[i]+j] = (v)[l_]; }} while (0)
#define BK_B2D(m) ((bk_vd{width})((bk_vl{width})(m) & (bk_vl{width})BK_C(1.0)))
#define BK_IFZ(c, x) ((bk_vd{width})((bk_vl{width})((c)!=BK_Z) & (bk_vl{width})(x)))
#define BK_ABS(x) ((bk_vd{width})((bk_vl{width})(x) & \\
    ((bk_vl{width}){{{", ".join(["0x7fffffffffffffffLL"] * width)}}})))
#define BK_SEL(m, x, y) ((bk_vd{width})(((bk_vl{width})(m) & (bk_vl{width})(x)) | \\
    (~(bk_vl{width})(m) & (bk_vl{width})(y))))
#define BK_FMAX(x, y) BK_SEL(((x)>=(y)) | ((y)!=(y)), x, y)
#define BK_FMIN(x, y) BK_SEL(((x)<=(y)) | ((y)!=(y)), x, y)
#define BK_L1(f, x) ({{ bk_vd{width} r_; for (int l_ = 0; l_ < {width}; ++l_) \\
    r_[l_] = f((x)[l_]); r_; }})
#define BK_L2(f, x, y) ({{ bk_vd{width} r_; for (int l_ = 0; l_ < {width}; ++l_) \\
    r_[l_] = f((x)[l_], (y)[l_]); r_; }})
"""


_UNDEF = " ".join(f"\n#undef BK_{n}" for n in ("C", "Z", "LD", "ST", "B2D", "IFZ", "ABS", "SEL",
                                                "FMAX", "FMIN", "L1", "L2", "V1", "V2"))


def batch_source(fn: ca.Function, name: str) -> str | None:
    """C source of ``int <name>(in, s, out, t, begin, end, width)`` evaluating ``fn`` on rows.

    Arguments of the generated function: ``const double** in`` (one pointer per input),
    ``const long long* s`` (row strides of the inputs, in doubles; 0 = shared),
    ``double** out`` (one pointer per output, NULL to skip), ``const long long* t`` (row
    strides of the outputs), rows ``[begin, end)``, and ``width`` (1 = the plain scalar function,
    row by row; 0 = the compiled vector width, or the scalar function below 4 rows; any other
    value = the compiled vector width). Returns the width used. A second symbol
    ``<name>_width()`` returns the vector width (1 if this CPU cannot run it).

    Returns None if the platform is not supported or the function's code uses a construct the
    translator does not know (the caller then keeps CasADi's serial map).
    """
    if not supported():
        return None
    cg = ca.CodeGenerator("brachium_gen", {"with_header": False})
    cg.add(fn)
    source = cg.dump()
    one, two = _libmvec()
    try:
        names, statements = _body(source)
        body = [_translate(s, one, two) for s in statements]
    except _UnsupportedError:
        return None
    n_in, n_out = fn.n_in(), fn.n_out()
    best = host_width()
    parts = [source, "\n/* ---- brachium SIMD batch kernel ---- */\n"]
    for width, isa, target in [w for w in _WIDTHS if w[0] == best]:
        attr = f'__attribute__((target("{target}")))' if target else ""
        parts.append(f"typedef double bk_vd{width} __attribute__((vector_size({8 * width})));\n"
                     f"typedef long long bk_vl{width} __attribute__((vector_size({8 * width})));\n")
        for fname in sorted(one):
            parts.append(f"extern bk_vd{width} _ZGV{isa}N{width}v_{fname}(bk_vd{width}) {attr};\n")
        for fname in sorted(two):
            parts.append(f"extern bk_vd{width} _ZGV{isa}N{width}vv_{fname}(bk_vd{width}, "
                         f"bk_vd{width}) {attr};\n")
        parts.append(_macros(width))
        parts.append(f"#define BK_V1(f, x) _ZGV{isa}N{width}v_##f(x)\n"
                     f"#define BK_V2(f, x, y) _ZGV{isa}N{width}vv_##f(x, y)\n")
        decl = "\n".join(f"  bk_vd{width} {', '.join(names[i:i + 8])};"
                         for i in range(0, len(names), 8))
        stmts = "\n".join("    " + b for b in body)
        parts.append(f"""
static {attr} void bk_rows{width}(const double** in, const long long* s, double** out,
    const long long* t, long long begin, long long end) {{
{decl}
  for (long long k = begin; k < end; k += {width}) {{
    int nv = end - k < {width} ? (int)(end - k) : {width};
    long long rw[{width}];
    for (int l_ = 0; l_ < {width}; ++l_) rw[l_] = k + (l_ < nv ? l_ : nv - 1);
{stmts}
  }}
}}
{_UNDEF}
""")
    support = {8: '__builtin_cpu_supports("avx512f")', 4: '__builtin_cpu_supports("avx2")',
               2: "1"}[best]
    args = ", ".join(f"in[{i}] ? in[{i}] + r*s[{i}] : 0" for i in range(n_in))
    res = ", ".join(f"out[{i}] ? out[{i}] + r*t[{i}] : 0" for i in range(n_out))
    parts.append(f"""
static int bk_best(void) {{  /* the compiled width if this CPU runs it, else scalar */
  __builtin_cpu_init();
  return {support} ? {best} : 1;
}}

CASADI_SYMBOL_EXPORT int {name}_width(void) {{ return bk_best(); }}

CASADI_SYMBOL_EXPORT int {name}(const double** in, const long long* s, double** out,
    const long long* t, long long begin, long long end, int width) {{
  /* below 4 rows a vector of mostly idle lanes costs more than the scalar code */
  if (width != 1) width = end - begin < 4 && width == 0 ? 1 : bk_best();
  if (width == 1) {{
    for (long long r = begin; r < end; ++r) {{
      const casadi_real* a[{max(n_in, 1)}] = {{{args}}};
      casadi_real* o[{max(n_out, 1)}] = {{{res}}};
      casadi_f0(a, o, 0, 0, 0);
    }}
  }} else {{
    width = {best};
    bk_rows{best}(in, s, out, t, begin, end);
  }}
  return width;
}}
""")
    return "".join(parts)
