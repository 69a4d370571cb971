"""EHA parameters (Table 1) as a frozen dataclass, and the presets that hold them.

Presets are TOML files in ``datasets/presets`` (shipped inside the wheel as
``fdtde/_data/presets``). A preset has a ``[plant]`` table (:class:`EhaParams`)
and a ``[sensors]`` table (:class:`SensorParams`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from fdtde._util.errors import UsageError

# Index of each field in the packed float64 vector the compiled kernels take.
PLANT_FIELDS = (
    "g_a",
    "g_b",
    "h_a",
    "h_b",
    "h_c",
    "k_t",
    "P_s",
    "f_c",
    "F_ext",
    "k_f",
    "Q_Li",
    "alpha",
    "u_max",
    "stroke",
    "overlap_v",
    "area_ratio",
    "charge_p",
    "load_k",
    "load_y",
    "friction_v",
)
(
    I_GA,
    I_GB,
    I_HA,
    I_HB,
    I_HC,
    I_KT,
    I_PS,
    I_FC,
    I_FEXT,
    I_KF,
    I_QLI,
    I_ALPHA,
    I_UMAX,
    I_STROKE,
    I_OVL,
    I_AR,
    I_PC,
    I_LK,
    I_LY,
    I_FV,
) = range(len(PLANT_FIELDS))
I_HD = len(PLANT_FIELDS)  # derived h_d = h_a / k_t, appended by pack()
I_PUMP = I_HD + 1  # 1.0 for a pump-controlled plant (kind = "pump"), else 0.0
N_PACKED = I_PUMP + 1

#: the plant kinds a preset's ``[plant] kind`` may name: the paper's valve-controlled eq. (6),
#: the bench-grade valve-controlled plant (a ``[bench]`` table), a pump-controlled EHA
KINDS = ("eq6", "bench", "pump")


@dataclass(frozen=True)
class EhaParams:
    """Parameters of the third-order EHA model, eq. (6)-(8), in SI units.

    The same normalized form describes a valve-controlled EHA (``kind`` ``eq6`` or ``bench``:
    the input gain is ``h_a·√(P_s − P_L·sign u)``) and a pump-controlled one (``kind = "pump"``:
    a motor-driven fixed-displacement pump, the input is the motor speed and the input gain is the
    constant ``h_a = h_d·D_p``); see docs/model.md, "Pump-controlled".

    Attributes
    ----------
    g_a, g_b : float
        ``A/m`` [m²/kg] and ``B/m`` [1/s].
    h_a, h_b, h_c : float
        ``4β_e k_t/V_c``, ``4β_e C_0/V_c`` [1/s], ``4β_e A/V_c`` [Pa/m].
    k_t : float
        Servo-valve flow gain; with ``h_a`` it gives ``h_d = h_a/k_t = 4β_e/V_c``.
    P_s : float
        Supply pressure [Pa].
    f_c, F_ext, k_f : float
        Coulomb friction, external load and viscous friction per unit mass, eq. (8).
    Q_Li : float
        Flow deviation of the matched disturbance ``d2 = h_d·Q_Li``.
    alpha : float
        The paper's fault evolution rate [1/s] (a default; faults carry their own).
    u_max : float
        Valve command saturation [V].
    stroke : float
        Half stroke [m], used by plausibility checks.
    overlap_v : float
        Valve dead band (spool overlap) in command units [V]: the valve passes flow for
        ``sign(u)·max(|u| − overlap_v, 0)``. 0 (eq. 6, the paper's) is an ideal valve; a bench
        preset states its valve's overlap (data sheet or ``fdtde identify``), and the control
        law adds it back (:func:`fdtde.estimation.fbl.invert`).
    area_ratio : float
        ``A_B/A_A`` of a single-rod cylinder (1: double rod, the paper's): the load pressure is
        ``P_L = P_A − area_ratio·P_B`` (force over the cap-side area).
    charge_p : float
        Pump-controlled: the charge (pre-charge) pressure the low-pressure chamber sits at [Pa].
    load_k, load_y : float
        A position-dependent external load per unit mass: ``load_k·max(y − load_y, 0)``
        [N/(kg·m)] beyond the travel ``load_y`` [m] (0: none, the paper's).
    friction_v : float
        Speed scale of the Coulomb term ``f_c·tanh(ẏ/friction_v)`` [m/s]; 1 is Remark 2's
        ``tanh(x2)`` (linear at mm/s speeds), a real seal's is ~1e-3.
    kind : str
        ``eq6``, ``bench`` or ``pump`` (:data:`KINDS`). For ``pump``: ``u`` is the motor speed in
        the log's unit (rpm on the shipped ``real-eha``), ``k_t`` the pump's flow per unit of it
        (``D_p·η_v``), ``h_a = h_d·k_t``, ``u_max`` the speed limit and ``P_s`` the relief pressure
        (the highest a chamber can reach; it bounds plausibility, not the flow).
    """

    g_a: float
    g_b: float
    h_a: float
    h_b: float
    h_c: float
    k_t: float
    P_s: float
    f_c: float
    F_ext: float
    k_f: float
    Q_Li: float
    alpha: float = 8.0
    u_max: float = 10.0
    stroke: float = 0.025
    overlap_v: float = 0.0
    area_ratio: float = 1.0
    charge_p: float = 0.0
    load_k: float = 0.0
    load_y: float = 0.0
    friction_v: float = 1.0
    kind: str = "eq6"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise UsageError(f"plant kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        for f in fields(self):
            if f.name == "kind":
                continue
            v = getattr(self, f.name)
            if not np.isfinite(v):
                raise UsageError(f"plant parameter {f.name} = {v} is not finite")
        for name in ("g_a", "h_a", "k_t", "P_s", "u_max", "friction_v"):
            if getattr(self, name) <= 0:
                raise UsageError(f"plant parameter {name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.overlap_v < self.u_max:
            raise UsageError(f"plant parameter overlap_v must be in [0, u_max), got {self.overlap_v}")
        if not 0.0 < self.area_ratio <= 1.0:
            raise UsageError(f"plant parameter area_ratio (A_B/A_A) must be in (0, 1], got {self.area_ratio}")

    @property
    def pump(self) -> bool:
        """True for a pump-controlled plant (``kind = "pump"``)."""
        return self.kind == "pump"

    @property
    def command_unit(self) -> str:
        """The command's unit: a valve's is a voltage (``V``), a pump's a motor speed (``rpm``)."""
        return "rpm" if self.pump else "V"

    @property
    def command_key(self) -> str:
        """The suffix of a command index's name in results: ``v`` or ``rpm`` (``rms_effort_v``, ``rms_effort_rpm``)."""
        return self.command_unit.lower()

    def load_pressure(self, p1: Any, p2: Any) -> Any:
        """``P_L = P_A − area_ratio·P_B`` from the chamber pressures [Pa].

        Parameters
        ----------
        p1, p2 : float or ndarray
            Chamber A (cap side) and B pressures [Pa].

        Returns
        -------
        float or ndarray
            ``p1 − p2`` itself for a double-rod cylinder (bit for bit).
        """
        if self.area_ratio == 1.0:
            return p1 - p2
        return p1 - self.area_ratio * p2

    @property
    def h_d(self) -> float:
        """``4β_e/V_c = h_a/k_t`` [Pa/m³]."""
        return self.h_a / self.k_t

    def physical_problems(self) -> list[str]:
        """Parameters no real actuator has (negative damping, leakage, stiffness or friction).

        Returns
        -------
        list of str
            One line per problem; empty for a physical parameter set.
        """
        return [
            f"{k} = {getattr(self, k):.3g} is negative"
            for k in ("g_b", "h_b", "h_c", "k_f", "f_c", "load_k")
            if getattr(self, k) < 0
        ]

    def pack(self) -> np.ndarray:
        """Return the parameters as the float64 vector the compiled kernels read."""
        v = np.empty(N_PACKED)
        for i, name in enumerate(PLANT_FIELDS):
            v[i] = getattr(self, name)
        v[I_HD] = self.h_d
        v[I_PUMP] = 1.0 if self.pump else 0.0
        return v

    @classmethod
    def from_packed(cls, v: np.ndarray, *, kind: str | None = None) -> "EhaParams":
        """Inverse of :meth:`pack` (``h_d`` is derived, not read).

        Parameters
        ----------
        v : ndarray
            A packed vector.
        kind : str, optional
            The plant kind; default ``pump`` or ``eq6`` from the packed flag.

        Returns
        -------
        EhaParams
        """
        if kind is None:
            kind = "pump" if v.shape[-1] > I_PUMP and v[I_PUMP] > 0.0 else "eq6"
        return cls(**{name: float(v[i]) for i, name in enumerate(PLANT_FIELDS)}, kind=kind)

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary of every field."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> "EhaParams":
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class SensorParams:
    """Sampling and sensor model (Section IV and Table 3).

    Attributes
    ----------
    sample_period : float
        Sampling and control period [s].
    position_quantum : float
        Resolution of the displacement transducer [m]; 0 disables quantization.
    pressure_noise_std : float
        Standard deviation of white noise added to each chamber pressure [Pa].
    controller_reads : tuple of str
        The signals the plant's controller reads (a sensor fault on any other can be added exactly
        to a recording; :mod:`fdtde.sensors.coverage`). fdtde's controllers read ``y`` and the
        chamber pressures; the real pump rig's loop reads ``y`` and its motor speed.
    """

    sample_period: float = 0.005
    position_quantum: float = 5e-6
    pressure_noise_std: float = 5e3
    controller_reads: tuple[str, ...] = ("y", "p1", "p2")

    def __post_init__(self) -> None:
        if not (self.sample_period > 0 and np.isfinite(self.sample_period)):
            raise UsageError(f"sample_period must be positive, got {self.sample_period}")
        if self.position_quantum < 0 or self.pressure_noise_std < 0:
            raise UsageError("position_quantum and pressure_noise_std must be >= 0")
        reads = self.controller_reads
        if isinstance(reads, str) or not all(isinstance(r, str) for r in reads):
            raise UsageError(f"controller_reads must be a list of signal names, got {reads!r}")
        object.__setattr__(self, "controller_reads", tuple(reads))

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary of every field (``controller_reads`` as a list)."""
        d = dataclasses.asdict(self)
        d["controller_reads"] = list(self.controller_reads)
        return d


@dataclass(frozen=True)
class Preset:
    """A named model: plant parameters, sensor model, and where they came from.

    Attributes
    ----------
    name, description, source : str
        What it is and where it was read from.
    plant : EhaParams
        The normalized parameters of eq. (6): the model controllers and estimators assume.
    sensors : SensorParams
        Sampling and sensors.
    bench : BenchEffects, optional
        When set (a ``[bench]`` table), the simulator runs the bench-grade plant of
        :mod:`fdtde.model.bench` built from ``plant`` instead of eq. (6).
    estimator : dict, optional
        An ``[estimator]`` table (``psi3``, ``psi3_tc``, ``command_delay``, ``damping_tc``, ...):
        the residual estimator the simulator's loop uses when none is given (default: the defaults).
    controllers : dict, optional
        ``[controllers.NAME]`` tables of gains (as in a gains file): this plant's tuning, used
        when no gains file is given; a gains file overrides them key by key.
    identification : dict, optional
        An ``[identification]`` table: how the numbers were found (``method``, ``runs``,
        ``ci95``, ``held_out_r2``, ``not_identified``), shown by ``fdtde preset show``.
    detection : dict, optional
        A ``[detection]`` table: estimator settings (the ``[estimator]`` keys) that the residuals
        ``calibrate``, ``detect``, ``residual`` and ``diagnose`` replay use on top of the log's own,
        while the loop keeps ``[estimator]`` (a loop that needs a slow ψ3 fusion to hold need not
        blunt its detector).
    """

    name: str
    description: str
    plant: EhaParams
    sensors: SensorParams
    source: str
    bench: Any = None
    estimator: Any = None
    controllers: Any = None
    identification: Any = None
    detection: Any = None

    def to_dict(self) -> dict[str, Any]:
        """Plain dictionary for logs and calibration files."""
        d = {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "plant": self.plant.to_dict(),
            "sensors": self.sensors.to_dict(),
        }
        if self.bench is not None:
            d["bench"] = self.bench.to_dict()
        if self.estimator is not None:
            d["estimator"] = dict(self.estimator)
        if self.controllers is not None:
            d["controllers"] = {k: dict(v) for k, v in self.controllers.items()}
        if self.identification is not None:
            d["identification"] = dict(self.identification)
        if self.detection is not None:
            d["detection"] = dict(self.detection)
        return d

    def gains(self, config: dict[str, Any] | None = None) -> dict[str, Any]:
        """Controller gains: this preset's ``[controllers]`` tables, overridden key by key by ``config``.

        Parameters
        ----------
        config : dict, optional
            A parsed gains file (tables per controller).

        Returns
        -------
        dict
            Tables per controller.
        """
        out = {k: dict(v) for k, v in (self.controllers or {}).items()}
        for k, v in (config or {}).items():
            out[k] = {**out.get(k, {}), **dict(v)}
        return out
