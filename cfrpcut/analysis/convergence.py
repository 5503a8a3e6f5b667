"""Observed order of convergence from three resolutions (docs/report.md "Resolution order").

The three-grid procedure of Roache's grid convergence index as Celik et al. (2008, J. Fluids
Eng. 130, 078001) state it for grids of unequal refinement ratios. With h1 < h2 < h3 and the
results f1, f2, f3, the differences e21 = f2 - f1 and e32 = f3 - f2 and the ratios
r21 = h2/h1, r32 = h3/h2, the order p is the root of what a power law f0 + C h^p gives,

    ln(e32/e21) = p ln r21 + ln((r32^p - 1) / (r21^p - 1)),    (Celik's Eqs. with s = 1)
    f_ext = (r21^p f1 - f2) / (r21^p - 1)                      (Richardson extrapolation)
    GCI = 1.25 |(f1 - f2) / f1| / (r21^p - 1)                  (the fine result's band)

The right side rises with p (its slope is >= 0) from ln(ln r32 / ln r21) at p -> 0, so the
root is bisected. Unequal ratios allow |e21| > |e32| with p > 0: the sign of the root, not
R = e21/e32, decides. Celik's absolute value is dropped, so a diverging set gets no order.
p, f_ext and the GCI are given only for differences of one sign that stand out of the
results' noise; otherwise they are NaN and `kind` says why.
Pure functions, no I/O.
"""

from __future__ import annotations

import math

#: a difference counts as resolved only above this many standard errors of that difference
#: (two: about 95 % for normally distributed batch means, the standard errors of the
#: steady-window means that analysis/steady.py gives)
NOISE_SIGMAS = 2.0
#: Celik et al.'s factor of safety for three grids
GCI_SAFETY = 1.25
#: the orders searched: a discretisation error of order below 0.01 or above 20 is no order
P_MIN, P_MAX = 0.01, 20.0


def observed_order(h, f, sem=None, *, tol: float = 1e-13) -> dict:
    """Order p, Richardson value, GCI and the kind of convergence of three results f at the
    resolutions h (any order; the three must differ). `sem`: their standard errors (or None).

    kind, checked in this order: "missing" (a value is NaN), "no change" (e21 = e32 = 0),
    "noise unknown" (a standard error given as NaN, e.g. a window of one block), "within
    noise" (|e21| or |e32| at most NOISE_SIGMAS standard errors of that difference),
    "oscillatory" (e21, e32 of opposite signs), "divergent" (no positive p: the differences
    do not shrink), "order above 20" (they shrink faster than any order up to P_MAX),
    "monotone" (p, f_ext and the GCI given)."""
    if len(h) != 3 or len(f) != 3 or len(set(h)) != 3:
        raise ValueError("observed_order needs three results at three different resolutions")
    if not all(math.isfinite(float(v)) and float(v) > 0.0 for v in h):
        raise ValueError(f"observed_order: resolutions must be finite and positive, got {tuple(h)}")
    order = sorted(range(3), key=lambda i: h[i])
    h1, h2, h3 = (float(h[i]) for i in order)
    f1, f2, f3 = (float(f[i]) for i in order)
    s1, s2, s3 = ((float(sem[i]) for i in order) if sem is not None else (0.0, 0.0, 0.0))
    e21, e32 = f2 - f1, f3 - f2
    r21, r32 = h2 / h1, h3 / h2
    out = {"h": (h1, h2, h3), "f": (f1, f2, f3), "R": math.nan, "p": math.nan,
           "f_ext": math.nan, "gci_fine": math.nan, "kind": ""}
    if not all(math.isfinite(v) for v in (f1, f2, f3)):
        out["kind"] = "missing"  # a case without a steady mean (NaN): nothing to order
        return out
    if e21 == 0.0 and e32 == 0.0:
        out.update(kind="no change", f_ext=f1, gci_fine=0.0)
        return out
    out["R"] = e21 / e32 if e32 else math.nan
    if not all(math.isfinite(v) for v in (s1, s2, s3)):
        out["kind"] = "noise unknown"  # no standard error to judge the differences by
        return out
    if (abs(e21) <= NOISE_SIGMAS * math.hypot(s1, s2)
            or abs(e32) <= NOISE_SIGMAS * math.hypot(s2, s3)):  # a zero difference included
        out["kind"] = "within noise"
        return out
    if e21 * e32 < 0:
        out["kind"] = "oscillatory"
        return out
    target = math.log(e32 / e21)  # one sign: the root of the module docstring's equation

    def model(q):
        return q * math.log(r21) + math.log((r32 ** q - 1.0) / (r21 ** q - 1.0)) - target

    lo, hi = P_MIN, P_MAX
    if not model(lo) < 0.0:
        out["kind"] = "divergent"  # no positive order: the differences do not shrink
        return out
    if not model(hi) > 0.0:
        out["kind"] = "order above 20"  # e21 ≪ e32: no order worth extrapolating with
        return out
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if model(mid) < 0.0 else (lo, mid)
        if hi - lo <= tol * hi:
            break
    p = 0.5 * (lo + hi)
    g = r21 ** p
    out.update(kind="monotone", p=p, f_ext=(g * f1 - f2) / (g - 1.0),
               gci_fine=GCI_SAFETY * abs((f1 - f2) / f1) / (g - 1.0) if f1 else math.nan)
    return out
