"""Natural frequencies of the bare Kirchhoff plate."""

from __future__ import annotations

import numpy as np

from .assembly import assemble
from .modal import modal_analysis
from .parameters import CALIBRATED
from .plate import PlateMesh, plate_matrices

__all__ = ["plate_frequencies"]


def plate_frequencies(length, width, thickness, E, nu, rho, nx, ny, n_modes=6,
                      clamped_edge="y0") -> np.ndarray:
    """Lowest natural frequencies of a bare rectangular Kirchhoff plate by the ACM FEM.

    Parameters
    ----------
    length : float
        Plate extent along y (m); with clamped_edge="y0" the edge y = 0 is clamped.
    width : float
        Plate extent along x (m).
    thickness, E, nu, rho : float
        Thickness (m), Young's modulus (Pa), Poisson's ratio, density (kg m^-3).
    nx, ny : int
        Numbers of elements along x (width) and y (length); the paper's plate is 8 x 56.
    n_modes : int
        Number of frequencies returned.
    clamped_edge : {"y0", "y1", "x0", "x1", "none"}
        Clamped edge; "none" is a free plate (its first three frequencies are the rigid modes, 0).

    Returns
    -------
    ndarray, shape (n_modes,)
        Natural frequencies (Hz), ascending.

    Raises
    ------
    ValueError
        If a physical parameter is not positive, nu is outside (-1, 0.5), nx or ny is not a
        positive integer, n_modes is out of range, or clamped_edge is unknown.

    References
    ----------
    Paper eq. (9); ACM element (Melosh 1963). Checked against Euler-Bernoulli beam theory and
    Leissa, A. W. (1973), The free vibration of rectangular plates, J. Sound Vib. 31(3), 257-293.
    """
    mesh = PlateMesh(length, width, nx, ny, clamped_edge)
    pm = plate_matrices(mesh, thickness, E, nu, rho)
    basis = modal_analysis(pm.M, pm.K, n_modes)
    return basis.frequencies_hz


def model_frequencies(params=None, n_modes: int = 6) -> np.ndarray:
    """Undamped natural frequencies (Hz) of the assembled testbed model (plate + PMAs + mirror).

    Parameters
    ----------
    params : TestbedParameters, optional
        Default: CALIBRATED (docs/testbed.md); paper: about 10.2, 35, 35, 45, 63 Hz and six modes
        below 110 Hz.
    n_modes : int

    Returns
    -------
    ndarray, shape (n_modes,)

    References
    ----------
    Paper eqs. (16), (18); Figs. 8-9.
    """
    model = assemble(CALIBRATED if params is None else params)
    return modal_analysis(model.M, model.K, n_modes).frequencies_hz
