"""``controller.json``: the continuous and discrete matrices of K(alpha), units, sample time, limits.

Layout (format ``"flexreshape-controller"``, version 1)::

    {
      "format": "flexreshape-controller", "version": 1,
      "structure": "K(alpha) = K0 + alpha*K1 on the state-space matrices (A, B, C, D)",
      "scheduling": {"name": "alpha", "range": [-1.0, 1.0]},
      "inputs":  [{"name": "y", "unit": "rad"}],
      "outputs": [{"name": "u1", "unit": "V"}, {"name": "u2", "unit": "V"}],
      "continuous": {"time_unit": "s", "K0": {"A": .., "B": .., "C": .., "D": ..}, "K1": {..}},
      "discrete": {"sample_time_s": 0.0005, "K0": {..}, "K1": {..}},
      "discretisation": {"method": "tustin", "affine_fit": "lstsq", "matrix_error": ..,
                         "realisation": "affine" | "tustin_exact"},
      "limits": {"u_limit_v": .., "rms_limit_v": .., "rms_window_s": .., "alpha_policy": ".."},
      "metadata": {..}
    }

Floats are written with Python's shortest round-trip repr, so loading gives the identical matrices.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexreshape.runtime.controller import LPVController
from flexreshape.runtime.exact import TustinExactController
from flexreshape.runtime.lpv import AffineStateSpace
from flexreshape.runtime.tustin import TustinLPV

__all__ = ["ControllerFile", "write_controller_json", "load_controller_json"]

FORMAT = "flexreshape-controller"
VERSION = 1


@dataclass(frozen=True)
class ControllerFile:
    """Content of a ``controller.json``.

    Attributes
    ----------
    discrete : AffineStateSpace
        Kd(alpha), sample time ``discrete.dt`` in s.
    continuous : AffineStateSpace or None
        K(alpha) in continuous time, if the file holds it.
    alpha_range : tuple of float
    input_names, input_units, output_names, output_units : tuple of str
    limits : dict
        ``u_limit_v``, ``rms_limit_v``, ``rms_window_s``, ``alpha_policy`` (those present).
    discretisation : dict
    metadata : dict
    """

    discrete: AffineStateSpace
    continuous: AffineStateSpace | None
    alpha_range: tuple[float, float]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    limits: dict = field(default_factory=dict)
    discretisation: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)

    @property
    def sample_time_s(self) -> float:
        return self.discrete.dt

    def controller(self, realisation: str | None = None, **overrides) -> LPVController:
        """The runtime controller with the stored matrices and limits (keyword arguments override).

        Parameters
        ----------
        realisation : {"affine", "tustin_exact"} or None
            ``"affine"``: ``LPVController`` on the discrete Kd0 + alpha Kd1; ``"tustin_exact"``:
            ``TustinExactController`` on the continuous matrices (needs them in the file).  None: as
            recorded in the file's ``discretisation.realisation`` (default ``"affine"``).

        Raises
        ------
        ValueError
            On an unknown realisation, or ``"tustin_exact"`` without continuous matrices.
        """
        kwargs = {k: v for k, v in self.limits.items() if k in ("u_limit_v", "rms_limit_v", "rms_window_s", "alpha_policy")}
        kwargs["alpha_range"] = self.alpha_range
        kwargs.update(overrides)
        kind = realisation or self.discretisation.get("realisation", "affine")
        if kind == "affine":
            return LPVController(self.discrete, None, **kwargs)
        if kind == "tustin_exact":
            if self.continuous is None:
                raise ValueError("ControllerFile.controller: realisation 'tustin_exact' needs the continuous matrices, the file has none")
            return TustinExactController(self.continuous, None, self.discrete.dt, **kwargs)
        raise ValueError(f"ControllerFile.controller: realisation must be 'affine' or 'tustin_exact', got {kind!r}")


def _mats(K: AffineStateSpace, j: str) -> dict:
    return {key: getattr(K, key + j).tolist() for key in "ABCD"}


def _names(func: str, arg: str, given, count: int, default: str) -> list[str]:
    if given is None:
        return [f"{default}{i + 1}" for i in range(count)]
    items = [given] * count if isinstance(given, str) else list(given)
    if len(items) != count or not all(isinstance(s, str) for s in items):
        raise ValueError(f"{func}: {arg} must be a string or {count} strings, got {given!r}")
    return items


def write_controller_json(
    path,
    discrete,
    *,
    continuous=None,
    input_names=None,
    input_units="rad",
    output_names=None,
    output_units="V",
    limits: dict | None = None,
    discretisation: dict | None = None,
    metadata: dict | None = None,
    alpha_range: tuple[float, float] | None = None,
) -> Path:
    """Write ``controller.json`` (design.md §6; issue 7 item 7).

    Parameters
    ----------
    path : str or Path
        Output file.
    discrete : TustinLPV, LPVController, AffineStateSpace, or tuple (Kd0, Kd1) of discrete StateSpace
        The discrete controller.  A ``TustinLPV`` also supplies the continuous controller and the
        discretisation record; an ``LPVController`` also supplies its limits and realisation (a
        ``TustinExactController`` also its continuous matrices).
    continuous : AffineStateSpace, tuple (K0, K1) of continuous StateSpace, or an object with
        ``K0``, ``K1`` attributes (``flexreshape.synthesis.LPVStateSpace``), optional
        The continuous controller (eq. 23), if not taken from a ``TustinLPV``.
    input_names, output_names : sequence of str, optional
        Signal names (default ``y1..``, ``u1..``).
    input_units, output_units : str or sequence of str
        Units per channel (default rad in, V out).
    limits, discretisation, metadata : dict, optional
        JSON-serialisable extras; ``limits`` overrides the controller's.
    alpha_range : (float, float), optional
        Scheduling interval (default: from the controller or TustinLPV, else (-1, 1)).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    TypeError
        If ``discrete`` is of an unsupported type.
    ValueError
        On inconsistent dimensions between discrete and continuous, a continuous ``discrete``,
        wrong name/unit counts, or non-serialisable extras.

    References
    ----------
    Paper eqs. (23)-(24).
    """
    func = "write_controller_json"
    lim: dict = {}
    disc_info: dict = {"method": "unknown"}
    rng = None
    if isinstance(discrete, TustinLPV):
        Kd = discrete.discrete
        continuous = discrete.continuous if continuous is None else continuous
        disc_info = {
            "method": "tustin",
            "affine_fit": discrete.method,
            "matrix_error": discrete.matrix_error,
            "fit_alpha_range": list(discrete.alpha_range),
        }
        rng = discrete.alpha_range
    elif isinstance(discrete, LPVController):
        Kd = discrete.matrices
        lim = discrete.limits
        rng = discrete.alpha_range
        disc_info["realisation"] = discrete.realisation
        if isinstance(discrete, TustinExactController):
            # Its discrete matrices are the least-squares affine fit; it runs on the continuous ones.
            disc_info.update(method="tustin", affine_fit="lstsq")
            continuous = discrete.continuous if continuous is None else continuous
    elif isinstance(discrete, AffineStateSpace):
        Kd = discrete
    elif isinstance(discrete, tuple) and len(discrete) == 2:
        Kd = AffineStateSpace.from_statespace(*discrete, discrete=True, func=func)
    else:
        raise TypeError(
            f"{func}: discrete must be a TustinLPV, LPVController, AffineStateSpace or (Kd0, Kd1), got {type(discrete).__name__}"
        )
    if not Kd.is_discrete:
        raise ValueError(f"{func}: discrete must be a discrete-time controller, got a continuous one")
    Kc = None
    if continuous is not None:
        Kc = AffineStateSpace.coerce(continuous, discrete=False, func=func, name="continuous")
        dc = (Kc.nstates, Kc.ninputs, Kc.noutputs)
        dd = (Kd.nstates, Kd.ninputs, Kd.noutputs)
        if dc != dd:
            raise ValueError(f"{func}: continuous must have the dimensions of discrete {dd}, got {dc}")
    lim.update(limits or {})
    disc_info.update(discretisation or {})
    lo, hi = alpha_range if alpha_range is not None else (rng if rng is not None else (-1.0, 1.0))
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "structure": "K(alpha) = K0 + alpha*K1 on the state-space matrices (A, B, C, D)",
        "scheduling": {"name": "alpha", "range": [float(lo), float(hi)]},
        "inputs": [
            {"name": n, "unit": u}
            for n, u in zip(
                _names(func, "input_names", input_names, Kd.ninputs, "y"),
                _names(func, "input_units", input_units or "rad", Kd.ninputs, ""),
                strict=True,
            )
        ],
        "outputs": [
            {"name": n, "unit": u}
            for n, u in zip(
                _names(func, "output_names", output_names, Kd.noutputs, "u"),
                _names(func, "output_units", output_units or "V", Kd.noutputs, ""),
                strict=True,
            )
        ],
        "continuous": None if Kc is None else {"time_unit": "s", "K0": _mats(Kc, "0"), "K1": _mats(Kc, "1")},
        "discrete": {"sample_time_s": Kd.dt, "K0": _mats(Kd, "0"), "K1": _mats(Kd, "1")},
        "discretisation": disc_info,
        "limits": lim,
        "metadata": metadata or {},
    }
    try:
        text = json.dumps(doc, indent=1, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{func}: limits/discretisation/metadata must be finite JSON values ({exc})") from None
    p = Path(path)
    p.write_text(text + "\n")
    return p


def _read_affine(func: str, where: str, block, dt) -> AffineStateSpace:
    if not isinstance(block, dict) or "K0" not in block or "K1" not in block:
        raise ValueError(f"{func}: '{where}' must hold 'K0' and 'K1'")
    mats = {}
    for j in "01":
        part = block[f"K{j}"]
        for key in "ABCD":
            if not isinstance(part, dict) or key not in part:
                raise ValueError(f"{func}: '{where}.K{j}' lacks matrix '{key}'")
            arr = np.array(part[key], dtype=float)
            if arr.ndim == 1 and arr.size == 0:
                arr = arr.reshape(0, 0)
            mats[key + j] = arr
    # Empty dimensions (a static controller) lose their shape in JSON lists; restore them.
    n = mats["A0"].shape[0] if mats["A0"].ndim == 2 else 0
    m = mats["D0"].shape[1]
    p = mats["D0"].shape[0]
    for j in "01":
        for key, shape in (("A", (n, n)), ("B", (n, m)), ("C", (p, n))):
            if mats[key + j].size == 0:
                mats[key + j] = np.zeros(shape)
    try:
        return AffineStateSpace(dt=dt, **mats)
    except ValueError as exc:
        raise ValueError(f"{func}: '{where}' matrices are inconsistent: {exc}") from None


def load_controller_json(path) -> ControllerFile:
    """Load a ``controller.json`` written by ``write_controller_json``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ControllerFile
        ``.controller()`` builds the ``LPVController``.

    Raises
    ------
    ValueError
        If the file is not a flexreshape controller file of a supported version, or its matrices
        are missing, inconsistent or non-finite.

    References
    ----------
    Paper eqs. (23)-(24).
    """
    func = "load_controller_json"
    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{func}: {path} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"{func}: {path} is not a '{FORMAT}' file (format={doc.get('format') if isinstance(doc, dict) else None!r})")
    if doc.get("version") != VERSION:
        raise ValueError(f"{func}: unsupported version {doc.get('version')!r}, expected {VERSION}")
    disc = doc.get("discrete")
    if not isinstance(disc, dict) or "sample_time_s" not in disc:
        raise ValueError(f"{func}: 'discrete' with 'sample_time_s' is required")
    Kd = _read_affine(func, "discrete", disc, float(disc["sample_time_s"]))
    Kc = None if doc.get("continuous") is None else _read_affine(func, "continuous", doc["continuous"], None)
    lo, hi = doc.get("scheduling", {}).get("range", [-1.0, 1.0])
    ins, outs = doc.get("inputs", []), doc.get("outputs", [])
    if len(ins) != Kd.ninputs or len(outs) != Kd.noutputs:
        raise ValueError(
            f"{func}: inputs/outputs lists ({len(ins)}, {len(outs)}) do not match the matrices ({Kd.ninputs}, {Kd.noutputs})"
        )
    return ControllerFile(
        discrete=Kd,
        continuous=Kc,
        alpha_range=(float(lo), float(hi)),
        input_names=tuple(s["name"] for s in ins),
        input_units=tuple(s["unit"] for s in ins),
        output_names=tuple(s["name"] for s in outs),
        output_units=tuple(s["unit"] for s in outs),
        limits=dict(doc.get("limits", {})),
        discretisation=dict(doc.get("discretisation", {})),
        metadata=dict(doc.get("metadata", {})),
    )
