"""The tight skewed-mu bound at a peak frequency against a cvxpy LMI bisection."""

import numpy as np
from lmi_reference import lmi_mu_upper

from flexreshape.analysis.mu_structure import parse_blk
from flexreshape.analysis.mu_upper import CERT_SLACK, certify
from flexreshape.analysis.worst_case import _GAP, _perf_structure, _PerformanceSweep
from flexreshape.analysis.worst_case_upper import PASS, SkewedBound


def _lmi_passes(M, full_blk, nz, gamma):
    Mm = M.copy()
    Mm[nz:, :] /= gamma
    return lmi_mu_upper(Mm, full_blk, rel_tol=1e-4) <= 1.0


def _lmi_skewed_bound(M, full_blk, nz, lo, hi, rel_tol=1e-3):
    """Bisection over gamma on the LMI mu upper bound of diag(I, I/gamma) M <= 1 inside [lo, hi]."""
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if _lmi_passes(M, full_blk, nz, mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


def test_peak_bound_with_repeated_real_scalar_matches_lmi_bisection():
    # The pipeline's shape: repeated real scalars, complex scalars, one performance output and two
    # performance inputs (a 2 x 1 full block, padded to 2 x 2).
    rng = np.random.default_rng(3)
    blk = np.array([[-3, 0], [1, 0]])
    ny, nu = 1, 2
    nz, nw = parse_blk(blk, None).shape
    M = rng.standard_normal((nz + ny, nw + nu)) + 1j * rng.standard_normal((nz + ny, nw + nu))
    M[:nz, :nw] *= 0.5 / np.linalg.norm(M[:nz, :nw], 2)  # robustly stable
    st = _perf_structure(blk, ny, nu)
    # The nominal gain sigma_max(M22) is a lower bound of the worst-case gain: the start level.
    floor = np.linalg.svd(M[nz:, nw:], compute_uv=False)[0]
    sweep = _PerformanceSweep(SkewedBound(st), nz, [1.0], [M], (1 + _GAP) * floor)
    sweep.floor = floor
    sweep.peak_solve(0)
    g_cert, (Dz, Dw, G) = sweep.certified(0)
    Mg = M.copy()
    Mg[nz:, :] /= g_cert
    assert certify(Mg, Dz, Dw, G, PASS) <= CERT_SLACK
    # The LMI optimum lies between the nominal gain and our certified bound; bisect it there (the
    # LMI must pass at our bound, else the certificate above would be wrong).
    full_blk = np.vstack([blk, [[nu, ny]]])
    assert _lmi_passes(M, full_blk, nz, g_cert * (1 + 1e-3))
    lo, hi = _lmi_skewed_bound(M, full_blk, nz, floor, g_cert * (1 + 1e-3))
    assert g_cert >= lo * (1 - 1e-6)
    assert g_cert <= hi * (1 + 5e-3)
