"""The scenario's ``actuation`` section (docs/hydraulics.md lists every
number with its mark: [S] sourced, [D] derived, [A] assumed)."""

from dataclasses import dataclass, field

from drake_vio.actuation.geometry import (
    LIFT_SIDES_M,
    TILT_SIDES_M,
    loop_offset,
)
from drake_vio.validation import (
    require_nonnegative,
    require_positive,
    require_shape,
)

KINDS = ("torque", "hydraulic")
MAKEUP_SOURCES = ("return_line", "cavitation_floor")
BAR = 1e5  # Pa
CYLINDER_JOINTS = ("lift", "tilt")
ROTARY_JOINTS = ("slew", "wrist_roll", "wrist_pitch", "tool_roll")


@dataclass
class ValveParams:
    """A proportional 4/3 valve (initializeValvesData.m [S]; the laminar
    region [A], docs/hydraulics.md §3) and the options of a mobile valve
    circuit, all off by default (Petrović & Mattila's circuit;
    docs/hydraulics.md §3a).

    Attributes:
        natural_frequency_hz: the spool's second-order natural frequency.
        damping_ratio: its damping ratio.
        slew_rate_per_s: |du/dt| limit of the normalised spool command,
            applied with the ±1 limit before the spool's filter.
        nominal_flow_l_min: Q_N through one edge at full opening…
        nominal_pressure_drop_bar: …and this pressure drop Δp_N.
        laminar_pressure_drop_bar: Δp_L, below which the orifice law turns
            from √Δp to linear.
        deadband: the spool's overlap, a share of its stroke: no flow for
            |u| ≤ deadband, full opening at |u| = 1 (the force loop
            compensates it).
        pressure_compensated: the meter-in edge's drop held at
            ``compensator_margin_bar`` by a compensator (when the supply
            gives more).
        compensator_margin_bar: that drop.
        counterbalance: a counterbalance (load-holding) valve on each
            cylinder's piston side, the side that carries the load: it
            passes flow out of the chamber only when p_A +
            ``counterbalance_pilot_ratio``·p_B exceeds
            ``counterbalance_setting_bar``, fully open
            ``counterbalance_span_bar`` above; flow in passes its check
            valve freely.
        counterbalance_setting_bar, counterbalance_pilot_ratio,
        counterbalance_span_bar: its setting, pilot ratio and span.
        pump_flow_l_min: the flow the pump can give this valve (its share
            of the pump); None: unlimited. The meter-in flow saturates
            smoothly at it.
    """

    natural_frequency_hz: float = 30.0
    damping_ratio: float = 0.707
    slew_rate_per_s: float = 100.0
    nominal_flow_l_min: float = 100.0
    nominal_pressure_drop_bar: float = 70.0
    laminar_pressure_drop_bar: float = 1.0
    deadband: float = 0.0
    pressure_compensated: bool = False
    compensator_margin_bar: float = 14.0
    counterbalance: bool = False
    counterbalance_setting_bar: float = 210.0
    counterbalance_pilot_ratio: float = 3.0
    counterbalance_span_bar: float = 20.0
    pump_flow_l_min: float | None = None

    def validate(self, prefix):
        for name in ("natural_frequency_hz", "damping_ratio",
                     "slew_rate_per_s", "nominal_flow_l_min",
                     "nominal_pressure_drop_bar",
                     "laminar_pressure_drop_bar", "compensator_margin_bar",
                     "counterbalance_setting_bar",
                     "counterbalance_pilot_ratio",
                     "counterbalance_span_bar"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        if self.laminar_pressure_drop_bar >= self.nominal_pressure_drop_bar:
            raise ValueError(
                f"{prefix}.laminar_pressure_drop_bar must be below "
                f"{prefix}.nominal_pressure_drop_bar (got "
                f"{self.laminar_pressure_drop_bar:g} >= "
                f"{self.nominal_pressure_drop_bar:g})")
        require_nonnegative(f"{prefix}.deadband", self.deadband)
        if not self.deadband <= 0.5:
            raise ValueError(f"{prefix}.deadband must be at most 0.5 (got "
                             f"{self.deadband:g})")
        for name in ("pressure_compensated", "counterbalance"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false")
        if self.pump_flow_l_min is not None:
            require_positive(f"{prefix}.pump_flow_l_min",
                             self.pump_flow_l_min)

    def orifice_coefficient(self):
        """c = Q_N / √Δp_N [m³/s/√Pa]."""
        return (self.nominal_flow_l_min / 60e3
                / (self.nominal_pressure_drop_bar * BAR) ** 0.5)


@dataclass
class CylinderParams:
    """One cylinder and its loop (initializeLinearActuatorsData.m,
    initializeHosingData.m, initializeConstantGeometricData.m [S]; the
    loop offset [D], the stop [A]).

    Attributes:
        bore_m, rod_m: piston and rod diameters.
        stroke_m: the stroke s (x in [0, s]).
        retracted_length_m: x_0, the cylinder's length at x = 0.
        dead_volume_a_m3, dead_volume_b_m3: the chambers' volumes at
            their smallest (hoses and ports).
        loop_sides_m: [a, b], the loop's fixed sides.
        loop_offset_rad: φ_0, the loop angle at joint angle 0.
        stop_stiffness_n_per_m, stop_damping_n_s_per_m: the end-of-stroke
            stops, a spring-damper past either end.
    """

    bore_m: float = 0.080
    rod_m: float = 0.045
    stroke_m: float = 0.59
    retracted_length_m: float = 0.83
    dead_volume_a_m3: float = 3e-3
    dead_volume_b_m3: float = 3e-3
    loop_sides_m: list[float] = field(
        default_factory=lambda: list(LIFT_SIDES_M))
    loop_offset_rad: float = field(
        default_factory=lambda: loop_offset("lift"))
    stop_stiffness_n_per_m: float = 5e7
    stop_damping_n_s_per_m: float = 2e5

    def validate(self, prefix):
        for name in ("bore_m", "stroke_m", "retracted_length_m",
                     "dead_volume_a_m3", "dead_volume_b_m3",
                     "stop_stiffness_n_per_m"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        require_nonnegative(f"{prefix}.rod_m", self.rod_m)
        require_nonnegative(f"{prefix}.stop_damping_n_s_per_m",
                            self.stop_damping_n_s_per_m)
        if not self.rod_m < self.bore_m:
            raise ValueError(f"{prefix}.rod_m must be below {prefix}.bore_m "
                             f"(got {self.rod_m:g} >= {self.bore_m:g})")
        sides = require_shape(f"{prefix}.loop_sides_m", self.loop_sides_m,
                              (2,))
        require_positive(f"{prefix}.loop_sides_m[0]", sides[0])
        require_positive(f"{prefix}.loop_sides_m[1]", sides[1])
        require_shape(f"{prefix}.loop_offset_rad", self.loop_offset_rad, ())
        longest = sides[0] + sides[1]
        if longest <= self.retracted_length_m:
            raise ValueError(
                f"{prefix}.loop_sides_m: the loop's longest length "
                f"{longest:g} m does not exceed "
                f"{prefix}.retracted_length_m = "
                f"{self.retracted_length_m:g} m, so the piston never leaves "
                f"its end")

    @property
    def area_a(self):
        """A_A, the piston side's area [m²]."""
        return 3.141592653589793 * self.bore_m ** 2 / 4.0

    @property
    def area_b(self):
        """A_B, the rod side's annulus [m²]."""
        return self.area_a - 3.141592653589793 * self.rod_m ** 2 / 4.0


def _tilt_cylinder():
    return CylinderParams(dead_volume_a_m3=4e-3, dead_volume_b_m3=4e-3,
                          loop_sides_m=list(TILT_SIDES_M),
                          loop_offset_rad=loop_offset("tilt"))


FRICTION_MODELS = ("zhu_piedboeuf", "tanh")


@dataclass
class CylinderFriction:
    """Cylinder friction (docs/hydraulics.md §2).

    ``zhu_piedboeuf`` (the default, Petrović & Mattila's model, [S]
    initializeFrictionData.m and the Simulink model's friction regressor):
    a bristle state z with ż = v − |v|·z/z_ss, a fade-in of the sliding
    friction L = 1/(1 + (δ₁·v̄)³) on v̄, the piston speed's magnitude
    through a first-order lag, and

        F = (1 − L)·(F_C·clip(z/z_ss, ±1) + φ_v·b·v).

    ``tanh``: F = F_C·tanh(v/ε) + b·v, no state (ε [A]).

    Attributes:
        model: ``zhu_piedboeuf`` or ``tanh``.
        coulomb_n: F_C.
        viscous_n_s_per_m: b.
        velocity_scale_m_s: ε of ``tanh``.
        bristle_m: z_ss of ``zhu_piedboeuf``.
        fade_s_per_m: δ₁.
        viscous_gain: φ_v (the regressor multiplies b by it).
        fade_filter_rad_s: the lag's bandwidth on |v|.
    """

    model: str = "zhu_piedboeuf"
    coulomb_n: float = 4000.0
    viscous_n_s_per_m: float = 3000.0
    velocity_scale_m_s: float = 0.005
    bristle_m: float = 0.0005
    fade_s_per_m: float = 3.0e4
    viscous_gain: float = 5.0
    fade_filter_rad_s: float = 10.0

    def validate(self, prefix):
        if self.model not in FRICTION_MODELS:
            raise ValueError(f"{prefix}.model must be one of "
                             f"{', '.join(FRICTION_MODELS)} (got "
                             f"{self.model!r})")
        require_nonnegative(f"{prefix}.coulomb_n", self.coulomb_n)
        require_nonnegative(f"{prefix}.viscous_n_s_per_m",
                            self.viscous_n_s_per_m)
        require_nonnegative(f"{prefix}.viscous_gain", self.viscous_gain)
        for name in ("velocity_scale_m_s", "bristle_m", "fade_s_per_m",
                     "fade_filter_rad_s"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        # The bristle's rate |v|/z_ss stays inside a 1 ms explicit step
        # up to piston speeds of 2·z_ss/1 ms: 0.5 m/s at this bound
        # (docs/hydraulics.md §2).
        if self.bristle_m < 2.5e-4:
            raise ValueError(f"{prefix}.bristle_m must be at least 2.5e-4 m "
                             f"(got {self.bristle_m:g})")
        if self.fade_filter_rad_s > 500.0:
            raise ValueError(f"{prefix}.fade_filter_rad_s must be at most "
                             f"500 (got {self.fade_filter_rad_s:g})")

    @property
    def stateful(self):
        """Whether the model carries the state (z, v̄)."""
        return self.model == "zhu_piedboeuf"


@dataclass
class ForceLoop:
    """The actuator-level force loop (docs/hydraulics.md §5).

    Attributes:
        bandwidth_rad_s: λ, the rate at which the force error decays.
        pressure_noise_bar: σ of each chamber pressure sensor's white noise
            [A].
        compensate_friction: add the cylinder friction model at the
            measured piston speed to the force demand.
    """

    bandwidth_rad_s: float = 120.0
    pressure_noise_bar: float = 0.5
    compensate_friction: bool = True

    def validate(self, prefix):
        require_positive(f"{prefix}.bandwidth_rad_s", self.bandwidth_rad_s)
        require_nonnegative(f"{prefix}.pressure_noise_bar",
                            self.pressure_noise_bar)
        if not isinstance(self.compensate_friction, bool):
            raise ValueError(f"{prefix}.compensate_friction must be true or "
                             f"false")


@dataclass
class ActuationConfig:
    """How the torque demand reaches the joints (module docstring of
    ``drake_vio.actuation``).

    Attributes:
        kind: ``torque`` (ideal, the default) or ``hydraulic``.
        supply_pressure_bar, return_pressure_bar: p_S, p_R [S].
        relief_pressure_bar: each chamber's relief valve opens above it
            [A].
        relief_flow_l_min_per_bar: its flow per bar of overpressure [A].
        cavitation_pressure_bar: the floor below which a chamber's oil
            cavitates (a run whose chamber sits there fails) [A].
        makeup: where each chamber's make-up check valve opens:
            ``return_line`` (below the return pressure less
            ``makeup_cracking_bar``, fed from the return line, the
            default) or ``cavitation_floor`` (below
            ``cavitation_pressure_bar``).
        makeup_cracking_bar: the make-up check valve's cracking pressure
            [A].
        bulk_modulus_pa: β of the oil [S].
        valve, lift, tilt, friction, force_loop: the parts (above).
        rotary_bandwidth_hz: the first-order torque lag of the slew and
            wrist actuators (slew, wrist_roll, wrist_pitch, tool_roll) [A].
    """

    kind: str = "torque"
    supply_pressure_bar: float = 190.0
    return_pressure_bar: float = 10.0
    relief_pressure_bar: float = 220.0
    relief_flow_l_min_per_bar: float = 10.0
    cavitation_pressure_bar: float = 1.0
    makeup: str = "return_line"
    makeup_cracking_bar: float = 0.5
    bulk_modulus_pa: float = 8.0e8
    valve: ValveParams = field(default_factory=ValveParams)
    lift: CylinderParams = field(default_factory=CylinderParams)
    tilt: CylinderParams = field(default_factory=_tilt_cylinder)
    friction: CylinderFriction = field(default_factory=CylinderFriction)
    force_loop: ForceLoop = field(default_factory=ForceLoop)
    rotary_bandwidth_hz: list[float] = field(
        default_factory=lambda: [20.0, 20.0, 20.0, 20.0])

    def validate(self, prefix="actuation"):
        if self.kind not in KINDS:
            raise ValueError(f"{prefix}.kind must be one of "
                             f"{', '.join(KINDS)} (got {self.kind!r})")
        for name in ("supply_pressure_bar", "return_pressure_bar",
                     "relief_pressure_bar", "relief_flow_l_min_per_bar",
                     "cavitation_pressure_bar", "bulk_modulus_pa"):
            require_positive(f"{prefix}.{name}", getattr(self, name))
        if not (self.cavitation_pressure_bar < self.return_pressure_bar
                < self.supply_pressure_bar < self.relief_pressure_bar):
            raise ValueError(
                f"{prefix}: the pressures must be ordered "
                f"cavitation_pressure_bar < return_pressure_bar < "
                f"supply_pressure_bar < relief_pressure_bar (got "
                f"{self.cavitation_pressure_bar:g}, "
                f"{self.return_pressure_bar:g}, "
                f"{self.supply_pressure_bar:g}, "
                f"{self.relief_pressure_bar:g})")
        if self.makeup not in MAKEUP_SOURCES:
            raise ValueError(f"{prefix}.makeup must be one of "
                             f"{', '.join(MAKEUP_SOURCES)} (got "
                             f"{self.makeup!r})")
        require_nonnegative(f"{prefix}.makeup_cracking_bar",
                            self.makeup_cracking_bar)
        if not (self.return_pressure_bar - self.makeup_cracking_bar
                > self.cavitation_pressure_bar):
            raise ValueError(
                f"{prefix}.makeup_cracking_bar must leave the make-up "
                f"valve's opening above cavitation_pressure_bar (got "
                f"{self.return_pressure_bar:g} - "
                f"{self.makeup_cracking_bar:g} <= "
                f"{self.cavitation_pressure_bar:g})")
        self.valve.validate(f"{prefix}.valve")
        self.lift.validate(f"{prefix}.lift")
        self.tilt.validate(f"{prefix}.tilt")
        self.friction.validate(f"{prefix}.friction")
        self.force_loop.validate(f"{prefix}.force_loop")
        bandwidth = require_shape(f"{prefix}.rotary_bandwidth_hz",
                                  self.rotary_bandwidth_hz,
                                  (len(ROTARY_JOINTS),))
        for i, value in enumerate(bandwidth):
            require_positive(f"{prefix}.rotary_bandwidth_hz[{i}]", value)
        return self

    @property
    def hydraulic(self):
        return self.kind == "hydraulic"

    def cylinder(self, joint):
        """The CylinderParams of ``joint`` (lift or tilt)."""
        return {"lift": self.lift, "tilt": self.tilt}[joint]
