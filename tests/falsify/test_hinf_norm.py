"""Falsification harness: ``hinf_norm`` returns the H-infinity norm to its stated tolerance.

The claim (``flexreshape.analysis.hinf_norm``): the true norm lies in ``[gamma, gamma (1 + 2 tol)]``
and ``gamma`` is attained at the returned frequency. Checked on random stable systems built to be
hard: lightly damped modes down to zeta = 1e-5, slow (down to -1e-8) unobservable or uncontrollable
modes, gains 1e-8 .. 1e8 on B and C, dense (similarity-transformed) or modal realisations,
continuous and discrete time. The truth is measured independently of ``hinf_norm``:

* a lower bound: ``max sigma_max`` over a dense grid built here (a log grid over the poles' range,
  plus every pole's damped frequency offset by multiples of its half-power bandwidth), each point
  by a direct LU solve on the realisation as given, refined by a bounded Brent search around the
  best grid points;
* the attained value: a local maximisation of ``sigma_max`` (scipy) started at the reported peak.

Both checks allow, besides the stated ``tol``, the accuracy to which sigma_max can be known from the
realisation at all (:func:`evaluation_rtol`: 1e-10, plus ``32 u cond(sI - A)`` with ``u`` the
extended-precision roundoff, which exceeds 1e-10 only for poles ~1e8 apart: there a double-precision
solve errs by up to 4e-3 relative, and ``hinf_norm`` refines in extended precision, as does this
harness).

Slack (ledger ``hinf_norm``): the smaller of
``(gamma (1 + 2 tol) (1 + r) - truth_lower) / truth_lower`` (is the norm really below the stated
bound?) and ``(local_max (1 + tol) (1 + r) - gamma) / gamma`` (is the reported value attained?); it
is >= 0 when the claim held.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from falsify_budget import falsify, note
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from flexreshape.analysis import hinf_norm

# Rounding room of the independent evaluation: sigma_max of a realisation with condition number up
# to ~1e4 is evaluated to a few 1e-12 relative; the claims are checked to that accuracy.
EVAL_RTOL = 1e-10
REFINE = 4


@st.composite
def systems(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    discrete = draw(st.booleans())
    n_pairs = draw(st.integers(0, 3))
    n_real = draw(st.integers(0 if n_pairs else 1, 2))
    slow = draw(st.sampled_from(["none", "unobservable", "uncontrollable"]))
    m, p = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    log_zeta_min = draw(st.sampled_from([-5.0, -4.0, -2.0]))
    poles = []
    for _ in range(n_pairs):
        wn = 10.0 ** rng.uniform(-2, 3)
        zeta = 10.0 ** rng.uniform(log_zeta_min, 0)
        zeta = min(zeta, 0.95)
        poles.append(wn * (-zeta + 1j * np.sqrt(1 - zeta * zeta)))
    for _ in range(n_real):
        poles.append(-(10.0 ** rng.uniform(-2, 3)))
    if slow != "none":
        poles.append(-(10.0 ** rng.uniform(-8, -6)))
    dt = None
    if discrete:
        wmax = max(abs(q) for q in poles)
        dt = float(10.0 ** rng.uniform(-1, 0.3) / wmax)       # the fastest pole below Nyquist
    # real modal blocks
    blocks = []
    for q in poles:
        if discrete:
            q = np.exp(q * dt)
        if np.iscomplexobj(q) and abs(q.imag) > 0:
            a, b = q.real, q.imag
            blocks.append(np.array([[a, b], [-b, a]]))
        else:
            blocks.append(np.array([[float(np.real(q))]]))
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    k = 0
    for blk in blocks:
        s = blk.shape[0]
        A[k:k + s, k:k + s] = blk
        k += s
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    if slow == "unobservable":
        C[:, -1] = 0.0
    elif slow == "uncontrollable":
        B[-1, :] = 0.0
    D = rng.standard_normal((p, m)) * draw(st.sampled_from([0.0, 0.0, 0.1, 1.0, 10.0]))
    gb, gc = 10.0 ** draw(st.integers(-8, 8)), 10.0 ** draw(st.integers(-8, 8))
    B, C = gb * B, gc * C
    D = gb * gc * D
    if draw(st.booleans()):
        # dense realisation: a random similarity of moderate condition number
        Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
        Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
        T = Q1 @ np.diag(10.0 ** rng.uniform(-1, 1, n)) @ Q2
        Ti = np.linalg.inv(T)
        A, B, C = T @ A @ Ti, T @ B, C @ Ti
    tol = draw(st.sampled_from([1e-6, 1e-6, 1e-8]))
    return A, B, C, D, dt, tol, dict(n=n, m=m, p=p, slow=slow, discrete=discrete,
                                     zeta_min=log_zeta_min, gb=gb, gc=gc)


def _sigma(A, B, C, D, dt, w, refine=0):
    """sigma_max(G) at frequencies ``w`` (rad/s) by a direct LU solve each (batched), on the
    realisation as given; ``refine`` steps of iterative refinement with residuals, solution and
    output accumulated in extended precision (``np.longdouble``) make the value accurate where
    double precision is not (slow modes next to fast ones: a relative error ~ eps ||A|| / |lambda|)."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    s = np.exp(1j * w * dt) if dt else 1j * w
    n = A.shape[0]
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    Bk = np.broadcast_to(B.astype(complex), (w.size,) + B.shape)
    X = np.linalg.solve(M, Bk)
    if not refine:
        return np.linalg.svd(C[None] @ X + D[None], compute_uv=False)[:, 0]
    ld = np.clongdouble
    sl = (np.exp(1j * w.astype(np.longdouble) * dt) if dt else 1j * w.astype(np.longdouble))
    Ml = sl.astype(ld)[:, None, None] * np.eye(n, dtype=ld)[None] - A.astype(ld)[None]
    Xl = X.astype(ld)
    for _ in range(refine):
        R = Bk.astype(ld) - Ml @ Xl
        Xl = Xl + np.linalg.solve(M, R.astype(complex)).astype(ld)
    G = (C.astype(ld)[None] @ Xl + D.astype(ld)[None]).astype(complex)
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def _grid(A, dt):
    """Dense frequency grid (rad/s) built from the poles: log grid plus points around every mode."""
    lam = np.linalg.eigvals(A)
    if dt:
        lam_c = np.log(lam.astype(complex)) / dt          # equivalent continuous-time poles
        top = np.pi / dt
    else:
        lam_c = lam
        top = 1e3 * max(1.0, float(np.max(np.abs(lam))))
    lo = max(1e-12, 1e-3 * float(np.min(np.abs(lam_c))))
    pts = [np.logspace(np.log10(lo), np.log10(top), 1500), [0.0, top if dt else 1e12 * top]]
    offsets = np.concatenate([-np.logspace(-3, 1, 15), [0.0], np.logspace(-3, 1, 15)])
    for q in lam_c:
        bw = max(abs(q.real), 1e-15)
        pts.append(abs(q.imag) + offsets * bw)
        pts.append([abs(q)])
    w = np.concatenate([np.ravel(x) for x in pts])
    w = w[(w >= 0) & np.isfinite(w)]
    if dt:
        w = w[w <= top]
    return np.unique(w)


def _local_max(A, B, C, D, dt, w0, rel=0.05):
    """``(value, w)``: local maximum of sigma_max around ``w0``, by a bounded Brent search in
    frequency (double-precision evaluations), then the accurate value at the point it found and at
    ``w0``, whichever is larger."""
    if not np.isfinite(w0):
        return float(np.linalg.svd(D, compute_uv=False)[0]), np.inf
    pts = [w0]
    if w0 > 0.0:
        lo, hi = w0 * (1 - rel), w0 * (1 + rel)
        if dt:
            hi = min(hi, np.pi / dt)
        res = minimize_scalar(lambda x: -_sigma(A, B, C, D, dt, [x])[0], bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-13 * w0})
        pts.append(float(res.x))
    vals = _sigma(A, B, C, D, dt, pts, refine=REFINE)
    k = int(np.argmax(vals))
    return float(vals[k]), pts[k]


def truth_lower(A, B, C, D, dt):
    """``(value, w)``: independent lower bound of the norm, from the dense grid and local
    refinement of its three best points."""
    w = _grid(A, dt)
    s = _sigma(A, B, C, D, dt, w)
    best = (0.0, 0.0)
    if not dt:
        best = (float(np.linalg.svd(D, compute_uv=False)[0]), np.inf)
    for i in np.argsort(-s)[:3]:
        best = max(best, _local_max(A, B, C, D, dt, float(w[i]), rel=0.01))
    return best


def evaluation_rtol(A, dt, w):
    """Relative accuracy to which sigma_max at ``w`` can be known from this realisation in extended
    precision (``hinf_norm`` and this harness both refine in ``np.longdouble``; hinf_norm's Notes):
    ``EVAL_RTOL`` plus ``32 u cond(sI - A)``, ``u`` its unit roundoff. The factor is measured: on the
    888 of 4000 random cases of :func:`systems` with ``u cond > 1e-12``, against exact rational
    arithmetic on the realisation as given, hinf_norm's refined value at its peak erred by up to 19
    ``u cond`` (99 % below 2.2) and this harness's by up to 1.2 (the output ``C X`` can cancel: an
    uncontrollable mode that rounding excites). The term exceeds 1e-10 only for realisations with
    poles ~1e8 apart (a mode at -1e-8 beside one at -1; a discrete pole at 1 - 1e-10)."""
    if not np.isfinite(w):
        return EVAL_RTOL
    s = np.exp(1j * w * dt) if dt else 1j * w
    kappa = np.linalg.cond(s * np.eye(A.shape[0]) - A)
    u = float(np.finfo(np.longdouble).eps)
    return EVAL_RTOL + 32.0 * u * float(kappa)


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
@falsify(800)
@given(systems())
def test_hinf_norm_is_within_its_stated_tolerance(case):
    A, B, C, D, dt, tol, info = case
    sys = control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)
    gamma, w_peak = hinf_norm(sys, tol=tol)
    lower, w_lower = truth_lower(A, B, C, D, dt)
    attained, w_att = _local_max(A, B, C, D, dt, w_peak)
    r_up, r_at = evaluation_rtol(A, dt, w_lower), evaluation_rtol(A, dt, w_att)
    # the truth is below the stated upper bound, and the reported value is attained
    up_slack = (gamma * (1 + 2 * tol) * (1 + r_up) - lower) / lower if lower > 0 else 0.0
    at_slack = (attained * (1 + tol) * (1 + r_at) - gamma) / gamma if gamma > 0 else 0.0
    note("hinf_norm", min(up_slack, at_slack), gamma=gamma, lower=lower, attained=attained,
         tol=tol, eval_rtol=max(r_up, r_at), **info)
    assert up_slack >= 0.0, (gamma, lower, w_peak, w_lower, info)
    assert at_slack >= 0.0, (gamma, attained, w_peak, info)
