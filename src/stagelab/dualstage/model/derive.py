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

The kernels the simulator calls (M, C q', dU/dq, W) are printed from the same
kinematics written in the platform's pose coordinates xi = (s, psi, theta),
s = (y1 + y2)/2 (:func:`pose_forms`): q enters them only through the constant
map xi = A q, so M = A^T M_xi A (+ the cart masses) with
M_xi = m_p J_v^T J_v + J_w^T J J_w from the Jacobians of the centre of mass and
of the body rates, and C q' = A^T (m_p J_v^T a_c + J_w^T (J w_c' + w x J w))
from their velocity-product accelerations (Newton-Euler), a few dozen
operations instead of the expanded Euler-Lagrange terms. :func:`kernel_forms`
checks them against the Euler-Lagrange result (to 40 digits at random rational
points) before anything is written.
"""

from __future__ import annotations

import argparse
import difflib
import hashlib
import random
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


def pose_forms(p, q, qd):
    """[Pechgraber2025] Eqs. (5)-(17) in the pose coordinates xi = (s, psi, theta), factored by hand.

    s = (y1 + y2)/2 and psi = (y1 - y2)/B (Eq. (5)), so xi = A q with the constant
    3x5 matrix ``A``; R = Rx(theta) Rz(psi), d = [0, s, 0]. With the centre of
    mass turned by psi, (u_g, v_g, z_g) = Rz(psi) r_g^p, the world offset
    R r_g^p = (u_g, h_g, w_g) (h_g along y, w_g the height), the Jacobians of
    r_g = d + R r_g^p and of the body rates R^T w = [theta' cos psi, -theta' sin psi, psi']
    (Eqs. (7)-(9)) in xi are

        J_v = [[0, -v_g, 0], [1, u_g cos theta, -w_g], [0, u_g sin theta, h_g]],
        J_w = [[0, 0, cos psi], [0, 0, -sin psi], [0, 1, 0]],

    so M_xi = m_p J_v^T J_v + J_w^T J J_w (Eqs. (10)-(12)) and the velocity-product
    forces c_xi = m_p J_v^T a_c + J_w^T (J w_c' + w x J w) (a_c, w_c' the
    accelerations at xi'' = 0) reduce, with u_g^2 + v_g^2 = x_g^2 + y_g^2 and
    h_g^2 + w_g^2 = v_g^2 + z_g^2, to the few products below. The gravity term
    of Eq. (13) is m_p g w_g; the world y of a body point (x, y, z) of Eq. (16)
    is s + (x sin psi + y cos psi) cos theta - z sin theta.

    Returns
    -------
    dict
        ``defs``: the named intermediate quantities, groups of
        ``(symbol, expression)`` pairs in the order they are computed; ``M`` (3x3), ``c`` (3), ``dUg`` (3, the
        gradient of m_p g w_g + k2 psi^2 + k3 theta^2), ``Wcol`` (3, the gradient
        of the world y of the body point ``point`` = (px, py, pz)), all in xi and
        in the symbols of ``defs``; ``A``.
    """
    y1, _, y2, _, th = q
    B, m, x, y, z = p["B"], p["m_p"], p["x_g"], p["y_g"], p["z_g"]
    Jxx, Jyy, Jzz = p["J_xx"], p["J_yy"], p["J_zz"]
    thd = qd[4]
    psi, psid, c_psi, s_psi, c_th, s_th, u, v, h, w = sp.symbols(
        "psi psid c_psi s_psi c_th s_th u_g v_g h_g w_g", real=True)
    defs = [
        [(psi, (y1 - y2) / B)], [(psid, (qd[0] - qd[2]) / B)],                     # Eq. (5)
        [(c_psi, sp.cos(psi)), (s_psi, sp.sin(psi))], [(c_th, sp.cos(th)), (s_th, sp.sin(th))],
        [(u, x * c_psi - y * s_psi), (v, x * s_psi + y * c_psi)],                 # Rz(psi) r_g^p
        [(h, v * c_th - z * s_th), (w, v * s_th + z * c_th)],                     # R r_g^p
    ]
    names = sp.symbols("M_sp M_st M_pp M_pt M_tt k_pt c_s c_p c_t dU_p dU_t", real=True)
    M_sp, M_st, M_pp, M_pt, M_tt, k_pt, c_s, c_p, c_t, dU_p, dU_t = names
    defs += [[d] for d in zip(names, [
        m * u * c_th, -m * w, Jzz + m * (x ** 2 + y ** 2), -m * z * u,             # Eqs. (10)-(12)
        Jxx * c_psi ** 2 + Jyy * s_psi ** 2 + m * (v ** 2 + z ** 2),
        (Jxx - Jyy) * s_psi * c_psi - m * u * v,
        -m * (v * c_th * psid ** 2 + 2 * u * s_th * psid * thd + h * thd ** 2),  # centre of mass
        k_pt * thd ** 2, psid * (m * z * v * psid - 2 * k_pt * thd),              # body rates
        m * p["g"] * u * s_th + 2 * p["k2"] * psi, m * p["g"] * h + 2 * p["k3"] * th,   # Eq. (13)
    ])]
    M = sp.Matrix([[m, M_sp, M_st], [M_sp, M_pp, M_pt], [M_st, M_pt, M_tt]])
    px, py, pz = sp.symbols("px py pz", real=True)                              # a body point of Eq. (16)
    Wcol = sp.Matrix([1, (px * c_psi - py * s_psi) * c_th, -(px * s_psi + py * c_psi) * s_th - pz * c_th])
    half = sp.Rational(1, 2)
    A = sp.Matrix([[half, 0, half, 0, 0], [1 / B, 0, -1 / B, 0, 0], [0, 0, 0, 0, 1]])
    return {"defs": defs, "M": M, "c": sp.Matrix([c_s, c_p, c_t]), "dUg": sp.Matrix([0, dU_p, dU_t]),
            "Wcol": Wcol, "point": (px, py, pz), "A": A}


def _expand_defs(e, defs):
    """``e`` with the intermediate symbols of ``defs`` replaced by their definitions."""
    for sym, d in reversed([d for group in defs for d in group]):
        e = e.subs(sym, d)
    return e


def _q_forms(p, q, qd):
    """M, C q', dU/dq and W of Eq. (21) in q from :func:`pose_forms` (in its intermediate symbols).

    M = A^T M_xi A + m_c (e_yc1 e_yc1^T + e_yc2 e_yc2^T), C q' = A^T c_xi,
    dU/dq = A^T dUg_xi + the cart springs k1, W = [A^T W_xi, friction columns];
    ``W_loop``: the actuator columns of W as one column form over the body points
    (printed as a loop).
    """
    pf = pose_forms(p, q, qd)
    A = pf["A"]
    M = A.T * pf["M"] * A
    M[1, 1] = M[3, 3] = p["m_c"]
    springs = p["k1"] * (q[0] - q[1]) ** 2 / 2 + p["k1"] * (q[2] - q[3]) ** 2 / 2
    dU = (A.T * pf["dUg"]).applyfunc(sp.expand) + sp.Matrix([sp.diff(springs, x) for x in q])
    col = (A.T * pf["Wcol"]).applyfunc(sp.expand)
    points = list(body_points(p).values())                                     # Eqs. (15)-(17)
    W = sp.zeros(5, 5)
    for j, r in enumerate(points):
        W[:, j] = col.subs(dict(zip(pf["point"], r)))
    W[1, 3] = W[3, 4] = -1
    W_loop = {"index": "j", "coords": {x: [r[k] for r in points] for k, x in enumerate(pf["point"])},
              "rows": [(i, col[i]) for i in range(5) if col[i] != 0]}
    return {"M": M.applyfunc(sp.expand), "c": (A.T * pf["c"]).applyfunc(sp.expand), "dU": dU,
            "W": W, "W_loop": W_loop, "defs": pf["defs"]}


def _check_forms(forms, model, points=3):
    """RuntimeError unless every entry of ``forms`` equals that of ``model`` (M, c, dU, W).

    The difference is evaluated to 40 digits with rational parameters, coordinates
    and rates drawn at random (fixed seed) and must vanish to 1e-30 of the entries.
    """
    p, q, qd = model["p"], model["q"], model["qd"]
    rng = random.Random(21)
    syms = list(p.values()) + list(q) + list(qd)
    for key in ("M", "c", "dU", "W"):
        full = forms[key].applyfunc(lambda e: _expand_defs(e, forms["defs"]))
        for _ in range(points):
            at = {x: sp.Rational(rng.randint(-999, 999), rng.randint(100, 999)) for x in syms}
            at[p["B"]] = sp.Rational(rng.randint(100, 999), 997)
            ref = model[key].subs(at).evalf(40)
            diff = full.subs(at).evalf(40) - ref
            if any(abs(d) > 1e-30 * (1 + max(abs(r) for r in ref)) for d in diff):
                raise RuntimeError(f"{key}: the pose-coordinate form differs from the Euler-Lagrange result")


def kernel_forms(model):
    """M, C q', dU/dq and W of Eq. (21) from :func:`pose_forms`, checked against ``model``.

    Returns the matrices in the intermediate symbols of ``defs`` (returned with
    them); each entry equals the Euler-Lagrange result of :func:`derive`
    (:func:`_check_forms`, otherwise RuntimeError).
    """
    forms = _q_forms(model["p"], model["q"], model["qd"])
    _check_forms(forms, model)
    return forms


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


class _FloatPrinter(_Printer):
    """:class:`_Printer` with every number a float literal (``2.0*x``, ``0.5*x``, ``1.0/B``).

    numba then types float-by-float operations only, with no integer
    conversions; the values are those of the integer forms.
    """

    def _print_Integer(self, expr):
        return f"{int(expr)}.0"

    def _print_Rational(self, expr):
        if expr.q & (expr.q - 1) == 0:  # a power of two: the decimal literal is exact
            return repr(float(expr))
        return f"({int(expr.p)}.0/{int(expr.q)}.0)"

    def _print_Pow(self, expr, rational=False):
        if expr.exp == -1:
            return f"1.0/{self.parenthesize(expr.base, PRECEDENCE['Pow'])}"
        return super()._print_Pow(expr, rational=rational).replace("(1/(", "(1.0/(")


#: Zero entries of a kernel's matrix output from which it is cleared by one loop instead of entry by entry.
_ZERO_LOOP = 5
#: Parameter loads per line in a kernel.
_LOADS_PER_LINE = 4


def _needed(outputs, defs, extra_syms, loop=None):
    """The used groups of ``defs`` (in order) and ``extra_syms``, and every symbol used."""
    exprs = [e for _, _, e in outputs] + ([e for _, e in loop["rows"]] + [v for vs in loop["coords"].values() for v in vs]
                                          if loop else [])
    used = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    needed = []
    for group in reversed(defs):
        group = [(sym, e) for sym, e in group if sym in used]
        if group:
            needed.insert(0, group)
            used |= set().union(*(e.free_symbols for _, e in group))
    return needed, [(sym, src) for sym, src in extra_syms if sym in used], used


def _column_loop(loop, base, printer):
    """Lines of a loop over the columns ``j`` of ``base`` filling ``loop["rows"]`` from per-column coordinates.

    A coordinate equal in every column is set once before the loop; numba types the body once.
    """
    j = loop["index"]
    n = len(next(iter(loop["coords"].values())))
    before, inside = [], []
    for sym, values in loop["coords"].items():
        if all(v == values[0] for v in values):
            before.append(f"    {sym} = {printer.doprint(values[0])}")
        else:
            inside.append(f"        {sym} = ({', '.join(printer.doprint(v) for v in values)})[{j}]")
    repl, reduced = sp.cse([e for _, e in loop["rows"]], symbols=sp.numbered_symbols("t"), optimizations="basic")
    inside += [f"        {sym} = {printer.doprint(e)}" for sym, e in repl]
    inside += [f"        {base}[{i}, {j}] = {printer.doprint(e)}" for (i, _), e in zip(loop["rows"], reduced)]
    return before + [f"    for {j} in range({n}):"] + inside


def _emit(name, args, doc, outputs, p, extra_syms=(), scalar=False, defs=(), kernel=False, loop=None):
    """Emit one function filling ``out`` arrays (or returning a scalar).

    ``extra_syms`` are ``(symbol, source)`` pairs (arguments' entries), ``defs``
    groups of ``(symbol, expression)`` pairs, the named intermediate quantities
    in the order they are computed, a group to a line; each is printed only when
    the outputs need it. A ``kernel`` (a function the simulator calls) is printed
    for a short compile: float literals (:class:`_FloatPrinter`), loads and
    groups a few to a line, and a matrix output with at least :data:`_ZERO_LOOP`
    zero entries cleared in one loop (typed once by numba) before its other
    entries are stored; ``loop`` (:func:`_column_loop`) fills columns of the
    first output in a loop, in place of their entries in ``outputs``.
    """
    printer = (_FloatPrinter if kernel else _Printer)({"fully_qualified_modules": True, "standard": "python3"})
    bases = list(dict.fromkeys(target.split("[")[0] for _, target, _ in outputs))
    looped = set()
    if loop:
        n = len(next(iter(loop["coords"].values())))
        looped = {f"{bases[0]}[{i}, {j}]" for i, _ in loop["rows"] for j in range(n)}
    zeros = {b: [e == 0 for kind, t, e in outputs if t.split("[")[0] == b and kind == "m"] for b in bases}
    outputs = [o for o in outputs if o[1] not in looped]
    repl, reduced = sp.cse([e for _, _, e in outputs], symbols=sp.numbered_symbols("x"), optimizations="basic")
    needed, extra, used = _needed(outputs, defs, extra_syms, loop)
    pindex = {n: i for i, n in enumerate(PARAM_NAMES)}
    loads = [f"{n} = p[{pindex[n]}]" for n in PARAM_NAMES if p[n] in used]
    per_line = _LOADS_PER_LINE if kernel else 1
    lines = [f"def {name}({', '.join(args)}):", f'    """{doc}"""']
    lines += ["    " + "; ".join(loads[k:k + per_line]) for k in range(0, len(loads), per_line)]
    for arg in ("q", "qd"):
        mine = [f"{sym.name} = {src}" for sym, src in extra if src.startswith(arg + "[")]
        lines += ["    " + "; ".join(mine)] if kernel and mine else [f"    {m}" for m in mine]
    lines += ["    " + "; ".join(f"{sym.name} = {printer.doprint(e)}" for sym, e in group) for group in needed]
    lines += [f"    {sym} = {printer.doprint(e)}" for sym, e in repl]
    if scalar:
        return "\n".join(lines + [f"    return {printer.doprint(reduced[0])}"]) + "\n"
    cleared = set()
    for base in bases if kernel else ():
        if sum(zeros[base]) >= _ZERO_LOOP:
            n = round(len(zeros[base]) ** 0.5)
            lines += [f"    for i in range({n}):", f"        for j in range({n}):", f"            {base}[i, j] = 0.0"]
            cleared.add(base)
    if loop:
        lines += _column_loop(loop, bases[0], printer)
    for (_, target, _), e in zip(outputs, reduced):
        if not (e == 0 and target.split("[")[0] in cleared):
            lines.append(f"    {target} = {printer.doprint(e)}")
    lines.append(f"    return {', '.join(bases)}")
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
    kf = kernel_forms(model)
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
         _matrix_outputs(kf["M"], "out"), qsyms),
        ("coriolis_vector", ["p", "q", "qd", "out"],
         "[Pechgraber2025] Eq. (21): Coriolis/centrifugal forces C(q, q') q' (5) [N, N m].",
         _matrix_outputs(kf["c"], "out"), qsyms + qdsyms),
        ("potential_gradient", ["p", "q", "out"],
         "[Pechgraber2025] Eqs. (13), (21): dU/dq, gravity and flexure forces (5) [N, N m].",
         _matrix_outputs(kf["dU"], "out"), qsyms),
        ("damping_matrix", ["p", "out"],
         "[Pechgraber2025] Eq. (20): flexure damping D_full (5x5), f_d = -D_full q'.",
         _matrix_outputs(model["D"], "out"), ()),
        ("input_matrix", ["p", "q", "out"],
         "[Pechgraber2025] Eqs. (17), (21): W(q) (5x5) for f = [F_a, F_b, F_c, F_r1, F_r2]; "
         "friction acts on the carts.",
         _matrix_outputs(kf["W"], "out"), qsyms),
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
    kernels = ("mass_matrix", "coriolis_vector", "potential_gradient", "input_matrix")
    for name, args, doc, outputs, extra in funcs:
        if name == "linear_sliding":
            extra = ()
        parts.append("")
        parts.append(_emit(name, args, doc, outputs, p, extra_syms=extra, defs=kf["defs"], kernel=name in kernels,
                           loop=kf["W_loop"] if name == "input_matrix" else None))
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
