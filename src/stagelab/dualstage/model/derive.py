"""Symbolic derivation of the [Pechgraber2025] dual-stage model (SymPy).

This module is the *only* place where SymPy is used for the dual-stage
platform. It is never imported by :mod:`stagelab.dualstage` or by the hot
path; it derives the equations of motion once and writes the plain-Python
numeric code :mod:`stagelab.dualstage.model._generated`, which is committed.

Regenerate (and check that the committed file is current) with::

    python -m stagelab.dualstage.model.derive            # rewrite _generated.py
    python -m stagelab.dualstage.model.derive --check    # exit 1 if it differs
    python -m stagelab.dualstage.model.derive --out /tmp/gen.py

The generated file ends in a stamp line (:data:`STAMP`): the sha256 of this
generator's source and of the code above the line. :func:`stamp_problems`
checks both without SymPy's derivation (a hand edit of the generated file or
a change of the generator since it was run), in a fraction of a second;
``--check`` regenerates and compares the whole text.

Derivation ([Pechgraber2025] Eqs. (1)-(21)), generalised coordinates
q = [y1, yc1, y2, yc2, theta] (Eq. (2)):

- platform pose, Eq. (5): R = Rx(theta) Rz(psi), psi = (y1 - y2)/B,
  d = [0, (y1 + y2)/2, 0]; carts at [+-B/2, yc_i, 0] (Eq. (6));
- kinetic energy, Eqs. (7)-(12): T = m_p/2 |r_g'|^2 + 1/2 w^T R J R^T w
  + m_c/2 (yc1'^2 + yc2'^2), w from Gamma{R' R^T} (Eq. (9));
- potential, Eq. (13) with the "/R" read as "/B" (docs/errata.md):
  U = m_p g z_g^0 + k1/2 (y1-yc1)^2 + k1/2 (y2-yc2)^2 + k2 psi^2 + k3 theta^2;
- damping, Eq. (20) (constant matrix D_full, f_d = -D_full q');
- inputs, Eqs. (15)-(17): the actuator forces F_a, F_b, F_c act along world y
  at the body points of Eq. (16); the cart friction F_r1, F_r2 acts on the
  *carts* (coordinates yc1, yc2), not on the platform points that Eq. (17)
  read literally gives (see docs/errata.md).

The Euler-Lagrange equations give Eq. (21),
M(q) q'' + C(q, q') q' + N(q, q') = W(q) f,  N = dU/dq + D_full q'.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import re
import sys
from pathlib import Path

import sympy as sp
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

#: Order of the parameter vector used by the generated code (SI units).
PARAM_NAMES = (
    "a", "b", "c", "d", "B",
    "m_p", "x_g", "y_g", "z_g", "J_xx", "J_yy", "J_zz",
    "m_c", "k1", "k2", "k3", "d1", "d2", "d3", "g",
)

COORD_NAMES = ("y1", "yc1", "y2", "yc2", "theta")
INPUT_NAMES = ("F_a", "F_b", "F_c", "F_r1", "F_r2")

GENERATED = Path(__file__).with_name("_generated.py")

#: Last line of the generated file: digests of the generator's source and of the code above the line.
STAMP = "# stamp: generator sha256 {generator}, code sha256 {code}"
_STAMP_RE = re.compile(r"^# stamp: generator sha256 (?P<generator>[0-9a-f]{64}), code sha256 (?P<code>[0-9a-f]{64})\n\Z",
                       re.M)


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def generator_source() -> str:
    """The text of this module: with the SymPy version (in the header), everything the generated code depends on."""
    return Path(__file__).read_text(encoding="utf-8")


def stamped(code: str) -> str:
    """``code`` (the generated text) followed by its :data:`STAMP` line."""
    return code + STAMP.format(generator=_sha256(generator_source()), code=_sha256(code)) + "\n"


def stamp_problems(text: str, generator: str | None = None) -> list[str]:
    """What tells that a generated file is not the current generator's output, from its stamp alone.

    Parameters
    ----------
    text : str
        The generated file's text (``_generated.py``).
    generator : str, optional
        The generator's source; default :func:`generator_source`.

    Returns
    -------
    list of str
        Empty when the stamp is there, the code above it is unchanged and the
        generator is the one that wrote it; otherwise one sentence per problem.
    """
    m = _STAMP_RE.search(text)
    if m is None:
        return ["no stamp line at the end (expected '# stamp: generator sha256 ..., code sha256 ...')"]
    problems = []
    if _sha256(text[: m.start()]) != m["code"]:
        problems.append("the code differs from what the generator wrote (edited by hand?)")
    if _sha256(generator_source() if generator is None else generator) != m["generator"]:
        problems.append("the generator changed since the code was generated")
    return problems


def symbols():
    """Return (params dict, q, qd) SymPy symbols."""
    p = {n: sp.Symbol(n, real=True) for n in PARAM_NAMES}
    q = sp.Matrix(sp.symbols("y1 yc1 y2 yc2 theta", real=True))
    qd = sp.Matrix(sp.symbols("y1d yc1d y2d yc2d thetad", real=True))
    return p, q, qd


def _rot_x(t):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(t), -sp.sin(t)], [0, sp.sin(t), sp.cos(t)]])


def _rot_z(t):
    return sp.Matrix([[sp.cos(t), -sp.sin(t), 0], [sp.sin(t), sp.cos(t), 0], [0, 0, 1]])


def platform_pose(p, q):
    """[Pechgraber2025] Eq. (5): rotation R_0^p and displacement d_0^p."""
    y1, _, y2, _, th = q
    psi = (y1 - y2) / p["B"]
    R = _rot_x(th) * _rot_z(psi)
    d = sp.Matrix([0, (y1 + y2) / 2, 0])
    return R, d


def body_points(p):
    """[Pechgraber2025] Eq. (16): attack points of F_a, F_b, F_c (body frame)."""
    a, b, c, d = p["a"], p["b"], p["c"], p["d"]
    return {
        "F_a": sp.Matrix([a / 2, -d, c]),
        "F_b": sp.Matrix([0, -d, b + c]),
        "F_c": sp.Matrix([-a / 2, -d, c]),
    }


def derive():
    """Derive the nonlinear model of [Pechgraber2025] Eq. (21).

    Returns
    -------
    dict
        SymPy objects: ``M`` (5x5), ``c`` (C(q,q')q', 5), ``dU`` (dU/dq, 5),
        ``D`` (5x5 damping of Eq. (20)), ``W`` (5x5), ``T``, ``U`` and the
        symbols ``p``, ``q``, ``qd``.
    """
    p, q, qd = symbols()
    y1, yc1, y2, yc2, th = q
    B = p["B"]
    R, dvec = platform_pose(p, q)
    rg_b = sp.Matrix([p["x_g"], p["y_g"], p["z_g"]])
    rg = dvec + R * rg_b
    vg = rg.jacobian(q) * qd                                   # Eq. (7)
    Rdot = sum((R.diff(qk) * qdk for qk, qdk in zip(q, qd)), sp.zeros(3, 3))
    S = (Rdot * R.T).applyfunc(sp.trigsimp)                    # Eq. (9)
    omega = sp.Matrix([S[2, 1], S[0, 2], S[1, 0]])             # Gamma{.}, Eq. (8)
    Jb = sp.diag(p["J_xx"], p["J_yy"], p["J_zz"])
    J0 = R * Jb * R.T                                          # Eq. (12)
    T = (p["m_p"] * (vg.T * vg)[0] + (omega.T * J0 * omega)[0]) / 2 \
        + p["m_c"] * (qd[1] ** 2 + qd[3] ** 2) / 2              # Eqs. (10)-(11)
    M = sp.hessian(T, qd).applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
    T = sp.expand((qd.T * M * qd)[0] / 2)
    psi = (y1 - y2) / B
    U = p["m_p"] * p["g"] * rg[2] \
        + p["k1"] * (y1 - yc1) ** 2 / 2 + p["k1"] * (y2 - yc2) ** 2 / 2 \
        + p["k2"] * psi ** 2 + p["k3"] * th ** 2               # Eq. (13), "/R" -> "/B"
    dU = sp.Matrix([sp.diff(U, qk) for qk in q]).applyfunc(sp.simplify)
    Mqd = M * qd
    c = Mqd.jacobian(q) * qd - sp.Matrix([sp.diff((qd.T * Mqd)[0], qk) for qk in q]) / 2
    c = c.applyfunc(lambda e: sp.factor_terms(sp.expand(e)))
    d1, d2, d3 = p["d1"], p["d2"], p["d3"]
    e = 4 * d2 / B ** 2                                        # Eq. (19) as printed
    D = sp.Matrix([
        [d1 + e, -d1, -e, 0, 0],
        [-d1, d1, 0, 0, 0],
        [-e, 0, d1 + e, -d1, 0],
        [0, 0, -d1, d1, 0],
        [0, 0, 0, 0, d3],
    ])                                                         # Eq. (20): f_d = -D q'
    W = sp.zeros(5, 5)
    for j, r in enumerate(body_points(p).values()):            # Eqs. (15)-(17)
        yj = (dvec + R * r)[1]
        W[:, j] = sp.Matrix([sp.simplify(sp.diff(yj, qk)) for qk in q])
    W[1, 3] = -1                                               # friction on cart 1 (Eq. (15) sign)
    W[3, 4] = -1                                               # friction on cart 2
    return {"M": M, "c": c, "dU": dU, "D": D, "W": W, "T": T, "U": U, "p": p, "q": q, "qd": qd}


def linearise(model):
    """Linearise Eq. (21) at rest, q = 0, q' = 0, f = 0 ([Pechgraber2025] Sec. 3.3).

    Returns the 5-coordinate ``M0, D, K, W0`` and the reduced stiction and
    sliding models (Eqs. (23)-(25)), all derived from the nonlinear model:
    stiction keeps (y1, y2, theta) with the carts fixed; sliding substitutes
    yc_i = y_i (q = G q_r, M_r = G^T M G, ...) and adds the viscous cart
    friction r_v; ``cart`` (0 or 1) switches the cart mass in the sliding model.
    """
    q = model["q"]
    zero = {qk: 0 for qk in q}
    M0 = model["M"].subs(zero).applyfunc(sp.simplify)
    K = model["dU"].jacobian(q).subs(zero).applyfunc(sp.simplify)
    W0 = model["W"].subs(zero).applyfunc(sp.simplify)
    D = model["D"]
    idx = [0, 2, 4]
    st = {
        "M": M0.extract(idx, idx), "D": D.extract(idx, idx),
        "K": K.extract(idx, idx), "W": W0.extract(idx, [0, 1, 2]),
    }
    r_v, cart = sp.symbols("r_v cart", real=True)
    G = sp.Matrix([[1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 0, 1]])
    m_c = model["p"]["m_c"]
    M0c = M0.subs(m_c, cart * m_c)
    # viscous cart friction F_ri = r_v yc_i' enters through W's friction columns -e_yci
    Dfric = sp.zeros(5, 5)
    Dfric[1, 1] = r_v
    Dfric[3, 3] = r_v
    sl = {
        "M": (G.T * M0c * G).applyfunc(sp.simplify),
        "D": (G.T * (D + Dfric) * G).applyfunc(sp.simplify),
        "K": (G.T * K * G).applyfunc(sp.simplify),
        "W": (G.T * W0.extract(list(range(5)), [0, 1, 2])).applyfunc(sp.simplify),
    }
    return {"full": {"M": M0, "D": D, "K": K, "W": W0}, "stiction": st, "sliding": sl,
            "r_v": r_v, "cart": cart}


# ---------------------------------------------------------------- code gen
class _Printer(PythonCodePrinter):
    """Plain ``math``-module Python; squares written as products.

    ``x**2`` is printed ``(x*x)`` and ``x**(-2)`` ``(1/(x*x))``: the same
    operations, in the same order, as numba's integer power, without numba
    compiling its power routine for the kernels.
    """

    def _print_Pow(self, expr, rational=False):
        if expr.exp.is_Integer and abs(int(expr.exp)) == 2:
            base = self.parenthesize(expr.base, PRECEDENCE["Pow"])
            return f"({base}*{base})" if expr.exp > 0 else f"(1/({base}*{base}))"
        return super()._print_Pow(expr, rational=rational)


def _emit(name, args, doc, outputs, p, extra_syms=(), scalar=False):
    """Emit one function filling ``out`` arrays (or returning a scalar)."""
    printer = _Printer({"fully_qualified_modules": True, "standard": "python3"})
    flat = [expr for _, _, expr in outputs]
    used = set().union(*(e.free_symbols for e in flat)) if flat else set()
    repl, reduced = sp.cse(flat, symbols=sp.numbered_symbols("x"), optimizations="basic")
    lines = [f"def {name}({', '.join(args)}):", f'    """{doc}"""']
    pindex = {n: i for i, n in enumerate(PARAM_NAMES)}
    for n in PARAM_NAMES:
        if p[n] in used:
            lines.append(f"    {n} = p[{pindex[n]}]")
    for s, src in extra_syms:
        if s in used:
            lines.append(f"    {s.name} = {src}")
    for s, e in repl:
        lines.append(f"    {s} = {printer.doprint(e)}")
    for (_, target, _), e in zip(outputs, reduced):
        if scalar:
            lines.append(f"    return {printer.doprint(e)}")
        else:
            lines.append(f"    {target} = {printer.doprint(e)}")
    if not scalar:
        outs = []
        for _, target, _ in outputs:
            base = target.split("[")[0]
            if base not in outs:
                outs.append(base)
        lines.append(f"    return {', '.join(outs)}")
    return "\n".join(lines) + "\n"


def _matrix_outputs(Mat, target):
    out = []
    rows, cols = Mat.shape
    for i in range(rows):
        for j in range(cols):
            e = Mat[i, j]
            if cols == 1:
                out.append(("v", f"{target}[{i}]", e))
            else:
                out.append(("m", f"{target}[{i}, {j}]", e))
    return out


def generate_source() -> str:
    """Derive the model and return the text of ``_generated.py``."""
    model = derive()
    lin = linearise(model)
    p, q, qd = model["p"], model["q"], model["qd"]
    qsyms = [(s, f"q[{i}]") for i, s in enumerate(q)]
    qdsyms = [(s, f"qd[{i}]") for i, s in enumerate(qd)]
    r_v, cart = lin["r_v"], lin["cart"]
    parts = [
        '"""Numeric code of the [Pechgraber2025] dual-stage model, generated by',
        "``python -m stagelab.dualstage.model.derive`` (SymPy " + sp.__version__ + "). Do not edit.",
        "",
        "Plain Python on float (or complex) scalars and preallocated numpy arrays:",
        "every function can be compiled with ``numba.njit`` as it is. The argument",
        "``p`` is the parameter vector in the order of ``PARAM_NAMES`` (SI units);",
        "``q = [y1, yc1, y2, yc2, theta]`` [m, m, m, m, rad], ``qd`` its rate.",
        'Functions fill every entry of their ``out`` arrays and return them."""',
        "",
        "import math",
        "",
        f"PARAM_NAMES = {PARAM_NAMES!r}",
        f"COORD_NAMES = {COORD_NAMES!r}",
        f"INPUT_NAMES = {INPUT_NAMES!r}",
        "",
    ]

    funcs = [
        ("mass_matrix", ["p", "q", "out"],
         "[Pechgraber2025] Eq. (21): mass matrix M(q) (5x5) [kg, kg m, kg m^2].",
         _matrix_outputs(model["M"], "out"), qsyms),
        ("coriolis_vector", ["p", "q", "qd", "out"],
         "[Pechgraber2025] Eq. (21): Coriolis/centrifugal forces C(q, q') q' (5) [N, N m].",
         _matrix_outputs(model["c"], "out"), qsyms + qdsyms),
        ("potential_gradient", ["p", "q", "out"],
         "[Pechgraber2025] Eqs. (13), (21): dU/dq, gravity and flexure forces (5) [N, N m].",
         _matrix_outputs(model["dU"], "out"), qsyms),
        ("damping_matrix", ["p", "out"],
         "[Pechgraber2025] Eq. (20): flexure damping D_full (5x5), f_d = -D_full q'.",
         _matrix_outputs(model["D"], "out"), ()),
        ("input_matrix", ["p", "q", "out"],
         "[Pechgraber2025] Eqs. (17), (21): W(q) (5x5) for f = [F_a, F_b, F_c, F_r1, F_r2]; "
         "friction acts on the carts.",
         _matrix_outputs(model["W"], "out"), qsyms),
        ("linear_full", ["p", "M", "D", "K", "W"],
         "Eq. (21) linearised at q = 0: 5-coordinate M, D, K (5x5) and W (5x5).",
         (_matrix_outputs(lin["full"]["M"], "M") + _matrix_outputs(lin["full"]["D"], "D")
            + _matrix_outputs(lin["full"]["K"], "K") + _matrix_outputs(lin["full"]["W"], "W")), ()),
        ("linear_stiction", ["p", "M", "D", "K", "W"],
         "[Pechgraber2025] Eqs. (23)-(25), stiction regime (carts fixed), derived: 3x3 M, D, K, W.",
         (_matrix_outputs(lin["stiction"]["M"], "M") + _matrix_outputs(lin["stiction"]["D"], "D")
            + _matrix_outputs(lin["stiction"]["K"], "K") + _matrix_outputs(lin["stiction"]["W"], "W")), ()),
        ("linear_sliding", ["p", "r_v", "cart", "M", "D", "K", "W"],
         "[Pechgraber2025] Eqs. (23)-(25), sliding regime (yc = y), derived: 3x3 M, D, K, W; "
         "r_v viscous cart friction [N s/m], cart = 1.0 to include the cart mass, 0.0 as the paper.",
         (_matrix_outputs(lin["sliding"]["M"], "M") + _matrix_outputs(lin["sliding"]["D"], "D")
            + _matrix_outputs(lin["sliding"]["K"], "K") + _matrix_outputs(lin["sliding"]["W"], "W")), ()),
    ]
    for name, args, doc, outputs, extra in funcs:
        if name == "linear_sliding":
            extra = ()
        parts.append("")
        parts.append(_emit(name, args, doc, outputs, p, extra_syms=extra))
    parts.append("")
    parts.append(_emit("kinetic_energy", ["p", "q", "qd"],
                       "[Pechgraber2025] Eqs. (10)-(12): kinetic energy T [J].",
                       [("s", "", model["T"])], p, extra_syms=qsyms + qdsyms, scalar=True))
    U = model["U"] - p["m_p"] * p["g"] * p["z_g"]  # zero at q = 0
    parts.append("")
    parts.append(_emit("potential_energy", ["p", "q"],
                       "[Pechgraber2025] Eq. (13): potential energy U [J], zero at q = 0.",
                       [("s", "", U)], p, extra_syms=qsyms, scalar=True))
    text = "\n".join(parts)
    return stamped(text.rstrip() + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=GENERATED, help="where to write the generated code")
    ap.add_argument("--check", action="store_true", help="compare with the committed file instead of writing")
    args = ap.parse_args(argv)
    text = generate_source()
    if args.check:
        old = GENERATED.read_text(encoding="utf-8") if GENERATED.exists() else ""
        if old == text:
            print(f"{GENERATED} is up to date")
            return 0
        sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), text.splitlines(True),
                                                   "committed", "regenerated"))
        return 1
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
