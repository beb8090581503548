"""The bench's simulated aircraft: JSBSim's flight dynamics with the ``uav28`` model.

:class:`JSBSimAircraft` flies one Rascal-110/Hirrus class UAV (``hil/aircraft/uav28``) together
with its own autopilot (``hil/aircraft/systems/uav28_autopilot.xml``: heading hold via bank,
altitude hold via pitch, airspeed hold via throttle). The bench gives it the supervisor's
targets with :meth:`JSBSimAircraft.set_targets`; targets persist, so when the supervisor stops
sending or releases control the autopilot keeps flying its last targets.

The API is SI (m, m/s, rad, s); feet and knots stay inside JSBSim. Time advances only through
:meth:`JSBSimAircraft.run_for`, in whole JSBSim steps, so runs are lock-step and deterministic:
two instances given the same inputs produce identical states.

Cost: one ``FGFDMExec.run()`` per step is the whole per-step price (no Python work in between);
``run_for`` runs many steps per call. See ``benchmarks/bench_fdm.py`` and ``docs/aircraft.md``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import jsbsim

from hil.errors import PropertyError, SimulationError, SimulationInputError
from hil.turbulence import w20_for
from supervisor import lifecycle
from supervisor.model import wrap_2pi

AIRCRAFT_ROOT = Path(__file__).resolve().parent / "aircraft"
"""JSBSim root directory of the bench: ``<model>/<model>.xml``, ``engine/``, ``systems/``."""

MODEL = "uav28"
"""Name of the bench's aircraft model."""

FT = 0.3048
KT = 0.514444
STALL_ALPHA_DEG = 7.5
"""Angle of attack of the model's maximum lift coefficient (``aero/function/CL-alpha``)."""

SPIN_UP_S = 1.5
"""Time the propeller is given to spin up, with the airframe frozen, before ``t = 0``."""

# Level-flight trim of uav28 at sea level, 7 kg, measured by closed-loop settling
# (docs/aircraft.md): airspeed m/s -> (alpha deg, elevator command norm). Used only to start the
# aircraft near trim and to warm-start the autopilot integrators, so the first seconds have no
# large transient.
_TRIM_SPEED = (13.0, 14.0, 15.0, 16.0, 18.0, 20.0, 22.0, 25.0, 28.0, 30.0)
_TRIM_ALPHA_DEG = (5.40, 4.23, 3.28, 2.50, 1.32, 0.47, -0.16, -0.84, -1.31, -1.55)
_TRIM_ELEVATOR = (-0.095, -0.063, -0.037, -0.016, 0.016, 0.039, 0.057, 0.075, 0.088, 0.094)


WRITTEN_PROPERTIES: tuple[str, ...] = (
    "ic/h-sl-ft",
    "ic/lat-geod-deg",
    "ic/long-gc-deg",
    "ic/psi-true-deg",
    "ic/theta-deg",
    "ic/phi-deg",
    "ic/vn-fps",
    "ic/ve-fps",
    "ic/vd-fps",
    "atmosphere/wind-north-fps",
    "atmosphere/wind-east-fps",
    "atmosphere/wind-down-fps",
    "atmosphere/turb-type",
    "atmosphere/turbulence/milspec/severity",
    "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps",
    "simulation/randomseed",
    "atmosphere/randomseed",
    "simulation/models/FGPropagate/enabled",
    "ap/target-heading-deg",
    "ap/target-altitude-ft",
    "ap/target-speed-kts",
    "ap/bank-limit-deg",
    "ap/climb-limit-mps",
    "ap/speed-min-kts",
    "ap/speed-max-kts",
    "ap/climb-pi/initial-integrator-value",
    "ap/pitch-pi/initial-integrator-value",
)
"""Every property the wrapper writes; each is checked to exist right after the model loads."""

READ_PROPERTIES: tuple[str, ...] = (
    "simulation/sim-time-sec",
    "position/lat-geod-deg",
    "position/long-gc-deg",
    "position/h-sl-meters",
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "velocities/vtrue-fps",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "aero/alpha-deg",
    "fcs/throttle-pos-norm",
    "battery/power-w",
    "battery/capacity-j",
)
"""Every property :meth:`JSBSimAircraft.state` reads."""


def _readers(fdm: jsbsim.FGFDMExec, names: tuple[str, ...]) -> dict[str, Callable[[], float]]:
    """Each property's node's ``get_double_value``, by name (``check_properties`` has
    already refused a model without one of them)."""
    manager = fdm.get_property_manager()
    out: dict[str, Callable[[], float]] = {}
    for name in names:
        node = manager.get_node(name)
        if node is None:
            raise PropertyError(f"{MODEL}: property {name!r} has no node")
        out[name] = node.get_double_value
    return out


@dataclass(frozen=True, slots=True)
class AircraftTruth:
    """The simulated aircraft's true state (what a perfect autopilot telemetry would report).

    SI units; angles in radians; ``course`` and ``heading`` true, in ``[0, 2*pi)``;
    ``alt_m`` above mean sea level; ``vertical_speed`` positive up; ``airspeed`` true airspeed.
    """

    t: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    ground_speed: float
    course: float
    vertical_speed: float
    airspeed: float
    roll: float
    pitch: float
    heading: float
    throttle: float
    battery_percent: float
    stalled: bool


def check_properties(fdm: jsbsim.FGFDMExec, names: tuple[str, ...] | list[str],
                     source: str = MODEL) -> None:
    """Raise :class:`PropertyError` naming every property of ``names`` missing from ``fdm``.

    Why: JSBSim creates a new, unused property when a misspelt name is written, so a typo in a
    target or limit name would silently do nothing. Checking right after load turns it into a
    clear error.
    """
    manager = fdm.get_property_manager()
    missing = [n for n in names if not manager.hasNode(n)]
    if missing:
        raise PropertyError(f"{source}: JSBSim model has no propert"
                            f"{'y' if len(missing) == 1 else 'ies'} {', '.join(missing)}")


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear interpolation, clamped at the ends."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect_right(xs, x)
    f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + f * (ys[i] - ys[i - 1])


def _finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise :class:`SimulationInputError` if it is not finite."""
    v = float(value)
    if not math.isfinite(v):
        raise SimulationInputError(f"{name} must be finite, got {value!r}")
    return v


class JSBSimAircraft:
    """One simulated ``uav28`` with its autopilot, started in level flight.

    The aircraft starts at the given position, heading and true airspeed, in level flight near
    trim, motor running. JSBSim's own trim is not used (it fails with electric propulsion, whose
    propeller sits at 0 rpm during trim); instead the propeller spins up for ``SPIN_UP_S`` with
    the airframe frozen and the autopilot integrators start from the measured trim, so the
    aircraft settles in closed loop within a few seconds and little altitude or speed.

    ``turbulence`` is JSBSim's Milspec severity level, 0 (none) to 7 (1: light ... 3: moderate,
    6: severe); ``seed`` seeds JSBSim's random generator used by the turbulence model.
    ``wind_ned_mps`` is the steady wind velocity (the direction the air moves *to*) in the
    north-east-down frame.

    Limits of the autopilot (``bank_limit_rad``, ``climb_limit_mps``, ``speed_limits_mps``)
    default to the supervisor's :class:`supervisor.model.AircraftLimits` style values; targets
    outside the speed limits are clamped by the autopilot as a real one would.
    """

    def __init__(
        self,
        *,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        heading_rad: float,
        speed_mps: float,
        dt: float = 0.01,
        wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        turbulence: float = 0.0,
        seed: int = 0,
        bank_limit_rad: float = math.radians(35.0),
        climb_limit_mps: float = 3.0,
        speed_limits_mps: tuple[float, float] = (13.0, 30.0),
        root_dir: Path = AIRCRAFT_ROOT,
        model: str = MODEL,
    ) -> None:
        lat = _finite("lat_deg", lat_deg)
        lon = _finite("lon_deg", lon_deg)
        alt = _finite("alt_m", alt_m)
        heading = wrap_2pi(_finite("heading_rad", heading_rad))
        speed = _finite("speed_mps", speed_mps)
        dt = _finite("dt", dt)
        wind = tuple(_finite("wind_ned_mps", w) for w in wind_ned_mps)
        turb = _finite("turbulence", turbulence)
        bank_limit = _finite("bank_limit_rad", bank_limit_rad)
        climb_limit = _finite("climb_limit_mps", climb_limit_mps)
        v_min, v_max = (_finite("speed_limits_mps", v) for v in speed_limits_mps)
        if not -90.0 <= lat <= 90.0:
            raise SimulationInputError(f"lat_deg must be in [-90, 90], got {lat}")
        if not 0.0 < dt <= 0.05:
            raise SimulationInputError(f"dt must be in (0, 0.05] s, got {dt}")
        if not 5.0 <= speed <= 40.0:
            raise SimulationInputError(f"speed_mps must be in [5, 40], got {speed}")
        if len(wind) != 3:
            raise SimulationInputError(f"wind_ned_mps must have 3 components, got {len(wind)}")
        if not 0 <= int(seed) < 2**31 - 2:
            raise SimulationInputError(f"seed must be in [0, 2**31 - 2), got {seed}")
        if not 0.0 <= turb <= 7.0:
            raise SimulationInputError(f"turbulence must be a Milspec severity 0..7, got {turb}")
        if not 0.0 < bank_limit < math.radians(60.0):
            raise SimulationInputError(f"bank_limit_rad must be in (0, 60 deg), got {bank_limit}")
        if not 0.0 < climb_limit <= 10.0:
            raise SimulationInputError(f"climb_limit_mps must be in (0, 10], got {climb_limit}")
        if not 0.0 < v_min < v_max:
            raise SimulationInputError(f"speed_limits_mps must be 0 < min < max, got "
                                       f"{speed_limits_mps}")

        self._dt = dt
        self._pending = 0.0
        self._wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._written = frozenset(WRITTEN_PROPERTIES)
        jsbsim.FGJSBBase().debug_lvl = 0  # silence JSBSim's banner and load messages
        fdm = jsbsim.FGFDMExec(str(root_dir))
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(".")
        fdm.set_engine_path("engine")
        fdm.set_systems_path("systems")
        if not fdm.load_model(model):
            raise SimulationError(f"{root_dir / model / (model + '.xml')}: JSBSim could not "
                                  f"load aircraft model {model!r}")
        self._fdm: jsbsim.FGFDMExec | None = fdm
        lifecycle.track(self, f"JSBSim aircraft {model} at {lat:.5f},{lon:.5f}")
        try:
            check_properties(fdm, WRITTEN_PROPERTIES + READ_PROPERTIES, model)
            # each read property's node, looked up once: fdm[name] finds the node by its
            # path at every read (the bench reads 17 a step per aircraft); the node's own
            # get_double_value is the same read (JSBSim's GetPropertyValue is exactly that)
            self._read: dict[str, Callable[[], float]] = _readers(fdm, READ_PROPERTIES)
            fdm.set_dt(dt)
            self._start(lat, lon, alt, heading, speed, wind, turb, int(seed),
                        bank_limit, climb_limit, v_min, v_max)
        except BaseException:
            self.shutdown()
            raise

    # ----------------------------------------------------------------- set-up

    def _start(self, lat: float, lon: float, alt: float, heading: float, speed: float,
               wind: tuple[float, ...], turb: float, seed: int, bank_limit: float,
               climb_limit: float, v_min: float, v_max: float) -> None:
        """Set initial conditions, wind and autopilot, then spin up the propeller."""
        alpha = math.radians(_interp(speed, _TRIM_SPEED, _TRIM_ALPHA_DEG))
        wn, we, wd = wind
        # JSBSim's generator (a linear congruential engine) treats seed 0 like seed 1, so the
        # bench's seed n is passed on as n + 1: every seed gives its own turbulence.
        self.set_property("simulation/randomseed", seed + 1)
        self.set_property("atmosphere/randomseed", seed + 1)
        self.set_property("ic/lat-geod-deg", lat)
        self.set_property("ic/long-gc-deg", lon)
        self.set_property("ic/h-sl-ft", alt / FT)
        self.set_property("ic/phi-deg", 0.0)
        self.set_property("ic/theta-deg", math.degrees(alpha))
        self.set_property("ic/psi-true-deg", math.degrees(heading))
        # Ground velocity = air velocity (level, along the heading) + wind. JSBSim's IC would
        # otherwise take the airspeed as ground speed and ignore the atmosphere's wind.
        self.set_property("ic/vn-fps", (speed * math.cos(heading) + wn) / FT)
        self.set_property("ic/ve-fps", (speed * math.sin(heading) + we) / FT)
        self.set_property("ic/vd-fps", wd / FT)
        self.set_property("ap/target-heading-deg", math.degrees(heading))
        self.set_property("ap/target-altitude-ft", alt / FT)
        self.set_property("ap/target-speed-kts", speed / KT)
        self.set_property("ap/bank-limit-deg", math.degrees(bank_limit))
        self.set_property("ap/climb-limit-mps", climb_limit)
        self.set_property("ap/speed-min-kts", v_min / KT)
        self.set_property("ap/speed-max-kts", v_max / KT)
        fdm = self._require()
        if not fdm.run_ic():
            raise SimulationError(f"{MODEL}: JSBSim rejected the initial conditions")
        self.set_property("atmosphere/wind-north-fps", wn / FT)
        self.set_property("atmosphere/wind-east-fps", we / FT)
        self.set_property("atmosphere/wind-down-fps", wd / FT)
        self._wind = (wn, we, wd)
        if turb > 0.0:
            # Milspec low-altitude turbulence needs the wind at 20 ft: the steady wind, at
            # least the severity's floor (the bench's own turbulence field uses the same)
            self.set_property("atmosphere/turb-type", 3)  # ttMilspec (Dryden form)
            self.set_property("atmosphere/turbulence/milspec/severity", turb)
            self.set_property("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps",
                              w20_for(turb, math.hypot(wn, we)) / FT)
        # Spin the propeller up with the airframe frozen: from 0 rpm JSBSim's propeller applies
        # a huge reaction torque and no thrust, which would roll the aircraft 70 deg.
        self.set_property("simulation/models/FGPropagate/enabled", 0)
        for _ in range(round(SPIN_UP_S / self._dt)):
            fdm.run()
        self.set_property("simulation/models/FGPropagate/enabled", 1)
        # Warm-start the integrators at trim (level flight: pitch = alpha).
        self.set_property("ap/climb-pi/initial-integrator-value", alpha)
        self.set_property("ap/pitch-pi/initial-integrator-value",
                          -_interp(speed, _TRIM_SPEED, _TRIM_ELEVATOR))
        # The energy count starts now (not during spin-up: before its first step JSBSim's
        # electric engine reports an uninitialised power).
        self._energy_j = 0.0
        self._capacity_j = float(fdm["battery/capacity-j"])
        self._t0 = float(fdm["simulation/sim-time-sec"])

    def _require(self) -> jsbsim.FGFDMExec:
        """The live JSBSim instance, or :class:`SimulationError` after :meth:`shutdown`."""
        if self._fdm is None:
            raise SimulationError("JSBSim aircraft is shut down")
        return self._fdm

    # ------------------------------------------------------------ public API

    def set_property(self, name: str, value: float) -> None:
        """Write one JSBSim property from the checked list :data:`WRITTEN_PROPERTIES`.

        Raises :class:`PropertyError` for any other name, so a typo cannot silently create a
        new, unused property.
        """
        if name not in self._written:
            raise PropertyError(f"{MODEL}: refusing to write unknown property {name!r}")
        self._require()[name] = float(value)

    def set_targets(self, heading_rad: float | None, altitude_m: float | None,
                    speed_mps: float | None) -> None:
        """Give the autopilot new targets: true heading (rad), altitude AMSL (m), airspeed (m/s).

        ``None`` keeps that target's last value. The autopilot clamps the speed to its limits.
        """
        if heading_rad is not None:
            self.set_property("ap/target-heading-deg",
                              math.degrees(wrap_2pi(_finite("heading_rad", heading_rad))))
        if altitude_m is not None:
            self.set_property("ap/target-altitude-ft", _finite("altitude_m", altitude_m) / FT)
        if speed_mps is not None:
            self.set_property("ap/target-speed-kts", _finite("speed_mps", speed_mps) / KT)

    def set_wind(self, north: float, east: float, down: float = 0.0) -> None:
        """The steady wind (m/s, NED, the direction the air moves to) from now on; JSBSim's
        turbulence stays on top of it. Writes only what changed (the bench calls this every
        step)."""
        wind = (_finite("north", north), _finite("east", east), _finite("down", down))
        if wind == self._wind:
            return
        self._wind = wind
        self.set_property("atmosphere/wind-north-fps", wind[0] / FT)
        self.set_property("atmosphere/wind-east-fps", wind[1] / FT)
        self.set_property("atmosphere/wind-down-fps", wind[2] / FT)

    def targets(self) -> tuple[float, float, float]:
        """The autopilot's current targets: (heading rad, altitude m, airspeed m/s)."""
        fdm = self._require()
        return (math.radians(fdm["ap/target-heading-deg"]), fdm["ap/target-altitude-ft"] * FT,
                fdm["ap/target-speed-kts"] * KT)

    @property
    def dt(self) -> float:
        """JSBSim integration step (s)."""
        return self._dt

    @property
    def time_s(self) -> float:
        """Simulated time since the start (s)."""
        return float(self._require()["simulation/sim-time-sec"]) - self._t0

    def run_for(self, seconds: float) -> None:
        """Integrate ``seconds`` of flight in whole JSBSim steps.

        A remainder smaller than one step is carried to the next call, so many short calls add
        up to the same time as one long call.
        """
        seconds = _finite("seconds", seconds)
        if seconds < 0.0:
            raise SimulationInputError(f"seconds must be >= 0, got {seconds}")
        fdm = self._require()
        self._pending += seconds
        steps = int(self._pending / self._dt + 1e-9)
        self._pending -= steps * self._dt
        read = self._read
        power = read["battery/power-w"]
        p0 = power()
        run = fdm.run
        for _ in range(steps):
            run()
        self._energy_j += 0.5 * (p0 + power()) * steps * self._dt
        if not math.isfinite(read["position/h-sl-meters"]()) or not math.isfinite(
                read["velocities/vtrue-fps"]()):
            raise SimulationError(f"{MODEL}: flight dynamics diverged at t={self.time_s:.2f} s")

    def state(self) -> AircraftTruth:
        """The aircraft's true state now."""
        self._require()  # the nodes live as long as the instance
        read = self._read
        vn = read["velocities/v-north-fps"]() * FT
        ve = read["velocities/v-east-fps"]() * FT
        return AircraftTruth(
            t=float(read["simulation/sim-time-sec"]()) - self._t0,
            lat_deg=read["position/lat-geod-deg"](),
            lon_deg=read["position/long-gc-deg"](),
            alt_m=read["position/h-sl-meters"](),
            ground_speed=math.hypot(vn, ve),
            course=wrap_2pi(math.atan2(ve, vn)),
            vertical_speed=-read["velocities/v-down-fps"]() * FT,
            airspeed=read["velocities/vtrue-fps"]() * FT,
            roll=read["attitude/phi-rad"](),
            pitch=read["attitude/theta-rad"](),
            heading=wrap_2pi(read["attitude/psi-rad"]()),
            throttle=read["fcs/throttle-pos-norm"](),
            battery_percent=max(0.0, 100.0 * (1.0 - self._energy_j / self._capacity_j)),
            stalled=read["aero/alpha-deg"]() > STALL_ALPHA_DEG,
        )

    def shutdown(self) -> None:
        """Release the JSBSim instance (idempotent)."""
        self._fdm = None
        self._read = {}  # its nodes go with it
        lifecycle.untrack(self)

    def __enter__(self) -> JSBSimAircraft:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.shutdown()
