"""Plants for the synthesis tests: COMPleib problems and small random generalized plants."""

from pathlib import Path

import control
import numpy as np
import scipy.io

# the COMPleib problems the tests use, copied from COMPleib 1.1 (Leibfritz 2004; data/compleib/SOURCE.md)
COMPLEIB = Path(__file__).parent / "data" / "compleib"


def compleib_plant(name):
    """COMPleib problem as a hinfsyn-partitioned StateSpace (convention in SOURCE.md), ny, nu."""
    d = scipy.io.loadmat(COMPLEIB / f"{name}.mat")
    A, B1, B, C1, C, D11, D12, D21 = (np.atleast_2d(d[k]).astype(float)
                                      for k in ("A", "B1", "B", "C1", "C", "D11", "D12", "D21"))
    ny, nu = C.shape[0], B.shape[1]
    P = control.ss(A, np.hstack([B1, B]), np.vstack([C1, C]),
                   np.block([[D11, D12], [D21, np.zeros((ny, nu))]]))
    return P, ny, nu


def random_plant(seed, n=4, nw=2, nz=2, ny=1, nu=1, shift=0.5):
    """A stable random generalized plant with D12 = [0; I], D21 = [0, I] (a regular H-inf problem)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + shift) * np.eye(n)
    B1 = np.hstack([rng.standard_normal((n, nw)), np.zeros((n, ny))])
    B2 = rng.standard_normal((n, nu))
    C1 = np.vstack([rng.standard_normal((nz, n)), np.zeros((nu, n))])
    C2 = rng.standard_normal((ny, n))
    D12 = np.vstack([np.zeros((nz, nu)), np.eye(nu)])
    D21 = np.hstack([np.zeros((ny, nw)), np.eye(ny)])
    D11 = np.zeros((nz + nu, nw + ny))
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                      np.block([[D11, D12], [D21, np.zeros((ny, nu))]]))
