"""EsaTestbed: the digital twin of the ESA plate testbed."""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import scipy.linalg as la
import scipy.signal as sg

from ..structure.parameters import CALIBRATED, TestbedParameters
from .noise import NoiseGenerator, NoiseLevels, colouring_filter
from .plant import DiscretePlant, truth_plant
from .recording import Recording, RecordingWriter, read_recording
from .simulate import (
    LinearController,
    LoopHistory,
    SimState,
    closed_loop_chunk_linear,
    closed_loop_chunk_object,
    open_loop_chunk,
    sections_from_plant,
)

__all__ = ["EsaTestbed", "perturb_parameters", "linear_controller"]

# Parameters perturbed for the truth (relative); misalignments get a random sign and size.
_PERTURBED = ("E", "thickness", "rho", "m1", "m2", "mc1", "mc2", "Jc1", "Jc2", "a1", "a2",
              "k1", "k2", "c1", "c2", "m_L", "J_L", "beta_M", "beta_K")


def perturb_parameters(p: TestbedParameters, rng: np.random.Generator,
                       relative: float = 0.03) -> TestbedParameters:
    """Truth parameters: each of a set of physical parameters scaled by 1 + relative * N(0, 1).

    The normal draws are clipped to +-2 so that no parameter moves by more than 2 * relative.
    The misalignment couplings r_psi, r_zL become r * U(-1, 1) (eq. 12: delta in [-1, 1]).

    Parameters
    ----------
    p : TestbedParameters
        Nominal parameters.
    rng : numpy.random.Generator
    relative : float
        Standard deviation of the relative perturbation, in [0, 0.25].

    Returns
    -------
    TestbedParameters

    Raises
    ------
    ValueError
        If relative is outside [0, 0.25].
    """
    if not 0.0 <= relative <= 0.25:
        raise ValueError(f"perturb_parameters: relative must lie in [0, 0.25], got {relative!r}")
    changes = {}
    for name in _PERTURBED:
        v = getattr(p, name)
        f = 1.0 + relative * np.clip(rng.standard_normal(np.shape(v)), -2.0, 2.0)
        changes[name] = tuple(np.asarray(v) * f) if isinstance(v, tuple) else float(v * f)
    changes["r_psi"] = p.r_psi * rng.uniform(-1, 1)
    changes["r_zL"] = p.r_zL * rng.uniform(-1, 1)
    return p.replace(**changes)


def linear_controller(K0, K1=None) -> LinearController:
    """LinearController from two discrete control.StateSpace (or (A, B, C, D) tuples).

    K(alpha) = K0 + alpha K1 on the matrices; one input (y), two outputs (coil voltages).
    K0 may also be an object with attributes A0, A1, B0, B1, C0, C1, D0, D1 (for instance
    ``runtime.LPVController(...).matrices``); then K1 must be None.

    Raises
    ------
    ValueError
        If the shapes differ or are not 1 input, 2 outputs.
    """
    def mats(K):
        if isinstance(K, control.StateSpace):
            return [np.atleast_2d(np.asarray(M, float)) for M in (K.A, K.B, K.C, K.D)]
        A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in K)
        return [A, B, C, D]

    if K1 is None and all(hasattr(K0, f"{X}{i}") for X in "ABCD" for i in "01"):
        K0, K1 = ([getattr(K0, f"{X}{i}") for X in "ABCD"] for i in "01")
    m0 = mats(K0)
    m1 = [np.zeros_like(M) for M in m0] if K1 is None else mats(K1)
    for M0, M1 in zip(m0, m1, strict=True):
        if M0.shape != M1.shape:
            raise ValueError(f"linear_controller: K0 and K1 matrices differ in shape {M0.shape} vs {M1.shape}")
    n = m0[0].shape[0]
    if m0[1].shape != (n, 1) or m0[2].shape != (2, n) or m0[3].shape != (2, 1):
        raise ValueError(
            "linear_controller: expected 1 input (y) and 2 outputs (u1, u2), got B "
            f"{m0[1].shape}, C {m0[2].shape}, D {m0[3].shape}"
        )
    return LinearController(m0[0], m1[0], m0[1], m1[1], m0[2], m1[2], m0[3], m1[3])


class EsaTestbed:
    """The twin: truth plant, disturbances, 2 kHz sampled experiments written to disk.

    Build it with ``EsaTestbed.default(seed=...)`` (the ESA plate) or
    ``EsaTestbed.from_structure(path, seed=...)`` (any structure file). The truth parameters differ from
    ``nominal`` by a few percent (seeded); identification starts from ``nominal``.

    Attributes
    ----------
    nominal, truth : TestbedParameters
    plant : DiscretePlant
        Truth plant, every mode below f_max_hz, ZOH at fs.
    levels : NoiseLevels
    fs : float
        Sampling frequency (Hz).
    u_limit_v : float
        Coil-voltage limit (V): commands are clipped to +-u_limit_v.
    seed : int
    structure : StructureSpec or None
        The structure file the twin was built from (``from_structure``), else None.
    """

    def __init__(self, nominal: TestbedParameters, truth: TestbedParameters, *, seed: int = 0,
                 levels: NoiseLevels | None = None, fs: float = 2000.0, u_limit_v: float = 1.0,
                 f_max_hz: float = 1500.0):
        if not fs > 0:
            raise ValueError(f"EsaTestbed: fs must be positive (Hz), got {fs!r}")
        if not u_limit_v > 0:
            raise ValueError(f"EsaTestbed: u_limit_v must be positive (V), got {u_limit_v!r}")
        self.nominal, self.truth = nominal, truth
        self.seed = int(seed)
        self.levels = levels or NoiseLevels()
        self.fs = float(fs)
        self.u_limit_v = float(u_limit_v)
        self.plant: DiscretePlant = truth_plant(truth, fs=self.fs, f_max_hz=f_max_hz)
        self.sections = sections_from_plant(self.plant)
        self._Ar, self._Br, self._Cr = self.plant.real_form()
        self.a_g_scale = self.levels.vibration_rms_rad / self._vibration_rms_per_unit()
        g50 = self.frequency_response(np.array([self.levels.mains_hz]))[0, 0, :2]
        self.pickup_amplitude_v = np.sqrt(2) * self.levels.pickup_rms_rad / abs(g50.sum())
        self._runs = 0
        self.structure = None

    def __repr__(self):
        modes = ", ".join(f"{f:.1f}" for f in self.plant.modes_hz[:6])
        return (f"EsaTestbed(seed={self.seed}, fs={self.fs:g} Hz, u_limit_v={self.u_limit_v:g}, "
                f"{self.plant.modes_hz.size} truth modes up to {self.plant.modes_hz[-1]:.0f} Hz, "
                f"first six: {modes} Hz)")

    @classmethod
    def default(cls, seed: int = 0, *, perturbation: float = 0.03, **kwargs) -> EsaTestbed:
        """The default twin: nominal = CALIBRATED, truth = nominal perturbed with this seed.

        Parameters
        ----------
        seed : int
            Seeds the truth parameters and, per experiment, the disturbances.
        perturbation : float
            Relative standard deviation of the truth parameter perturbation.
        **kwargs
            levels, fs, u_limit_v, f_max_hz of the constructor.
        """
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
        truth = perturb_parameters(CALIBRATED, rng, perturbation)
        return cls(CALIBRATED, truth, seed=seed, **kwargs)

    @classmethod
    def from_structure(cls, spec=None, seed: int = 0) -> EsaTestbed:
        """The twin of a structure file: nominal = its parameters, truth = them perturbed.

        ``EsaTestbed.from_structure(load_structure(), seed)`` (the ESA plate's file) equals
        ``EsaTestbed.default(seed)``: the same nominal and truth parameters, noise levels,
        sampling, limit and truth plant.

        Parameters
        ----------
        spec : StructureSpec, str or Path, optional
            A loaded structure file or the path of one (default: the ESA plate's,
            ``flexreshape/structures/esa_plate.toml``).
        seed : int
            Seeds the truth parameters and, per experiment, the disturbances.

        Returns
        -------
        EsaTestbed

        Raises
        ------
        StructureFileError
            If a path is given and the file cannot be used (see ``load_structure``).
        TypeError
            If spec is neither a StructureSpec nor a path.
        """
        from ..structure.structure_file import StructureSpec, load_structure

        if spec is None or isinstance(spec, str | Path):
            spec = load_structure(spec)
        if not isinstance(spec, StructureSpec):
            raise TypeError(f"EsaTestbed.from_structure: spec must be a StructureSpec or a path, "
                            f"got {type(spec).__name__}")
        tw = spec.twin
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
        truth = perturb_parameters(spec.params, rng, tw.perturbation)
        tb = cls(spec.params, truth, seed=seed, levels=NoiseLevels(**tw.noise), fs=tw.fs,
                 u_limit_v=tw.u_limit_v, f_max_hz=tw.f_max_hz)
        tb.structure = spec
        return tb

    # -- models -------------------------------------------------------------------------------
    def frequency_response(self, f_hz) -> np.ndarray:
        """Truth discrete frequency response from [u1, u2, a_g] to y, shape (n_f, 1, 3)."""
        z = np.exp(2j * np.pi * np.asarray(f_hz, float) / self.fs)
        n = self._Ar.shape[0]
        out = np.empty((z.size, 1, 3), complex)
        for i, zi in enumerate(z):
            out[i] = self._Cr @ la.solve(zi * np.eye(n) - self._Ar, self._Br)
        return out

    def _vibration_rms_per_unit(self) -> float:
        sos = colouring_filter(self.levels, self.fs)
        Af, Bf, Cf, Df = sg.zpk2ss(*sg.sos2zpk(sos))
        Ap, Bp, Cp = self._Ar, self._Br[:, 2:3], self._Cr
        nf, npl = Af.shape[0], Ap.shape[0]
        A = np.block([[Af, np.zeros((nf, npl))], [Bp @ Cf, Ap]])
        B = np.vstack([Bf, Bp @ Df])
        C = np.hstack([np.zeros((1, nf)), Cp])
        P = la.solve_discrete_lyapunov(A, B @ B.T)
        return float(np.sqrt((C @ P @ C.T)[0, 0]))

    def _noise(self, seed):
        if seed is None:
            self._runs += 1
            seed = [self.seed, 1, self._runs]
        rng = np.random.default_rng(np.random.SeedSequence(np.atleast_1d(seed).tolist()))
        return NoiseGenerator(self.levels, self.fs, self.a_g_scale, self.pickup_amplitude_v, rng)

    # -- experiments --------------------------------------------------------------------------
    def open_loop(self, u, *, out=None, chunk: int = 2**16, seed=None,
                  meta: dict | None = None) -> Recording:
        """Open-loop experiment: apply coil voltages u and record y at fs.

        Parameters
        ----------
        u : array_like, shape (n_samples, 2)
            Requested coil voltages (V); clipped to +-u_limit_v.
        out : str or Path, optional
            Recording directory, written chunk by chunk (see recording.py). Without it the
            recording is kept in memory only.
        chunk : int
            Samples per chunk.
        seed : int or sequence, optional
            Disturbance seed; by default a fresh one derived from the testbed seed per run.
        meta : dict, optional
            Extra metadata stored with the recording.

        Returns
        -------
        Recording
            y (rad) includes vibration, pickup, sensor noise and bias.

        Raises
        ------
        ValueError
            If u is not (n, 2) finite, or chunk is not a positive integer.
        """
        u = _check_signal("EsaTestbed.open_loop", "u", u, 2)
        chunk = _check_chunk("EsaTestbed.open_loop", chunk)
        noise = self._noise(seed)
        state = SimState.zero(self.sections.n_modes)
        writer = self._writer(out, "open_loop", seed, meta)
        ys, us = [], []
        for k0 in range(0, u.shape[0], chunk):
            uk = u[k0:k0 + chunk]
            a_g, p, sensor = noise.next(uk.shape[0])
            ua = np.clip(uk, -self.u_limit_v, self.u_limit_v)
            y = open_loop_chunk(self.sections, state, np.column_stack([ua + p, a_g])) + sensor
            self._emit(writer, ys, us, y, ua, uk, np.full(y.size, np.nan))
        return self._finish(writer, out, ys, us, u, np.full(u.shape[0], np.nan), "open_loop")

    def closed_loop(self, controller, r, alpha=0.0, *, out=None, chunk: int = 2**14,
                    seed=None, meta: dict | None = None) -> Recording:
        """Closed-loop experiment with a discrete controller in the loop (2 kHz, one-sample delay).

        At sample k the sensor gives y[k]; the coil command u[k] = limit(r[k] + uc[k-1]) uses the
        controller output computed from the previous measurement; the controller then computes
        uc[k] from (y[k], alpha[k]).

        Parameters
        ----------
        controller : object with ``.step(y, alpha) -> u`` (2 volts), or LinearController, or a
            pair (K0, K1) of discrete control.StateSpace (K(alpha) = K0 + alpha K1 on the
            matrices, sampled at fs). The linear forms use an exact vectorised solver.
        r : array_like, shape (n_samples, 2)
            Reference voltages (V) added to the controller output.
        alpha : float or array_like, shape (n_samples,)
            Scheduling parameter per sample.
        out, chunk, seed, meta
            As in open_loop.

        Returns
        -------
        Recording

        Raises
        ------
        ValueError
            If r or alpha have the wrong shape, or the controller is not usable.
        """
        r = _check_signal("EsaTestbed.closed_loop", "r", r, 2)
        n = r.shape[0]
        alpha = np.broadcast_to(np.asarray(alpha, float), (n,)).copy() if np.ndim(alpha) == 0 \
            else _check_signal("EsaTestbed.closed_loop", "alpha", alpha, None)
        if alpha.shape != (n,):
            raise ValueError(f"EsaTestbed.closed_loop: alpha must have shape ({n},), got {alpha.shape}")
        chunk = _check_chunk("EsaTestbed.closed_loop", chunk)
        K = None
        if isinstance(controller, LinearController):
            K = controller
        elif isinstance(controller, (tuple, list)) and len(controller) == 2:
            K = linear_controller(*controller)
        elif not callable(getattr(controller, "step", None)):
            raise ValueError(
                "EsaTestbed.closed_loop: controller must have .step(y, alpha), be a "
                f"LinearController or a (K0, K1) pair, got {type(controller).__name__}"
            )
        noise = self._noise(seed)
        hist = LoopHistory.zero(self.sections.n_modes, K.n_states if K else 0, alpha[0])
        writer = self._writer(out, "closed_loop", seed, meta)
        ys, us = [], []
        for k0 in range(0, n, chunk):
            rk, ak = r[k0:k0 + chunk], alpha[k0:k0 + chunk]
            a_g, p, sensor = noise.next(rk.shape[0])
            if K is not None:
                y, u = closed_loop_chunk_linear(self.sections, hist, K, rk, p, a_g, sensor, ak,
                                                self.u_limit_v)
            else:
                y, u = closed_loop_chunk_object(self.sections, hist, controller, rk, p, a_g,
                                                sensor, ak, self.u_limit_v)
            self._emit(writer, ys, us, y, u, rk, ak)
        return self._finish(writer, out, ys, us, r, alpha, "closed_loop")

    def noise_record(self, n_samples: int, **kwargs) -> Recording:
        """Open-loop record with zero inputs: the environmental-noise phase of Fig. 2a."""
        return self.open_loop(np.zeros((int(n_samples), 2)), **kwargs)

    # -- helpers ------------------------------------------------------------------------------
    def _writer(self, out, kind, seed, meta):
        if out is None:
            return None
        info = {"kind": kind, "testbed_seed": self.seed, "noise_seed": seed,
                "u_limit_v": self.u_limit_v, "truth": self.truth.as_dict(), **(meta or {})}
        return RecordingWriter(out, self.fs, info)

    @staticmethod
    def _emit(writer, ys, us, y, u, r, alpha):
        if writer is not None:
            writer.write(y, u, r, alpha)
        ys.append(y)
        us.append(u)

    def _finish(self, writer, out, ys, us, r, alpha, kind) -> Recording:
        if writer is not None:
            writer.close()
            return read_recording(Path(out))
        return Recording(self.fs, np.concatenate(ys), np.vstack(us), np.asarray(r, float),
                         np.asarray(alpha, float), True, {"kind": kind})


def _check_signal(func, name, x, cols):
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{func}: {name} must be a numeric array, got {type(x).__name__}") from None
    want = (a.ndim == 2 and a.shape[1] == cols) if cols else a.ndim == 1
    if not want or a.shape[0] < 1:
        shape = f"(n_samples, {cols})" if cols else "(n_samples,)"
        raise ValueError(f"{func}: {name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{func}: {name} contains NaN or Inf")
    return a


def _check_chunk(func, chunk):
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 4:
        raise ValueError(f"{func}: chunk must be an integer >= 4, got {chunk!r}")
    return int(chunk)
