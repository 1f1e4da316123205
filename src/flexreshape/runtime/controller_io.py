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

import inspect
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexreshape.errors import ArgumentError, ControllerFileError, DimensionError, NotStableError
from flexreshape.runtime.controller import LPVController
from flexreshape.runtime.exact import TustinExactController
from flexreshape.runtime.lpv import AffineStateSpace
from flexreshape.runtime.tustin import TustinLPV, _exact_matrices, _row_col_scales, tustin_lpv

__all__ = ["ControllerFile", "write_controller_json", "load_controller_json"]

FORMAT = "flexreshape-controller"
VERSION = 1

#: Accepted ranges of the safety limits, (lo, hi, reason); ``load_controller_json`` documents them.
LIMIT_RANGES = {
    "u_limit_v": (0.0, 1.0, "the testbed's +-1 V command limit at the amplifier input"),
    "rms_limit_v": (0.0, 0.1, "the coil's 0.1 V RMS damage limit, paper section 3.1 item 4"),
    "rms_window_s": (0.0, 10.0, "short against the coil's thermal time"),
}
#: Sample times accepted, s: [lo, hi).
DT_RANGE_S = (1e-6, 2.5e-3)
#: Scheduling interval every design of this project covers (paper: |alpha| <= 1).
DESIGN_ALPHA_RANGE = (-1.0, 1.0)
#: Relative deviation allowed between the stored discrete part and its recomputed recorded fit.
REFIT_TOL = 1e-8
#: Relative matrix error allowed against the exact Tustin transform when no fit is recorded.
TUSTIN_TOL = 0.1
# alphas of the consistency checks on scheduling.range
_N_CHECK_ALPHAS = 41
# What the writer records for limits it is not given: the runtime controller's defaults.
_DEFAULT_LIMITS = {k: v.default for k, v in inspect.signature(LPVController.__init__).parameters.items()
                   if k in ("u_limit_v", "rms_limit_v", "rms_window_s", "alpha_policy")}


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
    checks : dict
        What the loader measured when the file has both parts: ``tustin_matrix_error`` (the discrete
        part against the exact Tustin transform on the scheduling range), ``refit_deviation`` (against
        the recomputed recorded fit), ``discrete_spectral_radius`` (max over the range) and
        ``affine_unstable_alpha`` (an alpha where Ad is unstable but the continuous part is stable,
        or None).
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
    checks: dict = field(default_factory=dict)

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
        ArgumentError
            On an unknown realisation.
        ControllerFileError
            On ``"tustin_exact"`` when the file holds no continuous matrices.
        NotStableError
            On ``"affine"`` when the discrete part is unstable where the continuous one is stable.
        """
        kwargs = {k: v for k, v in self.limits.items() if k in ("u_limit_v", "rms_limit_v", "rms_window_s", "alpha_policy")}
        kwargs["alpha_range"] = self.alpha_range
        kwargs.update(overrides)
        kind = realisation or self.discretisation.get("realisation", "affine")
        if kind == "affine":
            if self.checks.get("affine_unstable_alpha") is not None:
                raise NotStableError(
                    f"the discrete (affine) part is unstable at alpha = "
                    f"{self.checks['affine_unstable_alpha']:g} where the continuous controller is stable; "
                    f"run realisation 'tustin_exact'"
                )
            return LPVController(self.discrete, None, **kwargs)
        if kind == "tustin_exact":
            if self.continuous is None:
                raise ControllerFileError("realisation 'tustin_exact' needs the continuous matrices, the file has none")
            return TustinExactController(self.continuous, None, self.discrete.dt, **kwargs)
        raise ArgumentError(f"realisation must be 'affine' or 'tustin_exact', got {kind!r}")


def _mats(K: AffineStateSpace, j: str) -> dict:
    return {key: getattr(K, key + j).tolist() for key in "ABCD"}


def _names(arg: str, given, count: int, default: str) -> list[str]:
    if given is None:
        return [f"{default}{i + 1}" for i in range(count)]
    items = [given] * count if isinstance(given, str) else list(given)
    if len(items) != count or not all(isinstance(s, str) for s in items):
        raise DimensionError(f"{arg} must be a string or {count} strings, got {given!r}")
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
    """Write ``controller.json``, the controller file a real-time target loads (docs/runtime.md).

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
        JSON-serialisable extras; ``limits`` overrides the controller's.  Limits given by neither
        are written with ``LPVController``'s defaults, so the file states every limit.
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
    DimensionError
        On inconsistent dimensions between discrete and continuous, or wrong name/unit counts.
    ArgumentError
        On a continuous ``discrete`` or non-serialisable extras.
    ControllerFileError
        On content that ``load_controller_json`` would refuse (limits outside their ranges, a discrete part that is not the Tustin transform
        of the continuous one, ...).  The file is written to a temporary name, checked and renamed,
        so an existing file is replaced only by a valid one.

    References
    ----------
    Paper eqs. (23)-(24).
    """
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
        Kd = AffineStateSpace.from_statespace(*discrete, discrete=True)
    else:
        raise TypeError(
            f"discrete must be a TustinLPV, LPVController, AffineStateSpace or (Kd0, Kd1), got {type(discrete).__name__}"
        )
    if not Kd.is_discrete:
        raise ArgumentError("discrete must be a discrete-time controller, got a continuous one")
    Kc = None
    if continuous is not None:
        Kc = AffineStateSpace.coerce(continuous, discrete=False, name="continuous")
        dc = (Kc.nstates, Kc.ninputs, Kc.noutputs)
        dd = (Kd.nstates, Kd.ninputs, Kd.noutputs)
        if dc != dd:
            raise DimensionError(f"continuous must have the dimensions of discrete {dd}, got {dc}")
    lim = {**_DEFAULT_LIMITS, **lim, **(limits or {})}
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
                _names("input_names", input_names, Kd.ninputs, "y"),
                _names("input_units", input_units or "rad", Kd.ninputs, ""),
                strict=True,
            )
        ],
        "outputs": [
            {"name": n, "unit": u}
            for n, u in zip(
                _names("output_names", output_names, Kd.noutputs, "u"),
                _names("output_units", output_units or "V", Kd.noutputs, ""),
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
        raise ArgumentError(f"limits/discretisation/metadata must be finite JSON values ({exc})") from None
    p = Path(path)
    # Atomic: a temporary file in the same directory, checked by the loader, then renamed, so a
    # reader never sees a half-written controller and a refused one never replaces a good one.
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text + "\n")
        try:
            load_controller_json(tmp)
        except ValueError as exc:
            reason = str(exc).split(f"{tmp}: ", 1)[-1]
            raise ControllerFileError(f"refusing to write {p}: {reason}") from None
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p


def _fail(where: str, msg: str):
    raise ControllerFileError(f"{where}: {msg}")


def _number(where: str, field: str, value) -> float:
    """A JSON number (not a bool or a string) as a finite float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(where, f"{field} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # a JSON integer beyond the float range
        v = float("inf")
    if not np.isfinite(v):
        _fail(where, f"{field} = {str(value)[:40]} is not finite")
    return v


def _in_range(where: str, field: str, value, lo: float, hi: float, unit: str, why: str, *, open_lo: bool = True) -> float:
    v = _number(where, field, value)
    ok = (lo < v if open_lo else lo <= v) and v <= hi
    if not ok:
        left = "(" if open_lo else "["
        _fail(where, f"{field} = {v:g} {unit} is outside {left}{lo:g}, {hi:g}] {unit} ({why})")
    return v


def _section(where: str, doc: dict, key: str, *, required: bool) -> dict | None:
    if key not in doc or doc[key] is None:
        if required:
            _fail(where, f"'{key}' is missing")
        return None
    if not isinstance(doc[key], dict):
        _fail(where, f"'{key}' must be a JSON object, got {type(doc[key]).__name__}")
    return doc[key]


def _read_affine(where: str, name: str, block, dt) -> AffineStateSpace:
    if not isinstance(block, dict) or "K0" not in block or "K1" not in block:
        _fail(where, f"'{name}' must hold 'K0' and 'K1'")
    mats = {}
    for j in "01":
        part = block[f"K{j}"]
        for key in "ABCD":
            field = f"{name}.K{j}.{key}"
            if not isinstance(part, dict) or key not in part:
                _fail(where, f"{field} is missing")
            if isinstance(part[key], (str, bool)) or part[key] is None:
                _fail(where, f"{field} must be a matrix (list of rows of numbers), got {part[key]!r}")
            try:
                arr = np.array(part[key], dtype=float)
            except (TypeError, ValueError):
                _fail(where, f"{field} must be a matrix (list of rows of numbers of equal length)")
            if arr.ndim == 1 and arr.size == 0:
                arr = arr.reshape(0, 0)
            if arr.ndim != 2:
                _fail(where, f"{field} must be a matrix (list of rows), got an array of shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                _fail(where, f"{field} holds NaN or Infinity")
            mats[key + j] = arr
    # Empty dimensions (a static controller) lose their shape in JSON lists; restore them.
    n = mats["A0"].shape[0]
    m = mats["D0"].shape[1]
    p = mats["D0"].shape[0]
    for j in "01":
        for key, shape in (("A", (n, n)), ("B", (n, m)), ("C", (p, n))):
            if mats[key + j].size == 0:
                mats[key + j] = np.zeros(shape)
    try:
        return AffineStateSpace(dt=dt, **mats)
    except ValueError as exc:
        _fail(where, f"'{name}' matrices are inconsistent: {exc}")


def _signals(where: str, doc: dict, key: str, count: int, unit: str | None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    items = doc.get(key)
    if items is None:
        _fail(where, f"'{key}' is missing")
    if not isinstance(items, list) or not all(isinstance(s, dict) for s in items):
        _fail(where, f"'{key}' must be a list of {{'name', 'unit'}} objects")
    if len(items) != count:
        _fail(where, f"'{key}' lists {len(items)} signals but the matrices have {count}")
    names, units = [], []
    for i, s in enumerate(items):
        for f in ("name", "unit"):
            if not isinstance(s.get(f), str) or not s[f].strip():
                _fail(where, f"{key}[{i}].{f} must be a non-empty string, got {s.get(f)!r}")
        if unit is not None and s["unit"] != unit:
            _fail(where, f"{key}[{i}].unit = {s['unit']!r}, expected {unit!r} (the limits are in {unit})")
        names.append(s["name"])
        units.append(s["unit"])
    return tuple(names), tuple(units)


def _interval(where: str, field: str, value) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        _fail(where, f"{field} must be a pair [lo, hi], got {value!r}")
    lo, hi = (_number(where, f"{field}[{i}]", v) for i, v in enumerate(value))
    if not lo <= hi:
        _fail(where, f"{field} = [{lo:g}, {hi:g}] must have lo <= hi")
    return lo, hi


def _limits(where: str, limits: dict, dt: float) -> dict:
    unknown = sorted(set(limits) - set(LIMIT_RANGES) - {"alpha_policy"})
    if unknown:
        _fail(where, f"limits.{unknown[0]} is not a known limit (known: {sorted([*LIMIT_RANGES, 'alpha_policy'])})")
    out = {}
    for key, (lo, hi, why) in LIMIT_RANGES.items():
        if key not in limits:
            _fail(where, f"limits.{key} is missing")
        unit = "s" if key.endswith("_s") else "V"
        if key == "rms_window_s":
            lo = dt
            why = why + f"; at least one sample, {dt:g} s"
        out[key] = _in_range(where, f"limits.{key}", limits[key], lo, hi, unit, why, open_lo=key != "rms_window_s")
    if "alpha_policy" not in limits:
        _fail(where, "limits.alpha_policy is missing")
    if limits["alpha_policy"] not in ("clip", "fault"):
        _fail(where, f"limits.alpha_policy = {limits['alpha_policy']!r}, expected 'clip' or 'fault'")
    out["alpha_policy"] = limits["alpha_policy"]
    return out


def _spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _abscissa(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real)) if A.size else -np.inf


def _tustin_consistency(where: str, Kd: AffineStateSpace, Kc: AffineStateSpace, alpha_range, disc: dict) -> dict:
    """Compare the discrete part with the Tustin transform of the continuous one (see the loader)."""
    T = Kd.dt
    n = Kc.nstates
    lo, hi = alpha_range
    alphas = np.linspace(lo, hi, _N_CHECK_ALPHAS)
    try:
        S_ex = np.stack([_exact_matrices(Kc, a, T) for a in alphas])
    except (np.linalg.LinAlgError, ValueError):
        _fail(where, f"continuous: I - T/2 A(alpha) is singular in scheduling.range [{lo:g}, {hi:g}] "
                     f"(a controller pole at s = 2/T has no Tustin transform)")
    row, col = _row_col_scales(S_ex, n)
    scale = row[:, None] * col[None, :]
    ref = np.array([max(np.linalg.norm(S * scale, 2), 1e-300) for S in S_ex])
    S_file = np.stack([Kd.system_matrix(a) for a in alphas])
    error = float(np.max([np.linalg.norm((Sf - Se) * scale, 2) for Sf, Se in zip(S_file, S_ex, strict=True)] / ref))
    checks = {"tustin_matrix_error": error}
    fit = disc.get("affine_fit")
    recorded = disc.get("matrix_error")
    if recorded is not None:
        recorded = _number(where, "discretisation.matrix_error", recorded)
        if recorded < 0:
            _fail(where, f"discretisation.matrix_error = {recorded:g} is negative")
    if disc.get("method") == "tustin" and fit in ("lstsq", "linearised"):
        fit_range = disc.get("fit_alpha_range", [lo, hi])
        flo, fhi = _interval(where, "discretisation.fit_alpha_range", fit_range)
        # (the least-squares line through Chebyshev nodes hardly depends on their number: 3 and 33
        # nodes give the 17-node fit to 6e-11 on the paper-like controller, inside REFIT_TOL)
        try:
            refit = tustin_lpv(Kc, dt=T, method=fit, alpha_range=(flo, fhi))
        except ValueError as exc:
            _fail(where, f"continuous: its Tustin transform cannot be formed ({exc})")
        S_fit = np.stack([refit.discrete.system_matrix(a) for a in alphas])
        dev = float(np.max([np.linalg.norm((Sf - Sr) * scale, 2) for Sf, Sr in zip(S_file, S_fit, strict=True)] / ref))
        checks["refit_deviation"] = dev
        if dev > REFIT_TOL:
            _fail(where, f"discrete: the matrices differ from the {fit!r} Tustin fit of the continuous part by "
                         f"{dev:.3g} (relative, tolerance {REFIT_TOL:g}): the discrete part is not the recorded "
                         f"discretisation of the continuous one")
        if recorded is not None and abs(recorded - refit.matrix_error) > 1e-6 * max(refit.matrix_error, 1e-9):
            _fail(where, f"discretisation.matrix_error = {recorded:.6g} but the recorded fit of the continuous "
                         f"part has {refit.matrix_error:.6g}")
    else:
        limit = TUSTIN_TOL if recorded is None else min(TUSTIN_TOL, recorded * (1 + 1e-6) + 1e-12)
        if error > limit:
            what = f"the recorded matrix_error {recorded:.3g}" if recorded is not None and recorded < TUSTIN_TOL else f"{TUSTIN_TOL:g}"
            _fail(where, f"discrete: differs from the Tustin transform of the continuous part by {error:.3g} "
                         f"(relative, on scheduling.range), more than {what}")
    # Tustin maps the open left half-plane into the unit disc: where the continuous controller is
    # stable, so is its exact transform.  An affine fit that is not has left the design.
    rho = np.array([_spectral_radius(Kd.A0 + a * Kd.A1) for a in alphas])
    absc = np.array([_abscissa(Kc.A0 + a * Kc.A1) for a in alphas])
    bad = np.flatnonzero((absc < 0) & (rho >= 1))
    checks["discrete_spectral_radius"] = float(np.max(rho)) if rho.size else 0.0
    checks["affine_unstable_alpha"] = float(alphas[bad[0]]) if bad.size else None
    return checks


def _loop_record(where: str, disc: dict, realisation: str) -> None:
    """The closed-loop check the file records, if any, must be stable for the realisation that runs."""
    keys = ["loop_spectral_radius",
            "exact_loop_spectral_radius" if realisation == "tustin_exact" else "affine_fit_loop_spectral_radius"]
    for key in keys:
        if key not in disc:
            continue
        vals = disc[key] if isinstance(disc[key], list) else [disc[key]]
        for i, v in enumerate(vals):
            r = _number(where, f"discretisation.{key}[{i}]", v)
            if not 0 <= r < 1:
                _fail(where, f"discretisation.{key}[{i}] = {r:g}: the recorded closed loop of the "
                             f"{realisation!r} controller is unstable (spectral radius >= 1)")
    if "loop_stable" in disc and disc["loop_stable"] is not True:
        _fail(where, f"discretisation.loop_stable = {disc['loop_stable']!r}: the recorded closed-loop check failed")
    for key in ("exact_loop_rel_error", "affine_fit_loop_rel_error"):
        if key in disc:
            v = _number(where, f"discretisation.{key}", disc[key])
            if v < 0:
                _fail(where, f"discretisation.{key} = {v:g} is negative")


def load_controller_json(path) -> ControllerFile:
    """Load a ``controller.json`` written by ``write_controller_json`` and check it.

    The file drives the coils of the testbed, so it is refused (``ValueError`` naming the file and
    the field) unless it is physically sane and consistent with itself:

    - ``discrete.sample_time_s`` in [1 us, 2.5 ms): the Nyquist frequency must lie above the 200 Hz
      band of the design's loop check (and above ``discretisation.loop_check_f_max_hz`` when
      recorded); the testbed samples at 2 kHz (paper §3.1: T = 0.5 ms, the autocollimator's rate).
    - ``limits.u_limit_v`` in (0, 1] V: the testbed's +-1 V command limit at the amplifier input
      (the twin's ``EsaTestbed.u_limit_v``, docs/validation.md).  The dSPACE DAC and the Kepco
      BOP-100 amplifiers of the paper's Fig. 1 would pass more; 1 V is already ten times the coil's
      RMS budget.
    - ``limits.rms_limit_v`` in (0, 0.1] V: "the RMS of the input voltage must stay below 0.1 V to
      avoid damage to the coil" (paper §3.1, item 4).
    - ``limits.rms_window_s`` in [T, 10] s: at least one sample, and short against the coil's
      thermal time (a longer window lets a longer overload through before the watchdog trips).
    - ``limits.alpha_policy`` ``"clip"`` or ``"fault"``; no unknown keys in ``limits``.
    - ``scheduling.range`` within [-1, 1], the range every design of this project covers (paper
      §3.1: |alpha| <= 1; ``design_controller`` refuses alphas outside it), and within
      ``discretisation.fit_alpha_range`` when recorded.
    - ``outputs[i].unit`` is ``"V"`` (the limits are in volts); names and units are strings; the
      input and output lists match the matrices.
    - ``continuous`` and ``discrete`` have the same numbers of states, inputs and outputs.
    - When both are present, the discrete part is the Tustin transform of the continuous one:
      with a recorded ``tustin_lpv`` fit (``discretisation.method = "tustin"``, ``affine_fit``
      ``"lstsq"`` or ``"linearised"``, on ``fit_alpha_range``) the fit is recomputed and the stored matrices must equal it to a relative 1e-8 (and a
      recorded ``matrix_error`` must be the fit's); otherwise the stored
      matrices must lie within the relative matrix error 0.1 of the exact frozen-alpha Tustin
      matrices on ``scheduling.range`` (or within a smaller recorded ``matrix_error``).  With
      ``realisation = "affine"`` (the discrete part runs) Ad(alpha) must be stable wherever the
      continuous controller is (Tustin preserves stability).
    - ``realisation = "tustin_exact"`` needs the continuous part.
    - A recorded closed-loop check (``discretisation.loop_spectral_radius``,
      ``exact_loop_spectral_radius`` or ``affine_fit_loop_spectral_radius`` for the realisation that
      runs, ``loop_stable``) must be stable.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ControllerFile
        ``.controller()`` builds the ``LPVController``; ``.checks`` holds the measured consistency.

    Raises
    ------
    ControllerFileError
        If the file is not readable JSON, not a flexreshape controller file of a supported version,
        or fails any check above; the message names the file and the field.
    FileNotFoundError
        If ``path`` does not exist.

    References
    ----------
    Paper eqs. (23)-(24), §3.1 item 4.
    """
    where = str(path)
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{where} does not exist")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        _fail(where, f"is not valid JSON ({exc}); a truncated or damaged file?")
    except (UnicodeDecodeError, OSError) as exc:
        _fail(where, f"cannot be read as text ({type(exc).__name__}: {exc})")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        _fail(where, f"is not a '{FORMAT}' file (format={doc.get('format') if isinstance(doc, dict) else None!r})")
    if doc.get("version") != VERSION:
        _fail(where, f"unsupported version {doc.get('version')!r}, expected {VERSION}")

    disc = _section(where, doc, "discrete", required=True)
    if "sample_time_s" not in disc:
        _fail(where, "discrete.sample_time_s is missing")
    dt = _number(where, "discrete.sample_time_s", disc["sample_time_s"])
    if not DT_RANGE_S[0] <= dt < DT_RANGE_S[1]:
        _fail(where, f"discrete.sample_time_s = {dt:g} s is outside [{DT_RANGE_S[0]:g}, {DT_RANGE_S[1]:g}) s "
                     f"(Nyquist must lie above the 200 Hz band of the design; the testbed runs at 2 kHz)")
    Kd = _read_affine(where, "discrete", disc, dt)
    cont = _section(where, doc, "continuous", required=False)
    Kc = None
    if cont is not None:
        if cont.get("time_unit", "s") != "s":
            _fail(where, f"continuous.time_unit = {cont['time_unit']!r}, expected 's'")
        Kc = _read_affine(where, "continuous", cont, None)
        dd = (Kd.nstates, Kd.ninputs, Kd.noutputs)
        dc = (Kc.nstates, Kc.ninputs, Kc.noutputs)
        if dd != dc:
            _fail(where, f"discrete has (states, inputs, outputs) = {dd} but continuous has {dc}")

    sched = _section(where, doc, "scheduling", required=True)
    if "range" not in sched:
        _fail(where, "scheduling.range is missing")
    lo, hi = _interval(where, "scheduling.range", sched["range"])
    if lo < DESIGN_ALPHA_RANGE[0] or hi > DESIGN_ALPHA_RANGE[1]:
        _fail(where, f"scheduling.range = [{lo:g}, {hi:g}] is outside [{DESIGN_ALPHA_RANGE[0]:g}, "
                     f"{DESIGN_ALPHA_RANGE[1]:g}], the alphas the design covers (paper: |alpha| <= 1)")
    discretisation = _section(where, doc, "discretisation", required=False) or {}
    if "fit_alpha_range" in discretisation:
        flo, fhi = _interval(where, "discretisation.fit_alpha_range", discretisation["fit_alpha_range"])
        if lo < flo or hi > fhi:
            _fail(where, f"scheduling.range = [{lo:g}, {hi:g}] is outside discretisation.fit_alpha_range = "
                         f"[{flo:g}, {fhi:g}], where the discrete part was fitted")
    if "loop_check_f_max_hz" in discretisation:
        f_max = _number(where, "discretisation.loop_check_f_max_hz", discretisation["loop_check_f_max_hz"])
        if not 0 < f_max < 0.5 / dt:
            _fail(where, f"discretisation.loop_check_f_max_hz = {f_max:g} Hz is not in (0, {0.5 / dt:g}) Hz, "
                         f"the band below Nyquist at sample_time_s = {dt:g} s")
    realisation = discretisation.get("realisation", "affine")
    if realisation not in ("affine", "tustin_exact"):
        _fail(where, f"discretisation.realisation = {realisation!r}, expected 'affine' or 'tustin_exact'")
    if realisation == "tustin_exact" and Kc is None:
        _fail(where, "discretisation.realisation = 'tustin_exact' needs the 'continuous' matrices, the file has none")

    input_names, input_units = _signals(where, doc, "inputs", Kd.ninputs, None)
    output_names, output_units = _signals(where, doc, "outputs", Kd.noutputs, "V")
    limits_doc = _section(where, doc, "limits", required=True)
    limits = _limits(where, limits_doc, dt)
    metadata = _section(where, doc, "metadata", required=False) or {}

    checks: dict = {}
    if Kc is not None:
        checks = _tustin_consistency(where, Kd, Kc, (lo, hi), discretisation)
        if realisation == "affine" and checks["affine_unstable_alpha"] is not None:
            _fail(where, f"discrete: Ad(alpha) is unstable at alpha = {checks['affine_unstable_alpha']:g} where the "
                         f"continuous controller is stable, and the file runs the discrete part (realisation 'affine')")
    _loop_record(where, discretisation, realisation)
    return ControllerFile(
        discrete=Kd,
        continuous=Kc,
        alpha_range=(lo, hi),
        input_names=input_names,
        input_units=input_units,
        output_names=output_names,
        output_units=output_units,
        limits=limits,
        discretisation=dict(discretisation),
        metadata=dict(metadata),
        checks=checks,
    )
