r"""Agreement of the float64 implementation :mod:`upg_theory.bounds` with the verified expressions.

Each check evaluates one function of :mod:`upg_theory.bounds` at deterministic quasi-random points
and compares it with a 50-digit mpmath evaluation of the expression this audit verified (the
cancelled :math:`f_1`, :math:`f_2` of :mod:`proofs_check.f1f2`, the table (29), the horizons of
Lemmas 1-2 / Corollary 3, Lemma 3, Remarks 9-10).  The module is imported inside each check, so
the rest of the audit runs when it is missing or broken; the check is then ``not_checkable``.

Points: :math:`1-\gamma = 10^{-6u}` and :math:`\alpha = v` for a Kronecker sequence
:math:`(u_i, v_i)` (golden-ratio increments), which covers :math:`\gamma\in[0, 1-10^{-6}]` on a
logarithmic scale towards 1, plus edge points (:math:`\alpha = 0` exactly, :math:`\alpha = 10^{-8}`,
:math:`\alpha = 1-10^{-6}`, :math:`\gamma = 0`, :math:`1-\gamma = 10^{-6}`).
"""

from __future__ import annotations

import functools
import importlib

import mpmath as mp
import sympy as sp

from .notation import eq_str, f1_closed, f2_closed, gamma, x
from .primitives import MP_DIGITS, Verdict, mp_callable
from .registry import Registry, not_checkable, outcome

__all__ = ["registry", "REL_TOL", "sample_points"]

registry = Registry(scope="toolkit")

#: Relative tolerance of the float64 implementation against the 50-digit reference.  A stable
#: evaluation of these closed forms (about ten operations, each with relative error <= 2.2e-16,
#: amplified by condition numbers of order 1 once 1 - gamma^c is computed with expm1) stays within
#: ~1e-14; 1e-12 leaves two digits of margin.  An algebra error gives O(1) errors, and a
#: cancellation-prone form (e.g. the printed eq. (30) at 1 - gamma^alpha ~ 1e-8) loses more than
#: 4 digits at the edge points, so both are caught.
REL_TOL = 1e-12
_N_POINTS = 64
_EDGE = ((0.5, 0.0), (0.99, 0.0), (1 - 1e-6, 0.0), (0.9, 1e-8), (1 - 1e-6, 1e-6), (0.9, 1 - 1e-6),
         (0.0, 0.5), (0.0, 0.0), (1e-3, 0.3), (0.95, 0.75))
_SCALES = ((1.0, 1.0), (0.5, 3.0), (2.0, 0.25))  # (G2, r_max)


@functools.lru_cache(maxsize=None)
def sample_points():
    """Deterministic (gamma, alpha) pairs of Python floats (see the module docstring), as a tuple."""
    pts = []
    with mp.workdps(30):
        t1, t2 = mp.mpf(1) / mp.phi, mp.sqrt(2) - 1
        for i in range(1, _N_POINTS + 1):
            u, v = mp.frac(i * t1), mp.frac(i * t2)
            pts.append((float(1 - mp.mpf(10) ** (-6 * u)), float(v)))
    return tuple(pts) + _EDGE


def _load():
    try:
        return importlib.import_module("upg_theory.bounds"), ""
    except Exception as exc:  # a broken module must not stop the audit
        return None, f"upg_theory.bounds could not be imported ({type(exc).__name__}: {exc})"


def _mp(v):
    return mp.mpf(float(v))


_F1 = mp_callable(f1_closed(), [x, gamma])
_F2 = mp_callable(f2_closed(), [x, gamma])


def _x_of(g, a):
    """gamma**alpha as the float the caller passes, clipped into [gamma, 1] (0**0 = 1)."""
    with mp.workdps(MP_DIGITS):
        xv = mp.mpf(1) if a == 0 else (mp.mpf(0) if g == 0 else _mp(g) ** _mp(a))
    return min(max(float(xv), g), 1.0)


def _compare(cases, statement, note=""):
    """cases: iterable of (label, implemented float, reference mpf) -> Outcome."""
    worst = (mp.mpf(0), "")
    n = 0
    with mp.workdps(MP_DIGITS):
        for label, got, ref in cases:
            n += 1
            got = mp.mpf(float(got))
            err = abs(got - ref) / max(abs(ref), mp.mpf("1e-300"))
            if not mp.isfinite(got):
                err = mp.inf
            if err > worst[0]:
                worst = (err, f"{label}: implemented {mp.nstr(got, 17)}, reference {mp.nstr(ref, 17)}")
    ok = worst[0] <= REL_TOL
    method = (f"float64 vs mpmath reference ({MP_DIGITS} digits) at {n} points (Kronecker sequence in "
              f"(log10(1-gamma), alpha) + edge points); max relative error {mp.nstr(worst[0], 3)}, "
              f"tolerance {REL_TOL:g}")
    return outcome(statement, Verdict(ok, method, f"worst at {worst[1]}" if worst[1] else ""), note=note)


def _guarded(name, statement, body):
    """A check calling upg_theory.bounds.<name>; not_checkable when the module or name is unavailable."""
    def check():
        mod, err = _load()
        if mod is None:
            return not_checkable(statement, err, method="import upg_theory.bounds")
        fn = getattr(mod, name, None)
        if fn is None:
            return not_checkable(statement, f"upg_theory.bounds has no attribute {name!r}",
                                 method="import upg_theory.bounds")
        return body(fn)
    return check


# ----------------------------------------------------------------------------------------
# f1, f2
# ----------------------------------------------------------------------------------------
def _f_cases(fn, ref):
    for g, a in sample_points():
        xv = _x_of(g, a)
        yield (f"x = {xv!r}, gamma = {g!r}", fn(xv, g), ref(_mp(xv), _mp(g)))


for _name, _ref, _expr in (("f1", _F1, f1_closed()), ("f2", _F2, f2_closed())):
    _st = eq_str(sp.Function(f"upg_theory.bounds.{_name}")(x, gamma), _expr, paper=False)
    registry.add(f"bounds.{_name}", f"eq. ({30 if _name == 'f1' else 31}); upg_theory.bounds.{_name}",
                 _guarded(_name, _st, lambda fn, ref=_ref, st=_st: _compare(_f_cases(fn, ref), st)))

    def _ext_body(fn, ref=_ref, name=_name):
        cases = ((f"x = 1, gamma = {g!r}", fn(1.0, g), ref(mp.mpf(1), _mp(g))) for g, _ in sample_points())
        st = eq_str(sp.Function(f"upg_theory.bounds.{name}")(1, gamma),
                    (f1_closed if name == "f1" else f2_closed)(1, gamma), paper=False)
        return _compare(cases, st, note="The continuous extension at x = 1 (alpha = 0).")

    registry.add(f"bounds.{_name}.extension_at_1", f"eq. ({30 if _name == 'f1' else 31}) at alpha = 0; "
                 f"upg_theory.bounds.{_name}", _guarded(_name, f"{_name}(1, gamma)", _ext_body))


# ----------------------------------------------------------------------------------------
# nu, eq. (29)
# ----------------------------------------------------------------------------------------
def _nu_ref(est, g, a, G2, r):
    g, G2, r = _mp(g), _mp(G2), _mp(r)
    s = G2 * r**2
    if est == "ugpomdp":
        return 3 * s / (1 - g) ** 3
    if est == "qpgt":
        return 2 * s / (1 - g) ** 4
    if est == "rpg":
        return 2 * s / ((1 - g) ** 3 * (1 - g * mp.sqrt(g)))
    xv = mp.mpf(1) if a == 0 else (mp.mpf(0) if g == 0 else g ** _mp(a))
    if est == "alpha_ugpomdp":
        return s * _F1(xv, g)
    return s * _F2(xv, g) / (1 - g) ** 2


_NU_TEXT = {
    "ugpomdp": "3*G2*r_max**2/(1 - gamma)**3",
    "qpgt": "2*G2*r_max**2/(1 - gamma)**4",
    "alpha_ugpomdp": "G2*r_max**2*f1(gamma**alpha)",
    "alpha_qpgt": "G2*r_max**2*f2(gamma**alpha)/(1 - gamma)**2",
    "rpg": "2*G2*r_max**2/((1 - gamma)**3*(1 - gamma**(3/2)))",
}


def _nu_body(est):
    def body(fn):
        def cases():
            for g, a in sample_points():
                for G2, r in _SCALES:
                    kw = {"alpha": a} if est.startswith("alpha_") else {}
                    yield (f"gamma = {g!r}, alpha = {a!r}, G2 = {G2}, r_max = {r}",
                           fn(est, g, G2=G2, r_max=r, **kw), _nu_ref(est, g, a, G2, r))
        st = f"Eq(upg_theory.bounds.nu({est!r}, gamma, ...), {_NU_TEXT[est]})"
        return _compare(cases(), st)
    return body


for _est in ("ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg"):
    registry.add(f"bounds.nu.{_est}", "eq. (29); upg_theory.bounds.nu",
                 _guarded("nu", f"nu({_est!r})", _nu_body(_est)))


# ----------------------------------------------------------------------------------------
# expected horizon (Lemmas 1-2, Corollary 3)
# ----------------------------------------------------------------------------------------
def _eh_ref(est, conv, g, a):
    g = _mp(g)
    if est in ("ugpomdp", "qpgt"):
        p = g
    elif est == "rpg":
        p = mp.sqrt(g)
    else:
        p = g ** (1 - _mp(a)) if g != 0 else mp.mpf(0)
    one = 1 / (1 - p)
    two = est in ("qpgt", "alpha_qpgt", "rpg")
    if conv == "lemma" or not two:
        return one
    if conv == "corollary3":
        return 2 * one
    return 1 / (1 - g) + one - 1  # sampled: E[H1] + E[H2] - 1


_EH_CASES = ([(e, "lemma") for e in ("ugpomdp", "qpgt", "alpha_ugpomdp", "alpha_qpgt", "rpg")]
             + [(e, "corollary3") for e in ("ugpomdp", "qpgt", "rpg")]
             + [(e, "sampled") for e in ("ugpomdp", "alpha_ugpomdp", "qpgt", "alpha_qpgt", "rpg")])
_EH_TEXT = {"lemma": "1/(1 - gamma**(1 - alpha)) (Lemmas 1-2)",
            "corollary3": "the value stated in the proof of Corollary 3",
            "sampled": "E[H1] + E[H2] - 1 for Algorithms 4/7, E[H] otherwise"}


def _eh_body(est, conv):
    def body(fn):
        def cases():
            for g, a in sample_points():
                kw = {"alpha": a} if est.startswith("alpha_") else {}
                yield (f"gamma = {g!r}, alpha = {a!r}", fn(est, g, convention=conv, **kw), _eh_ref(est, conv, g, a))
        return _compare(cases(), f"Eq(upg_theory.bounds.expected_horizon({est!r}, gamma, convention={conv!r}), "
                                 f"{_EH_TEXT[conv]})")
    return body


for _est, _conv in _EH_CASES:
    registry.add(f"bounds.expected_horizon.{_est}.{_conv}", "Lemmas 1-2, proof of Corollary 3; "
                 "upg_theory.bounds.expected_horizon", _guarded("expected_horizon", f"E[H]({_est}, {_conv})",
                                                                 _eh_body(_est, _conv)))


# ----------------------------------------------------------------------------------------
# Lemma 3, Remarks 9 and 10
# ----------------------------------------------------------------------------------------
def _smoothness_body(fn):
    def cases():
        for g, _ in sample_points():
            for G2, F, r in ((1.0, 1.0, 1.0), (0.5, 2.0, 3.0), (4.0, 0.0, 0.5)):
                ref = _mp(r) * (_mp(G2) + _mp(F)) / (1 - _mp(g)) ** 2
                yield (f"gamma = {g!r}, G2 = {G2}, F = {F}, r_max = {r}", fn(g, G2, F, r), ref)
    return _compare(cases(), "Eq(upg_theory.bounds.smoothness_constant(gamma, G2, F, r_max), "
                             "r_max*(F + G2)/(1 - gamma)**2)")


registry.add("bounds.smoothness_constant", "Lemma 3; upg_theory.bounds.smoothness_constant",
             _guarded("smoothness_constant", "L(gamma, G2, F, r_max)", _smoothness_body))


def _remark_body(ref, text):
    def body(fn):
        cases = ((f"gamma = {g!r}", fn(g), ref(_mp(g))) for g, _ in sample_points())
        return _compare(cases, text)
    return body


def _r9(g):
    s = mp.sqrt(g)
    return (1 - g) * (1 - g * s) / (2 * (1 - s) ** 2) if g != 1 else mp.mpf(3)


def _r10(g):
    s = mp.sqrt(g)
    return (1 - g) ** 2 / ((1 - s) * (1 - g * s))


registry.add("bounds.remark9_factor", "Remark 9; upg_theory.bounds.remark9_factor",
             _guarded("remark9_factor", "remark9_factor(gamma)",
                      _remark_body(_r9, "Eq(upg_theory.bounds.remark9_factor(gamma), "
                                        "(1 - gamma)*(1 - gamma**(3/2))/(2*(1 - sqrt(gamma))**2))")))
registry.add("bounds.remark10_factor", "Remark 10; upg_theory.bounds.remark10_factor",
             _guarded("remark10_factor", "remark10_factor(gamma)",
                      _remark_body(_r10, "Eq(upg_theory.bounds.remark10_factor(gamma), "
                                         "(1 - gamma)**2/((1 - sqrt(gamma))*(1 - gamma**(3/2))))")))
