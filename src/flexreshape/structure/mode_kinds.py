"""What each low mode of a structure is: first bending, actuator, torsion or higher bending.

The reference model (paper §3.1 item 3) treats modes by kind: the first bending mode is damped and
raised in frequency, the actuator modes and the higher bending modes are damped, torsion modes are
left alone. :func:`structure_modes` names the kind of each mode of the undamped FEM model from its
shape, so that the targets follow the structure rather than the ESA plate's frequency bands:

- **actuator**: more than half of the mode's kinetic energy (mass-normalised shape, phi^T M phi = 1)
  is in the two proof masses, ``m1 z1^2 + m2 z2^2 > 0.5``;
- **torsion**: the plate deflection is mostly antisymmetric across the width: the antisymmetric
  part ``(w(x) - w(-x)) / 2`` holds more than half of ``sum w^2`` over the nodes;
- **bending** otherwise; the lowest one is the first bending mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import assemble
from .modal import modal_analysis
from .parameters import TestbedParameters

__all__ = ["StructureModes", "structure_modes", "shape_kinds"]

KINDS = ("first bending", "actuator", "torsion", "bending")


@dataclass(frozen=True)
class StructureModes:
    """The kinds of the lowest FEM modes of a structure and the reference model's band.

    Attributes
    ----------
    frequencies_hz : tuple of float
        Undamped natural frequencies of the nominal model (Hz), ascending.
    kinds : tuple of str
        One of ``"first bending"``, ``"actuator"``, ``"torsion"``, ``"bending"`` per mode.
    first_bending_target_hz : float
        Target frequency of the first bending mode at alpha = 1 (Hz): its FEM frequency times the
        structure's ``first_bending_raise``, rounded to 0.01 Hz (ESA plate: 14.0).
    band_top_hz : float
        Top of the reference model's band (Hz): the FEM frequency of the second bending mode times
        ``band_top_ratio``, rounded to 0.1 Hz (ESA plate: 70.0).
    """

    frequencies_hz: tuple
    kinds: tuple
    first_bending_target_hz: float
    band_top_hz: float

    def kind_of(self, f_hz: float) -> str:
        """The kind of the FEM mode nearest to ``f_hz`` on a logarithmic frequency axis.

        Raises
        ------
        ValueError
            If ``f_hz`` is not a positive finite frequency.
        """
        if not (np.isscalar(f_hz) and np.isfinite(f_hz) and f_hz > 0):
            raise ValueError(f"StructureModes.kind_of: f_hz must be a positive frequency, got {f_hz!r}")
        k = int(np.argmin(np.abs(np.log(np.asarray(self.frequencies_hz)) - np.log(float(f_hz)))))
        return self.kinds[k]


def shape_kinds(W, z, m1: float, m2: float) -> list[str]:
    """``"actuator"``, ``"torsion"`` or ``"bending"`` for each mass-normalised mode shape (the rules of
    the module docstring).

    Parameters
    ----------
    W : ndarray (n_modes, n_nodes_y, n_nodes_x)
        Plate deflection at the nodes, columns ordered across the width (so ``W[:, :, ::-1]`` is the
        mirror image).
    z : ndarray (n_modes, 2)
        Proof-mass displacements z1, z2.
    m1, m2 : float
        Proof masses (kg).
    """
    W, z = np.asarray(W, dtype=float), np.asarray(z, dtype=float)
    anti = 0.5 * (W - W[:, :, ::-1])
    anti_share = (anti**2).sum(axis=(1, 2)) / np.maximum((W**2).sum(axis=(1, 2)), 1e-300)
    proof_share = m1 * z[:, 0] ** 2 + m2 * z[:, 1] ** 2
    return ["actuator" if pm > 0.5 else "torsion" if an > 0.5 else "bending"
            for pm, an in zip(proof_share, anti_share, strict=True)]


def structure_modes(params: TestbedParameters, *, first_bending_raise: float,
                    band_top_ratio: float, n_modes: int = 12) -> StructureModes:
    """Kinds of the ``n_modes`` lowest modes of the assembled model of ``params``.

    Parameters
    ----------
    params : TestbedParameters
        Nominal parameters (e.g. ``load_structure(path).params``).
    first_bending_raise, band_top_ratio : float
        The structure file's ``[reference]`` ratios, each > 1.
    n_modes : int
        Number of modes classified; at least one bending mode above the first must be among them.

    Returns
    -------
    StructureModes

    Raises
    ------
    ValueError
        If a ratio is not a finite number > 1, or the lowest ``n_modes`` modes hold no second
        bending mode (or the lowest mode is not a bending mode).

    References
    ----------
    Paper §3.1 item 3 and Fig. 9 (the kinds of the ESA plate's modes); eq. (18) for the modes.
    """
    for name, v in (("first_bending_raise", first_bending_raise), ("band_top_ratio", band_top_ratio)):
        if isinstance(v, bool) or not (np.isscalar(v) and np.isfinite(v) and v > 1):
            raise ValueError(f"structure_modes: {name} must be a finite number > 1, got {v!r}")
    model = assemble(params)
    basis = modal_analysis(model.M, model.K, n_modes)
    mesh = model.plate.mesh
    nxn, nyn = mesh.n_nodes_x, mesh.n_nodes_y
    n_plate = model.plate.M.shape[0]
    full = np.zeros((nxn * nyn * 3, n_modes))
    full[model.plate.free] = basis.Phi[:n_plate]
    W = np.moveaxis(full[0::3].reshape(nyn, nxn, n_modes), 2, 0)
    z = basis.Phi[[model.dofs["z1"], model.dofs["z2"]]].T
    kinds = shape_kinds(W, z, params.m1, params.m2)
    f = basis.frequencies_hz
    if kinds[0] != "bending":
        raise ValueError(f"structure_modes: the lowest mode ({f[0]:.3g} Hz) is a {kinds[0]} mode, "
                         f"not a bending mode; the reference model needs a first bending mode")
    kinds[0] = "first bending"
    second = [i for i, k in enumerate(kinds) if k == "bending"]
    if not second:
        raise ValueError(f"structure_modes: no second bending mode among the {n_modes} lowest modes "
                         f"(up to {f[-1]:.4g} Hz); pass a larger n_modes")
    return StructureModes(tuple(float(x) for x in f), tuple(kinds),
                          round(float(first_bending_raise * f[0]), 2),
                          round(float(band_top_ratio * f[second[0]]), 1))
