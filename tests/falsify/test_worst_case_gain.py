"""Falsification harness of worst_case_gain: lower <= worst-case H-infinity gain <= upper.

The claims tried (:func:`flexreshape.analysis.worst_case_gain`):

* ``lower`` is the gain of the returned admissible perturbation at the critical frequency, evaluated
  here independently: F_u(M(j w_c), delta) from the state-space data with numpy, and for real
  parameters also on the system with the parameter values of delta substituted (``substitute``);
* with ``fully_certified`` the gain of every admissible perturbation at every frequency is at most
  ``upper``; tried against brute force: for real parameters a grid and random samples of the
  parameter box (plus a local ascent from the worst sample), each substituted system swept on a dense
  frequency grid around its own poles; for one complex scalar the exact worst case of the disc at
  each frequency (a Moebius map of the unit disc is a disc); for several blocks random perturbations
  on the boundary of the ball. A sampled system that is unstable has an infinite gain, so then
  ``upper`` must be infinite;
* ``upper`` is finite and certified whenever the worst case is finite with a margin: checked on the
  families that are robustly stable by construction (modal sums with positive uncertain frequency
  and damping; one complex scalar whose M11 has peak gain <= 0.9 on the dense grid).

The systems are adversarial: modes of damping down to 1e-5, integrators (the sensitivity is 0 at
w = 0 for every perturbation), peaks that move with the parameters away from the nominal grid, coarse
user grids, repeated real parameters, complex scalars and mixed structures.

Ledger: ``note("worst_case_gain", slack)`` per case with slack = (upper - brute force) / upper
(>= 0 when the claim held; 1 when ``upper`` is infinite and nothing was found to contradict it).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
from falsify_budget import falsify, note
from hypothesis import assume, given
from hypothesis import strategies as st

from flexreshape.analysis import worst_case_gain
from flexreshape.uncertain import UComplex, UReal, feedback, hstack, uss, vstack

_REL = 1e-7  # rounding allowance of the independent evaluations (the certificate is exact to 1e-9)


# -- independent evaluation (numpy only) ---------------------------------------------------------
def _abcd(sys):
    return tuple(np.atleast_2d(np.asarray(x, dtype=float)) for x in (sys.A, sys.B, sys.C, sys.D))


def _response(abcd, w):
    """C (j w I - A)^-1 B + D for a vector of frequencies, (nf, p, m).

    By the eigendecomposition of A when it is well conditioned (one product per frequency), else
    by a linear solve per frequency.
    """
    A, B, C, D = abcd
    w = np.atleast_1d(np.asarray(w, dtype=float))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (w.size, *D.shape)).copy()
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e6:
        CV, ViB = C @ V, np.linalg.solve(V, B)
        return np.einsum("pi,fi,im->fpm", CV, 1.0 / (1j * w[:, None] - lam[None, :]), ViB) + D
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (w.size, *B.shape)))
    return C @ X + D


def _dense_grid(poles, n=1500):
    """Log grid over the pole magnitudes plus points around every pole (its half-power bandwidth
    resolved ~50 times)."""
    mags = np.abs(poles[np.abs(poles) > 0]) if np.size(poles) else np.ones(1)
    lo, hi = 1e-3 * min(mags.min(), 1.0), 1e3 * max(mags.max(), 1.0)
    ws = [np.logspace(np.log10(lo), np.log10(hi), n), [0.0]]
    for p in poles:
        if abs(p.imag) > 0:
            ws.append(abs(p.imag) + abs(p.real) * np.linspace(-40.0, 40.0, 401))
            ws.append(abs(p) + abs(p.real) * np.linspace(-40.0, 40.0, 81))
    w = np.concatenate(ws)
    return np.unique(w[w >= 0])


def _refine_peak(f, w, vals, n_peaks=3, zooms=4):
    """Refinement of the largest local maxima of f (vectorised over frequencies) on the sorted grid
    w: repeated zooms with 101 points into the cell around the best point."""
    best = float(vals.max())
    wbest = float(w[vals.argmax()])
    for i in np.argsort(-vals)[:n_peaks]:
        a, b = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
        for _ in range(zooms):
            ws = np.linspace(a, b, 101)
            fs = f(ws)
            j = int(np.argmax(fs))
            if fs[j] > best:
                best, wbest = float(fs[j]), float(ws[j])
            a, b = ws[max(j - 1, 0)], ws[min(j + 1, 100)]
    return best, wbest


def _peak_gain(sys):
    """(H-infinity norm, peak frequency) of a state-space system by dense sweep; inf if unstable."""
    abcd = _abcd(sys)
    A = abcd[0]
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    if poles.size and poles.real.max() >= 0:
        return np.inf, float(abs(poles[np.argmax(poles.real)].imag))
    w = _dense_grid(poles)

    def f(x):
        return np.linalg.svd(_response(abcd, x), compute_uv=False)[:, 0]

    return _refine_peak(f, w, f(w))


def _fu(Mj, delta, nz, nw):
    """F_u(M, Delta) for a stack of M (nf, nz + ny, nw + nu)."""
    M11, M12, M21, M22 = Mj[:, :nz, :nw], Mj[:, :nz, nw:], Mj[:, nz:, :nw], Mj[:, nz:, nw:]
    X = np.eye(nz) - M11 @ delta
    return M22 + M21 @ delta @ np.linalg.solve(X, M12)


def _disc_worst(Mj):
    """Exact max over |delta| <= 1 of |F_u(M, delta)| for a 1x1 complex scalar and SISO M.

    delta -> delta / (1 - a delta) maps the unit disc onto the disc of centre conj(a) / (1 - |a|^2)
    and radius 1 / (1 - |a|^2) when |a| < 1 (else the gain is unbounded).
    """
    a, b, c, d = Mj[:, 0, 0], Mj[:, 0, 1], Mj[:, 1, 0], Mj[:, 1, 1]
    r2 = 1.0 - np.abs(a) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.abs(d + c * b * np.conj(a) / r2) + np.abs(c * b) / r2
    return np.where(r2 > 0, out, np.inf)


# -- the claims ----------------------------------------------------------------------------------
def _run(usys, omega):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a divide by zero is a bug here
        return worst_case_gain(usys, omega)


def _check_perturbation(usys, r):
    """delta admissible, and its gain at w_c (numpy on M) reproduces lower."""
    nz, nw = usys.nz, usys.nw
    d = np.asarray(r.delta)
    assert d.shape == (nw, nz)
    r0 = c0 = 0
    mask = np.zeros(d.shape, dtype=bool)
    for b in usys.blocks:
        blk = d[r0 : r0 + b.n_w, c0 : c0 + b.n_z]
        mask[r0 : r0 + b.n_w, c0 : c0 + b.n_z] = True
        if b.kind == "real":
            q = blk[0, 0]
            assert abs(q.imag) == 0 and abs(q.real) <= 1 + 1e-12
            assert np.allclose(blk, q * np.eye(b.repeat), rtol=0, atol=1e-14)
        elif b.kind == "complex":
            assert abs(blk[0, 0]) <= 1 + 1e-12
            assert np.allclose(blk, blk[0, 0] * np.eye(b.repeat), rtol=0, atol=1e-14)
        else:
            assert np.linalg.norm(blk, 2) <= 1 + 1e-12
        r0 += b.n_w
        c0 += b.n_z
    assert np.all(d[~mask] == 0)
    if not np.isfinite(r.lower):
        # A destabilising perturbation: I - M11 delta singular at w_c.
        M11 = _response(_abcd(usys.M), [r.critical_frequency])[0][:nz, :nw]
        assert abs(np.linalg.det(np.eye(nz) - M11 @ d)) < 1e-6
        return
    Mj = _response(_abcd(usys.M), [r.critical_frequency])
    g = np.linalg.svd(_fu(Mj, d, nz, nw)[0], compute_uv=False)[0]
    # Two evaluations of F_u at a nearly singular loop differ by about eps times the amplification
    # ||(I - M11 delta)^-1|| (1 + ||M11 delta||) of the rounding in I - M11 delta.
    X = np.eye(nz) - Mj[0, :nz, :nw] @ d
    kappa = np.linalg.norm(np.linalg.inv(X), 2) * (1 + np.linalg.norm(Mj[0, :nz, :nw] @ d, 2))
    assert g == pytest.approx(r.lower, rel=max(1e-7, 1e3 * np.finfo(float).eps * kappa))


def _check_real_substitution(usys, r):
    """The real-parameter values of delta substituted: the same gain at w_c (a third evaluation)."""
    if not np.isfinite(r.lower):
        return
    values, r0 = {}, 0
    for b in usys.blocks:
        assert b.kind == "real"
        values[b.name] = float(b.element.value(np.real(r.delta[r0, r0])))
        r0 += b.n_w
    sys = usys.substitute(values).nominal()
    g = np.linalg.svd(_response(_abcd(sys), [r.critical_frequency])[0], compute_uv=False)[0]
    assert g == pytest.approx(r.lower, rel=1e-6)


def _check_bounds(name, r, brute, must_certify, **case):
    assert r.lower <= r.upper * (1 + 1e-12)
    if np.isinf(brute):
        # A sample is unstable (or the disc is unbounded): no finite bound may be claimed.
        assert r.upper == np.inf, f"{name}: an unstable instance, but upper = {r.upper}"
        note("worst_case_gain", 1.0, family=name, brute="inf", **case)
        return
    if must_certify:
        assert r.fully_certified and np.isfinite(r.upper), (
            f"{name}: robustly stable by construction, but upper = {r.upper}, "
            f"fully_certified = {r.fully_certified}")
    if r.fully_certified:
        assert np.isfinite(r.upper)
        assert brute <= r.upper * (1 + _REL), f"{name}: brute force {brute} > upper {r.upper}"
        slack = (r.upper - brute) / r.upper
    else:
        assert r.upper == np.inf or r.upper >= r.lower
        slack = 1.0
    note("worst_case_gain", slack, family=name, lower=r.lower, upper=r.upper, brute=brute,
         width=r.upper / r.lower - 1 if r.lower > 0 else np.inf, **case)


# -- generators ----------------------------------------------------------------------------------
_zeta = st.floats(-5.0, -0.5).map(lambda e: 10.0**e)  # damping 1e-5 .. 0.3
_pct = st.floats(1.0, 30.0)


def _mode(name, w0, zeta, pct, zeta_pct=None, gain=1.0):
    """w^2 / (s^2 + 2 zeta w s + w^2) with an uncertain natural frequency (and damping)."""
    w = UReal(name, w0, percent=pct)
    z = UReal(name + "_z", zeta, percent=zeta_pct) if zeta_pct else zeta
    A = vstack([hstack([0.0, w]), hstack([-w, -2.0 * z * w])])
    return uss(A, vstack([0.0, gain * w]), [[1.0, 0.0]], [[0.0]])


def _omega_choice(draw):
    """None (default grid) or a coarse user grid (peaks fall between its points)."""
    if draw(st.booleans()):
        return None
    return np.logspace(-2, 2, draw(st.integers(15, 60)))


@st.composite
def modal_systems(draw):
    """Open-loop sums of one or two lightly damped modes with uncertain frequency (and damping)."""
    n_modes = draw(st.integers(1, 2))
    sys = 0
    for i in range(n_modes):
        w0 = draw(st.floats(0.3, 30.0))
        zeta = draw(_zeta)
        zpct = draw(st.one_of(st.none(), st.floats(5.0, 80.0)))
        m = _mode(f"w{i}", w0, zeta, draw(_pct), zpct, gain=draw(st.floats(0.2, 2.0)))
        sys = m if i == 0 else sys + m
    if draw(st.booleans()):
        sys = sys * control.tf([1.0], [1.0 / draw(st.floats(0.5, 50.0)), 1.0])  # a stable lag
    return sys, _omega_choice(draw)


def _loop_gain(draw, zeta, w0):
    """Controller gain: the loop gain kc / (2 zeta w0) at the resonance (where the phase passes
    -180 degrees) below 1/2, else the loop is unstable."""
    return draw(st.floats(0.05, 1.0)) * min(1.0, 2.0 * zeta * w0 / 2.0)


@st.composite
def integrator_loops(draw):
    """S or T of k / s times a mode (uncertain frequency, uncertain gain) under a lag controller."""
    w0 = draw(st.floats(1.0, 20.0))
    zeta = draw(_zeta)
    k = UReal("k", 1.0, percent=draw(st.floats(5.0, 50.0)))
    plant = k * control.tf([1.0], [1.0, 0.0]) * _mode("wm", w0, zeta, draw(_pct))
    kc = _loop_gain(draw, zeta, w0)
    tau = draw(st.floats(0.01, 1.0))
    C = control.tf([kc], [tau, 1.0])
    which = draw(st.sampled_from(["S", "T"]))
    L = plant * C
    sys = feedback(1, L) if which == "S" else feedback(L, 1)
    return sys, _omega_choice(draw)


@st.composite
def complex_loops(draw):
    """MATLAB's wcgain example generalised: 1/s (times a mode) plus additive or multiplicative
    unmodelled dynamics, under a lag controller; the sensitivity is 0 at w = 0."""
    b = draw(st.floats(0.05, 0.9))
    delta = UComplex("delta", bound=b)
    G0 = control.tf([1.0], [1.0, 0.0])
    if draw(st.booleans()):
        w0, zeta = draw(st.floats(2.0, 50.0)), draw(_zeta)
        G0 = G0 * control.tf([w0**2], [1.0, 2 * zeta * w0, w0**2])
    G = G0 + delta if draw(st.booleans()) else G0 * (1 + delta)
    C = control.tf([draw(st.floats(0.2, 4.0))], [draw(st.floats(0.005, 0.5)), 1.0])
    which = draw(st.sampled_from(["S", "S", "T"]))
    sys = feedback(1, G * C) if which == "S" else feedback(G * C, 1)
    return sys, _omega_choice(draw)


@st.composite
def mixed_loops(draw):
    """An uncertain mode (real frequency) with multiplicative complex uncertainty, in a loop."""
    w0, zeta = draw(st.floats(1.0, 20.0)), draw(_zeta)
    b = draw(st.floats(0.05, 0.5))
    P = control.tf([1.0], [1.0, 0.0]) * _mode("wm", w0, zeta, draw(_pct)) * (1 + UComplex("d", bound=b))
    kc = _loop_gain(draw, zeta, w0)
    C = control.tf([kc], [draw(st.floats(0.01, 1.0)), 1.0])
    return feedback(1, P * C), _omega_choice(draw)


# -- brute force ---------------------------------------------------------------------------------
def _real_samples(usys, rng, n_random):
    """Parameter values: the box vertices and centre lines, a grid and uniform random points."""
    blocks = list(usys.blocks)
    nb = len(blocks)
    per = {1: 41, 2: 9, 3: 5, 4: 3}.get(nb, 3)
    axes = [np.linspace(-1.0, 1.0, per)] * nb
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, nb)
    pts = np.vstack([grid, rng.uniform(-1.0, 1.0, (n_random, nb))])
    return blocks, pts


def _real_brute(usys, rng, n_random=20):
    blocks, pts = _real_samples(usys, rng, n_random)

    def peak(q):
        vals = {b.name: float(b.element.value(np.clip(qi, -1.0, 1.0))) for b, qi in
                zip(blocks, q, strict=True)}
        return _peak_gain(usys.substitute(vals).nominal())

    best, qbest = -np.inf, None
    for q in pts:
        g, _ = peak(q)
        if g > best:
            best, qbest = g, q
        if np.isinf(g):
            return np.inf
    # Local ascent from the worst sample (coordinate steps, shrinking).
    step = 2.0 / (max(len(pts) ** (1.0 / len(blocks)), 2.0))
    while step > 1e-4:
        moved = False
        for i in range(len(blocks)):
            for sgn in (-1.0, 1.0):
                q = qbest.copy()
                q[i] = np.clip(q[i] + sgn * step, -1.0, 1.0)
                g, _ = peak(q)
                if np.isinf(g):
                    return np.inf
                if g > best:
                    best, qbest, moved = g, q, True
        if not moved:
            step *= 0.4
    return best


def _complex_brute(usys, rng):
    """Exact disc worst case per frequency (one complex scalar) on a dense grid, refined."""
    abcd = _abcd(usys.M)
    poles = np.linalg.eigvals(abcd[0])
    w = _dense_grid(poles)
    vals = _disc_worst(_response(abcd, w))
    if not np.all(np.isfinite(vals)):
        return np.inf, np.inf
    m11 = np.abs(_response(abcd, w)[:, 0, 0]).max()
    best, _ = _refine_peak(lambda x: _disc_worst(_response(abcd, x)), w, vals)
    return best, m11


def _mixed_brute(usys, rng):
    """Real parameter on a grid, the remaining complex scalar by the exact disc worst case."""
    real = [b for b in usys.blocks if b.kind == "real"]
    assert len(real) == 1
    b = real[0]
    best = 0.0
    for q in np.concatenate([np.linspace(-1.0, 1.0, 41), rng.uniform(-1, 1, 20)]):
        sub = usys.substitute({b.name: float(b.element.value(q))})
        abcd = _abcd(sub.M)
        poles = np.linalg.eigvals(abcd[0])
        if poles.real.max() >= 0:
            return np.inf
        g, _ = _complex_brute(sub, rng)
        if np.isinf(g):
            return np.inf
        best = max(best, g)
    return best


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
# -- the harnesses -------------------------------------------------------------------------------
@falsify(4)
@given(modal_systems(), st.integers(0, 2**31 - 1))
def test_modal_systems_bounds_hold(case, seed):
    usys, omega = case
    r = _run(usys, omega)
    _check_perturbation(usys, r)
    _check_real_substitution(usys, r)
    brute = _real_brute(usys, np.random.default_rng(seed))
    # Positive uncertain frequencies and dampings: robustly stable, the worst case is finite.
    _check_bounds("modal", r, brute, must_certify=True, grid="default" if omega is None else omega.size)


@pytest.mark.extended  # make test-all / make falsify; make test keeps a cheaper test of the same path
@falsify(4)
@given(integrator_loops(), st.integers(0, 2**31 - 1))
def test_integrator_loops_bounds_hold(case, seed):
    usys, omega = case
    assume(np.linalg.eigvals(_abcd(usys.nominal())[0]).real.max() < 0)
    r = _run(usys, omega)
    _check_perturbation(usys, r)
    _check_real_substitution(usys, r)
    brute = _real_brute(usys, np.random.default_rng(seed))
    _check_bounds("integrator", r, brute, must_certify=False,
                  grid="default" if omega is None else omega.size)


@falsify(6)
@given(complex_loops(), st.integers(0, 2**31 - 1))
def test_complex_loops_bounds_hold(case, seed):
    usys, omega = case
    assume(np.linalg.eigvals(_abcd(usys.nominal())[0]).real.max() < 0)
    r = _run(usys, omega)
    _check_perturbation(usys, r)
    brute, m11 = _complex_brute(usys, np.random.default_rng(seed))
    _check_bounds("complex", r, brute, must_certify=bool(m11 <= 0.9),
                  grid="default" if omega is None else omega.size)
    if np.isfinite(r.lower):
        # One complex scalar: the worst case at w_c is the disc's, and the lower bound attains it.
        Mj = _response(_abcd(usys.M), [r.critical_frequency])
        assert r.lower <= _disc_worst(Mj)[0] * (1 + _REL)


@falsify(3)
@given(mixed_loops(), st.integers(0, 2**31 - 1))
def test_mixed_loops_bounds_hold(case, seed):
    usys, omega = case
    assume(np.linalg.eigvals(_abcd(usys.nominal())[0]).real.max() < 0)
    r = _run(usys, omega)
    _check_perturbation(usys, r)
    brute = _mixed_brute(usys, np.random.default_rng(seed))
    _check_bounds("mixed", r, brute, must_certify=False,
                  grid="default" if omega is None else omega.size)


def test_wcgain_documentation_example():
    # MATLAB wcgain doc: G = tf(1,[1 0]) + ultidyn('delta',[1 1],'bound',0.4), C = pid(2,0,-0.04,0.02)
    # (= 2 / (0.02 s + 1)), S = feedback(1, G*C): worst-case peak gain about 5.1 at about 10.6 rad/s.
    # S(0) = 0 for every delta (the integrator): the bound must survive the zero-gain frequency.
    S = feedback(1, (control.tf([1.0], [1.0, 0.0]) + UComplex("delta", bound=0.4))
                 * control.tf([2.0], [0.02, 1.0]))
    r = _run(S, None)
    assert r.fully_certified and np.isfinite(r.upper)
    exact, _ = _complex_brute(S, None)
    assert exact == pytest.approx(5.1042, abs=1e-4)
    assert r.lower <= exact * (1 + _REL) <= r.upper * (1 + 2 * _REL)
    assert r.lower == pytest.approx(exact, rel=1e-6)
    # Width 0.1 % (MATLAB reports 0.2 % on its examples; the issue asks for < 1 %).
    assert r.upper / r.lower - 1 < 2e-3
    assert r.critical_frequency == pytest.approx(10.546, rel=1e-3)
    _check_perturbation(S, r)
