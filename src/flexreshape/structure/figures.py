"""Mode-shape figure of the analytical model (paper Fig. 9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .assembly import assemble
from .modal import modal_analysis
from .mode_kinds import shape_kinds
from .parameters import CALIBRATED, TestbedParameters

__all__ = ["mode_shapes", "mode_shape_figure", "classify_modes"]


def mode_shapes(params: TestbedParameters = CALIBRATED, n_modes: int = 6):
    """Plate deflection of the lowest modes on the node grid.

    Returns
    -------
    freqs_hz : ndarray (n_modes,)
    X, Y : ndarray (ny + 1, nx + 1)
        Node coordinates (m).
    W : ndarray (n_modes, ny + 1, nx + 1)
        Mass-normalised deflection w of every node (clamped nodes 0).
    z : ndarray (n_modes, 2)
        Proof-mass displacements z1, z2 in the same normalisation.
    model : StructuralModel
    """
    model = assemble(params)
    basis = modal_analysis(model.M, model.K, n_modes)
    mesh = model.plate.mesh
    nxn, nyn = mesh.n_nodes_x, mesh.n_nodes_y
    full = np.zeros((n_modes, nxn * nyn * 3))
    n_plate = model.plate.M.shape[0]
    full[:, model.plate.free] = basis.Phi[:n_plate].T
    W = full[:, 0::3].reshape(n_modes, nyn, nxn)
    xy = mesh.node_xy()
    X, Y = xy[:, 0].reshape(nyn, nxn), xy[:, 1].reshape(nyn, nxn)
    z = basis.Phi[[model.dofs["z1"], model.dofs["z2"]]].T
    return basis.frequencies_hz, X, Y, W, z, model


def classify_modes(W, z, params: TestbedParameters = CALIBRATED) -> list[str]:
    """Name each mode as in Fig. 9: ``bending k``, ``torsion k`` or ``actuator, in/out of phase``.

    The kind is :func:`~flexreshape.structure.mode_kinds.shape_kinds`'s (the rule the reference
    model uses); bending and torsion modes are numbered in frequency order, an actuator mode says
    whether its proof masses move together.

    Parameters
    ----------
    W, z
        As returned by :func:`mode_shapes` (mass-normalised).
    params : TestbedParameters
        The proof masses of the model the shapes come from.
    """
    names, count = [], {"bending": 0, "torsion": 0}
    for kind, zi in zip(shape_kinds(W, z, params.m1, params.m2), np.asarray(z), strict=True):
        if kind == "actuator":
            names.append("actuator, in phase" if zi[0] * zi[1] > 0 else "actuator, out of phase")
        else:
            count[kind] += 1
            names.append(f"{kind} {count[kind]}")
    return names


def mode_shape_figure(path, params: TestbedParameters = CALIBRATED, n_modes: int = 6, *,
                      formats=None) -> tuple[Path, ...]:
    """Write the mode shapes of the undamped analytical model as a figure file (paper Fig. 9).

    Parameters
    ----------
    path : str or Path
        The figure file (its suffix is replaced by each format's).
    params : TestbedParameters
    n_modes : int
        Number of modes shown (paper: the six below 110 Hz).
    formats : str, sequence of str or None
        Figure formats (:func:`~flexreshape.figure_files.save_figure`; None: ``path``'s suffix).

    Returns
    -------
    tuple of Path
        The files written, one per format.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ..figure_files import figure_style, save_figure

    with figure_style():
        return save_figure(_mode_shape_figure(plt, params, n_modes), path, formats)


def _mode_shape_figure(plt, params, n_modes):

    f, X, Y, W, z, model = mode_shapes(params, n_modes)
    names = classify_modes(W, z, params)
    cols = 3
    rows = int(np.ceil(n_modes / cols))
    fig = plt.figure(figsize=(4.2 * cols, 3.6 * rows))
    xy = model.plate.mesh.node_xy()
    for i in range(n_modes):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        scale = 0.03 / np.abs(W[i]).max()  # 3 cm peak deflection for display
        ax.plot_surface(100 * Y, 100 * X, 100 * scale * W[i], cmap="coolwarm", linewidth=0,
                        antialiased=True, alpha=0.9)
        for j, (name, colour) in enumerate((("P1", "tab:green"), ("P2", "tab:orange"))):
            n = model.nodes[name]
            wp = scale * W[i].ravel()[n]
            ax.plot([100 * xy[n, 1]] * 2, [100 * xy[n, 0]] * 2,
                    [100 * wp, 100 * (wp + scale * z[i, j])], color=colour, lw=2,
                    label=f"proof mass {j + 1}" if i == 0 else None)
        e = model.nodes["E"]
        ax.scatter([100 * xy[e, 1]], [100 * xy[e, 0]], [100 * scale * W[i].ravel()[e]],
                   color="k", s=15, label="mirror node E" if i == 0 else None)
        ax.set_title(f"({i + 1}) {names[i]}: {f[i]:.1f} Hz")
        ax.set_xlabel("y (cm)", labelpad=8)
        ax.set_ylabel("x (cm)", labelpad=12)
        # the deflection is scaled to a 3 cm peak for display: its numbers would mean nothing
        ax.set_zlabel("w (scaled)", labelpad=-8)
        ax.set_zticklabels([])
        half = round(100 * float(np.abs(X).max()))
        ax.set_yticks([-half, half] if half else [0])
        ax.set_box_aspect((7, 1.5, 2))
        ax.view_init(elev=22, azim=-60)
    fig.legend(loc="lower center", ncol=3)
    fig.suptitle("Mode shapes of the undamped analytical model (cf. paper Fig. 9)")
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return fig
