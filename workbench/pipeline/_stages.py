"""The common stages of every design: vehicle, model, verification.

====================  ==================================================  =================
stage                 computes                                             uses
====================  ==================================================  =================
build_vehicle         the Vehicle (preset + overrides), parameter table    workbench.vehicles
build_model           trim + feasibility, the plant, its scaling           workbench.linearize
<variant>/<stage>     the kind's own stages (synthesis, gains …)           pipeline/kinds/
verify                every variant × scenario × fidelity in the           workbench.sim
                      nonlinear simulator, same seeds; requirements
====================  ==================================================  =================

A notebook calls them in the same order as the runner and gets the same objects::

    v = build_vehicle(d); m = build_model(d, v)
    ctx = variant_context(d, "hinf", v, m); results = run_variant(ctx)
    ver = verify(d, v, m, {"hinf": (ctx, results)})
"""

from __future__ import annotations

import concurrent.futures as cf
import copy
import math
import time

import numpy as np

from ..errors import InfeasibleTrim, ModelError
from ..parallel import env_threads
from ..results import Check
from . import _scenarios as sc
from ._kinds import VariantContext, get_kind
from ._metrics import FlightSignals, envelope
from ._results import FlightResult, ModelResult, VehicleResult, VerificationResult
from ._spec import METRICS, Design

__all__ = ["build_vehicle", "build_model", "variant_context", "run_variant", "verify"]


# ------------------------------------------------------------------ stage: vehicle


def build_vehicle(design: Design) -> VehicleResult:
    """The vehicle of ``design`` with its parameter table (value, unit, source, guess).

    Parameters
    ----------
    design : Design
        Its ``vehicle`` (preset and overrides) and ``model.ignore_limits`` are read.

    Returns
    -------
    VehicleResult
        The vehicle, the one flown in simulation (without speed and thrust limits when
        ``model.ignore_limits``) and the parameter table.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> veh.preset, veh.mass, veh.n_rotors
    ('crazyflie21', 0.03, 4)
    """
    from ..vehicles import load

    ov = dict(design.vehicle.overrides)
    vehicle = load(design.vehicle.preset, **ov)
    sim_vehicle = vehicle
    if design.model.ignore_limits:
        sim_vehicle = load(
            design.vehicle.preset, **{**ov, "omega_max": math.inf, "thrust_cap": None}
        )
    params = tuple(
        {
            "name": key,
            "value": rec.get("value"),
            "unit": rec.get("unit", ""),
            "source": rec.get("source", ""),
            "guess": bool(rec.get("guess", False)),
        }
        for key, rec in sorted(vehicle.sources.items())
    )
    return VehicleResult(
        preset=design.vehicle.preset,
        name=vehicle.name,
        description=getattr(vehicle, "description", ""),
        overrides=ov,
        n_rotors=vehicle.n_rotors,
        mass=float(vehicle.mass),
        parameters=params,
        limits_ignored=bool(design.model.ignore_limits),
        vehicle=vehicle,
        sim_vehicle=sim_vehicle,
    )


# ------------------------------------------------------------------ stage: model


def _feasibility_check(feas, explanation: str) -> Check:
    worst = max(
        (
            float(n) / float(m)
            for n, m in zip(feas.speed_needed, feas.speed_max)
            if math.isfinite(float(m)) and m > 0
        ),
        default=0.0,
    )
    return Check(
        "trim within the rotor-speed limits",
        "feasibility",
        bool(feas.verdict),
        worst,
        1.0,
        "× ω_max",
        "<=",
        "",
        "",
        "",
        explanation,
    )


def build_model(design: Design, vehicle: VehicleResult) -> ModelResult:
    """Trim, feasibility and the plant the variants are designed on.

    ``rotor_failure``: Lanzon's reduced spinning-hover model (A_r, B_r, C).  An
    infeasible trim does not stop the design: the model is built at the trim anyway
    and a failed feasibility check is recorded (unless ``model.ignore_limits``).
    ``hover``: the 12-state hover linearisation with wrench inputs [T, τ_x, τ_y, τ_z]
    (deviations from the trim) and every state as an output; a kind selects what it
    feeds back.  With ``model.actuator``, :meth:`ModelResult.design_plant` puts the
    motor lag and the sampling delay of a variant's rate on each input.

    Parameters
    ----------
    design : Design
        Its ``model`` section selects the plant.
    vehicle : VehicleResult
        The vehicle stage's result.

    Returns
    -------
    ModelResult
        The trim, feasibility verdict and linear plant (state-space matrices, poles,
        zeros, scalings).

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> model = pipeline.build_model(design, pipeline.build_vehicle(design))
    >>> model.kind, model.feasible, model.A.shape
    ('hover', True, (8, 8))
    """
    spec = design.model
    v = vehicle.vehicle
    tau_m = max(float(r.tau_m) for r in v.rotors)
    actuator = {"tau_m": tau_m, "pade_order": 1} if spec.actuator else None
    if spec.kind == "rotor_failure":
        return _rotor_failure_model(design, v, actuator)
    return _hover_model(design, v, actuator)


def _speed_rows(t, fd):
    rows = []
    for i, (w, wmax) in enumerate(zip(t.speeds, fd.get("speed_max", [math.inf] * len(t.speeds)))):
        wmax = float(wmax) if not isinstance(wmax, str) else math.inf
        rows.append(
            {
                "name": f"rotor {i + 1} speed (limit {wmax:.0f} rad/s)"
                if math.isfinite(wmax)
                else f"rotor {i + 1} speed",
                "value": float(w),
                "unit": "rad/s",
            }
        )
    return rows


def _model_result(
    kind,
    description,
    design,
    linear,
    plant,
    scaled,
    trim,
    feas,
    explanation,
    trim_rows,
    actuator,
    r_bar,
    failed_rotor=None,
    opposite_rotor=None,
):
    """A ModelResult from a linearisation: its plant's matrices, poles, zeros and the trim."""
    spec = design.model
    checks = () if spec.ignore_limits else (_feasibility_check(feas, explanation),)
    return ModelResult(
        kind=kind,
        description=description,
        failed_rotor=failed_rotor,
        opposite_rotor=opposite_rotor,
        feasible=bool(feas.verdict),
        explanation=explanation,
        limits_ignored=bool(spec.ignore_limits),
        trim=tuple(trim_rows),
        r_bar=float(r_bar),
        states=tuple(plant.state_labels),
        inputs=tuple(plant.input_labels),
        outputs=tuple(plant.output_labels),
        scalings={
            "inputs": [float(x) for x in linear.scaling.u],
            "outputs": [float(x) for x in linear.scaling.y],
        },
        actuator=actuator,
        A=np.asarray(plant.A),
        B=np.asarray(plant.B),
        C=np.asarray(plant.C),
        D=np.asarray(plant.D),
        poles=np.linalg.eigvals(np.asarray(plant.A)),
        zeros=np.asarray(plant.zeros() if hasattr(plant, "zeros") else [], complex),
        trim_speeds=np.asarray(trim.speeds, float),
        trim_state=np.asarray(trim.state, float),
        linear=linear,
        plant=plant,
        scaled=scaled,
        check_list=checks,
    )


def _rotor_failure_model(design, v, actuator) -> ModelResult:
    from ..linearize import rotor_failure_model

    spec = design.model
    if not 1 <= spec.failed_rotor <= v.n_rotors:
        raise ModelError(
            f"model.failed_rotor = {spec.failed_rotor}: {v.name} has rotors 1..{v.n_rotors}"
        )
    scaling = None
    hinf = [c for c in design.controllers.values() if c.kind == "hinf_loopsyn"]
    if hinf:  # the first H∞ variant's scaling, when it gives one
        sc_ = hinf[0].synthesis.scaling
        out = {}
        for key, val, name in (("u", sc_.inputs, "inputs"), ("y", sc_.outputs, "outputs")):
            if val != "auto":
                if len(val) != 3:
                    raise ModelError(
                        f"synthesis.scaling.{name}: got {len(val)} scales; the model has 3 {name}"
                    )
                out[key] = list(val)
        scaling = out or None
    try:
        model = rotor_failure_model(
            v,
            spec.failed_rotor,
            ignore_limits=spec.ignore_limits,
            scaling=scaling,
            geometry=spec.geometry,
        )
        explanation = model.feasibility.explanation
    except InfeasibleTrim as exc:  # reported as a failed check; the design goes on
        explanation = str(exc)
        model = rotor_failure_model(
            v, spec.failed_rotor, ignore_limits=True, scaling=scaling, geometry=spec.geometry
        )
    feas = model.feasibility
    plant = model.sys
    t = model.trim
    fd = feas.to_dict()
    trim_rows = [
        {"name": "spin rate r̄", "value": float(model.r_bar), "unit": "rad/s"},
        {"name": "total thrust u_f", "value": float(model.u_bar[0]), "unit": "N"},
        {"name": "yaw moment τ̄_r", "value": float(model.u_bar[2]), "unit": "N m"},
    ]
    trim_rows += _speed_rows(t, fd)
    trim_rows.append(
        {"name": "largest feasible mass", "value": float(feas.max_feasible_mass), "unit": "kg"}
    )
    description = (
        f"{v.name}, rotor {spec.failed_rotor} lost: reduced spinning-hover model "
        f"(A_r, B_r, C), {plant.nstates} states"
    )
    return _model_result(
        "rotor_failure",
        description,
        design,
        model,
        plant,
        model.scaled(),
        t,
        feas,
        explanation,
        trim_rows,
        actuator,
        model.r_bar,
        spec.failed_rotor,
        model.opposite_rotor,
    )


def _hover_model(design, v, actuator) -> ModelResult:
    from ..controllers.hover_loop import hover_loop_model
    from ..linearize import trim

    spec = design.model
    try:
        t = trim(v, ignore_limits=spec.ignore_limits)
        explanation = t.feasibility.explanation
    except InfeasibleTrim as exc:
        explanation = str(exc)
        t = trim(v, ignore_limits=True)
    feas = t.feasibility
    model = hover_loop_model(v, allow_flaps=True)  # a flap vehicle: τx, τy from the flaps
    plant, scaled = model.sys, model.scaled()
    fd = feas.to_dict()
    trim_rows = [{"name": "hover thrust", "value": float(v.mass * v.g), "unit": "N"}]
    trim_rows += _speed_rows(t, fd)
    description = (
        f"{v.name} at hover: linearisation with inputs {', '.join(plant.input_labels)} and "
        f"outputs {', '.join(plant.output_labels)}, {plant.nstates} states"
    )
    return _model_result(
        "hover",
        description,
        design,
        model,
        plant,
        scaled,
        t,
        feas,
        explanation,
        trim_rows,
        actuator,
        0.0,
    )


# ------------------------------------------------------------------ variants


def variant_context(
    design: Design, name: str, vehicle: VehicleResult, model: ModelResult
) -> VariantContext:
    """What the stages of variant ``name`` see.

    Parameters
    ----------
    design : Design
        The design.
    name : str
        A key of ``design.controllers``.
    vehicle : VehicleResult
        The vehicle stage's result.
    model : ModelResult
        The model stage's result.

    Returns
    -------
    VariantContext
        The design, the variant's name and spec, the vehicle and the model.

    Examples
    --------
    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> ctx = pipeline.variant_context(design, "adaptive", veh, pipeline.build_model(design, veh))
    >>> ctx.name, ctx.spec.kind, ctx.spec.adaptive.injection
    ('adaptive', 'cascaded_pd', 'acceleration')
    """
    return VariantContext(
        design=design, name=name, spec=design.controllers[name], vehicle=vehicle, model=model
    )


def run_variant(ctx: VariantContext) -> dict:
    """Run the kind's stages of one variant in order (no records; a notebook's shortcut).

    Parameters
    ----------
    ctx : VariantContext
        The variant, as :func:`variant_context` builds it.

    Returns
    -------
    dict
        Stage name -> that stage's result, in order; an exception of a stage propagates.

    Examples
    --------
    The PD's predicted static offset per newton of constant force is 1/(m k_p) = 8.33 m/N.

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> veh = pipeline.build_vehicle(design)
    >>> ctx = pipeline.variant_context(design, "pd", veh, pipeline.build_model(design, veh))
    >>> res = pipeline.run_variant(ctx)
    >>> list(res), [round(x, 2) for x in res["gains"].static_offset_per_newton]
    (['gains'], [8.33, 8.33, 5.56])
    """
    out: dict = {}
    for st in get_kind(ctx.spec.kind).stages:
        out[st.name] = st.func(ctx, **{n: out[n] for n in st.needs})
    return out


# ------------------------------------------------------------------ stage: verification


def _label(req) -> str:
    return f"{req.metric} after {req.after:g} s" if req.after > 0 else req.metric


def _fidelity(design: Design, fid: str):
    from ..sim import Fidelity

    if fid == "ideal":  # rotors that can pull only at ideal fidelity, when asked
        # the ideal plant is the design plant: its as-built rotors when designed on them
        sil = design.model is not None and getattr(design.model, "geometry", "nominal") == "sil"
        over = {"asymmetric_geometry": True} if sil else {}
        if design.vehicle.reversible_rotors:
            over["reversible_rotors"] = True
        return Fidelity.ideal(**over)
    return Fidelity.realistic(controller_delay=design.simulation.delay)


def _plant_r_bar(design, model, vehicle, fid) -> float:
    """The spin rate r̄ of the plant a flight flies: its own spinning equilibrium (the
    realistic plant's as-built rotors spin at another rate than the nominal ones), or the
    model's r̄ (0 at hover)."""
    if model.kind != "rotor_failure" or model.failed_rotor is None:
        return float(model.r_bar)
    from ..linearize import rotor_failure_model

    geometry = "sil" if _fidelity(design, fid).asymmetric_geometry else "nominal"
    return float(
        rotor_failure_model(
            vehicle, model.failed_rotor, ignore_limits=True, geometry=geometry
        ).r_bar
    )


def _requirements_for(design: Design, variant: str, scenario: str):
    return [
        r
        for r in design.requirements
        if (not r.variants or variant in r.variants)
        and (not r.scenarios or scenario in r.scenarios)
    ]


def _reference(design, model, scenario):
    """(ref for the simulator, f(t) -> 11-vector) of a scenario."""
    f = sc.reference_function(scenario, model.trim_state[:3])
    if model.kind == "rotor_failure":
        ref = scenario.reference
        if ref.kind == "hold" and ref.position is None:
            return None, f
        return (lambda t: np.r_[0.0, 0.0, 0.0, f(t)[2]]), f
    return f, f


def verify(
    design: Design, vehicle: VehicleResult, model: ModelResult, variants: dict
) -> VerificationResult:
    """Every variant flies every scenario at every fidelity in the nonlinear simulator.

    Parameters
    ----------
    design : Design
    vehicle, model : the common stage results
    variants : dict
        Variant name -> (VariantContext, {stage name: result}) of the variants whose
        stages succeeded.

    Returns
    -------
    VerificationResult
        The flights (per variant, scenario and fidelity), their metrics and the
        requirement checks.

    Notes
    -----
    Each flight is one batched :func:`workbench.sim.simulate` call over the scenario's
    seeded initial states; the same seed gives the same initial states, wind and noise
    for every variant.  ``ideal`` runs the controller at the physics rate, ``realistic``
    at the variant's rate with motor lag, saturation, sampled noisy sensors, the
    vehicle's as-built rotor geometry and (``simulation.delay``) a one-sample delay.
    A rotor-failure model designed on the as-built rotors (``model.geometry = "sil"``) is
    flown on them at ideal fidelity too.  The yaw-rate metrics measure r against the spin
    rate r̄ of the plant flown (its own spinning equilibrium), the saturation time counts
    both speed limits of every working rotor.

    Examples
    --------
    One short flight per variant and scenario at ideal fidelity, without the requirements (the
    design file flies 20 runs for 15 s at two fidelities).

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> design = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> quick = pipeline.with_changes(design, {
    ...     "simulation.fidelity": ["ideal"],
    ...     "scenarios.step.initial_states.count": 1, "scenarios.step.duration": 2.0,
    ...     "scenarios.hold.initial_states.count": 1, "scenarios.hold.duration": 2.0,
    ...     "requirements": [],
    ... })
    >>> veh = pipeline.build_vehicle(quick)
    >>> model = pipeline.build_model(quick, veh)
    >>> variants = {}
    >>> for name in quick.controllers:
    ...     ctx = pipeline.variant_context(quick, name, veh, model)
    ...     variants[name] = (ctx, pipeline.run_variant(ctx))
    >>> ver = pipeline.verify(quick, veh, model, variants)
    >>> len(ver.flights), all(f.outcomes.get("ok") == 1 for f in ver.flights)
    (4, True)
    """
    sim = design.simulation
    sensors = _sensors(sim)
    nr = vehicle.sim_vehicle.n_rotors
    needed = {r.metric for r in design.requirements}
    metric_names = [m for m in METRICS if m in needed] or ["max_abs_roll_pitch"]
    flights, data, results, checks, controllers = [], {}, {}, [], {}
    vinfo, sinfo = {}, {}
    for vname, (ctx, vres) in variants.items():
        kind = get_kind(ctx.spec.kind)
        controller = kind.controller(ctx, vres)
        controllers[vname] = controller
        vinfo[vname] = {
            "kind": ctx.spec.kind,
            "label": ctx.spec.label or vname,
            "rate_hz": float(ctx.spec.rate_hz),
            "description": kind.describe(ctx, vres) if kind.describe else "",
        }
    tasks = []
    for sname, scen in design.scenarios.items():
        lost = [f.rotor for f in scen.faults if f.kind == "rotor_loss"]
        working = np.ones(nr, bool)
        if model.failed_rotor is not None:
            working[model.failed_rotor - 1] = False
        for r in lost:
            working[r - 1] = False
        x0 = sc.initial_states(sim.seed, scen, model.trim_state, model.r_bar)
        sinfo[sname] = {
            "label": scen.label or sname,
            "description": scen.description,
            "duration": float(scen.duration),
            "count": int(scen.initial_states.count),
            "reference": scen.reference.kind,
        }
        for vname, (ctx, vres) in variants.items():
            for fid in sim.fidelity:
                tasks.append((vname, ctx, vres, sname, scen, fid, x0, working))

    def fly(task, own_copy):
        vname, ctx, vres, sname, scen, fid, x0, working = task
        # a controller keeps the state of the flight it flies: flights at once fly copies
        controller = copy.deepcopy(controllers[vname]) if own_copy else controllers[vname]
        return _fly(
            design, model, ctx, vres, controller, sname, scen, fid, x0, working,
            metric_names, sensors,
        )  # fmt: skip

    flown = map_flights(fly, tasks)
    for task, (flight, fdata, fchecks, res) in zip(tasks, flown):
        results[(task[0], task[3], task[5])] = res
        flights.append(flight)
        data.update(fdata)
        checks.extend(fchecks)
    return VerificationResult(
        variants=vinfo,
        scenarios=sinfo,
        fidelities=tuple(sim.fidelity),
        fidelity_settings={f: _fidelity(design, f).to_dict() for f in sim.fidelity},
        metrics={m: {"unit": METRICS[m][0], "meaning": METRICS[m][1]} for m in METRICS},
        metric_names=tuple(metric_names),
        flights=tuple(flights),
        data=data,
        results=results,
        controllers=controllers,
        check_list=tuple(checks),
    )


def map_flights(fly, jobs: list) -> list:
    """``[fly(job, own_copy) for job in jobs]``, the jobs at once in :func:`flight_threads`
    threads (the simulator's kernels release the GIL, so flights overlap on the cores) with
    ``own_copy`` True: each must fly its own copy of a controller, which keeps the state of
    the flight it flies. One thread: in order, ``own_copy`` False."""
    threads = flight_threads(len(jobs))
    if threads > 1:
        with cf.ThreadPoolExecutor(threads, thread_name_prefix="flights") as pool:
            return list(pool.map(lambda job: fly(job, True), jobs))
    return [fly(job, False) for job in jobs]


def flight_threads(tasks: int) -> int:
    """Threads :func:`map_flights` flies flights on (the verification stage's, a campaign's
    re-flown worst ones): ``$WORKBENCH_SIM_THREADS``
    (default ``auto``: one per core this process may use, at most one per flight; ``1``
    flies them one after the other). Every flight gives the same numbers either way."""
    return env_threads("WORKBENCH_SIM_THREADS", tasks)


def _sensors(sim):
    """The realistic fidelity's sensors: the design's noise, rates that fit the physics rate.

    Each sensor keeps the simulator's default rate when the physics rate is a multiple of
    it, and otherwise the nearest slower rate that is (physics_hz / k, k a whole number).
    """
    from ..sim import Sensors

    base = Sensors()
    rates = {}
    for name in ("position_hz", "velocity_hz", "attitude_hz", "rate_hz"):
        k = max(1, math.ceil(sim.physics_hz / getattr(base, name) - 1e-9))
        rates[name] = sim.physics_hz / k
    return Sensors(
        position_std=sim.noise.position,
        velocity_std=sim.noise.velocity,
        attitude_std=sim.noise.attitude,
        rate_std=sim.noise.rates,
        **rates,
    )


class _Recorder:
    """A controller with ``log()`` (named (N, k) arrays of its state), recorded as it flies.

    It delegates the controller protocol and samples ``log()`` after the first update at
    or after each log time (every ``period`` s); :meth:`histories` holds each value until
    the next sample, on the simulator's log grid.
    """

    def __init__(self, controller, period: float):
        self.inner, self.period = controller, float(period)
        self.rate_hz = controller.rate_hz
        self._t, self._rows, self._next = [], [], 0.0

    def at_rate(self, hz: float):
        """Fly the controller's copy for rate ``hz`` (ideal fidelity), recorded by this one."""
        if hasattr(self.inner, "at_rate"):
            self.inner = self.inner.at_rate(hz)
            self.rate_hz = self.inner.rate_hz
        return self

    def reset(self, n: int) -> None:
        self.inner.reset(n)
        self._t, self._rows, self._next = [], [], 0.0

    def update(self, t, y, ref):
        u = self.inner.update(t, y, ref)
        if t >= self._next - 1e-9 * self.period:
            self._t.append(float(t))
            self._rows.append(
                {k: np.array(v, float, copy=True) for k, v in self.inner.log().items()}
            )
            self._next = (math.floor(t / self.period + 1e-9) + 1) * self.period
        return u

    def histories(self, t_log) -> dict:
        """{name: (N, T, k) array} on the log times ``t_log`` (zero-order hold)."""
        if not self._rows:
            return {}
        idx = np.searchsorted(np.asarray(self._t), np.asarray(t_log) + 1e-9, side="right") - 1
        idx = np.clip(idx, 0, len(self._t) - 1)
        return {k: np.stack([r[k] for r in self._rows], axis=1)[:, idx] for k in self._rows[0]}


def _bounds(sim, scen):
    """The validity box of a flight: ±``box`` about the origin or the scenario's goal."""
    from ..sim import Bounds

    c = np.zeros(3)
    if sim.box_centre == "goal":
        goal = sc.goal_position(scen)
        c = np.zeros(3) if goal is None else goal
    return Bounds(box_lo=tuple(c - sim.box), box_hi=tuple(c + sim.box))


def _fly(
    design, model, ctx, vres, controller, sname, scen, fid, x0, working, metric_names, sensors
):
    """One flight: a variant in a scenario at a fidelity; its summary, arrays and checks."""
    from ..sim import simulate

    sim = design.simulation
    vname = ctx.name
    nr = working.shape[0]
    ref, ref_f = _reference(design, model, scen)
    reqs = _requirements_for(design, vname, sname)
    decimate = max(1, int(round(sim.physics_hz / sim.log_hz)))
    if callable(getattr(controller, "log", None)):  # its internal state, on the log grid
        controller = _Recorder(controller, decimate / sim.physics_hz)
    t0 = time.perf_counter()
    res = simulate(
        ctx.vehicle.sim_vehicle,
        controller,
        x0,
        scen.duration,
        dt=1.0 / sim.physics_hz,
        fidelity=_fidelity(design, fid),
        ref=ref,
        disturbances=sc.disturbances(scen),
        faults=sc.faults(scen, model.failed_rotor),
        sensors=sensors,
        seed=sim.seed,
        decimate=decimate,
        bounds=_bounds(sim, scen),
    )
    seconds = time.perf_counter() - t0
    clog = controller.histories(res.t) if isinstance(controller, _Recorder) else {}
    if clog:
        res.info["controller_log"] = clog
    flown = controller.inner if isinstance(controller, _Recorder) else controller
    if callable(getattr(flown, "record", None)):
        # what the controller saw in this flight, kept with it: flights flown at once fly
        # copies of the controller, so the kinds' checks read the flight's, not the design's
        res.info["controller_record"] = flown.record()
    r_log = np.array([ref_f(float(t)) for t in res.t])
    p_ref = r_log[:, :3]
    ok = res.ok
    r_plant = _plant_r_bar(design, model, ctx.vehicle.sim_vehicle, fid)
    common = dict(
        t=res.t,
        x=res.x,
        u_cmd=res.u_cmd,
        valid=res.valid,
        ok=ok,
        u_max=res.u_max,
        u_min=res.u_min,
        r_trim=r_plant,
        working=working,
        p_ref=p_ref,
        yaw_ref=r_log[:, 9],
    )
    # the metrics and the summaries below read the same signals (Euler angles, errors,
    # saturated samples): each is computed once for the flight
    signals = FlightSignals(**common)

    def metric(m, after):
        return signals.metric(m, float(after))

    def worst_value(m, vals):
        return float(vals.mean()) if m == "diverged_fraction" else float(vals.max())

    pre = f"{vname}/{sname}/{fid}"
    data, checks, summary_metrics = {}, [], {}
    for m in metric_names:
        vals = metric(m, next((r.after for r in reqs if r.metric == m), 0.0))
        summary_metrics[m] = worst_value(m, vals)
        data[f"{pre}/metric/{m}"] = vals
    n_bad = int((~ok).sum())
    for req in reqs:
        if fid not in req.fidelity:
            continue
        vals = metric(req.metric, req.after)
        value = worst_value(req.metric, vals)
        if n_bad:
            expl = f"{n_bad} of {res.n} runs did not reach the end"
        elif np.all(vals == vals[0]):
            expl = f"the same value in all {res.n} runs"
        else:
            expl = f"worst of {res.n} runs: run {int(np.argmax(vals))}"
        checks.append(
            Check(
                _label(req),
                "requirement",
                bool(value <= req.max),
                value,
                req.max,
                METRICS[req.metric][0],
                "<=",
                fid,
                vname,
                sname,
                expl,
                metric=req.metric,
                after=float(req.after),
            )
        )
    kind = get_kind(ctx.spec.kind)
    if kind.analyse is not None:
        checks.extend(kind.analyse(ctx, vres, sname, scen, fid, res, p_ref))
    tilt = signals.tilt()  # max(|φ|, |θ|), what max_abs_roll_pitch reads
    rp = next((r for r in reqs if r.metric == "max_abs_roll_pitch"), None)
    score = metric("max_abs_roll_pitch", rp.after if rp is not None else 0.0)
    worst = int(np.argmax(np.where(np.isfinite(score), score, np.inf)))
    # the samples max_saturation_time counts: a working rotor at its zero floor or top speed
    sat_all = signals.saturated()
    perr = signals.position_error()
    for which, i in (("worst", worst), ("first", 0)):
        for key, hist in clog.items():
            data[f"{pre}/{which}/log/{key}"] = hist[i]
        data[f"{pre}/{which}/euler"] = signals.euler_of(i)
        data[f"{pre}/{which}/rates"] = res.x[i, :, 10:13]
        data[f"{pre}/{which}/position"] = res.x[i, :, 0:3]
        data[f"{pre}/{which}/rotors"] = res.x[i, :, 13 : 13 + nr]
    data[f"{pre}/worst/saturated"] = signals.saturated_any()[worst]
    data.update(
        {
            f"{pre}/t": res.t,
            f"{pre}/ref_position": p_ref,
            f"{pre}/ref_yaw": r_log[:, 9],
            f"{pre}/omega_max": res.u_max[:nr],
            f"{pre}/r_trim": np.array(r_plant),
            f"{pre}/env/tilt": envelope(tilt, res.valid),
            f"{pre}/env/yaw_rate_error": envelope(signals.yaw_rate_error(), res.valid),
            f"{pre}/env/position_error": envelope(perr, res.valid),
            f"{pre}/env/altitude_error": envelope(signals.altitude_error(), res.valid),
            f"{pre}/outcome": np.array([o.code for o in res.outcome], np.int8),
        }
    )
    counts: dict = {}
    for o in res.outcome:
        counts[str(o)] = counts.get(str(o), 0) + 1
    quantities = {}
    per_rotor = (sat_all & res.valid[..., None]).sum(axis=1).max(axis=0) * signals.dt_log()
    for i in np.flatnonzero(working):  # longest time at a limit of each working rotor
        quantities[f"rotor_{i + 1}_saturation_time"] = float(per_rotor[i])
    quantities["plant_r_bar"] = r_plant
    if model.opposite_rotor is not None:  # it can only push: how often it sits at zero
        o = model.opposite_rotor - 1
        at_zero = (res.u_cmd[..., o] <= 0.0) & res.valid
        quantities["opposite_rotor_zero_fraction"] = float(at_zero.sum() / max(res.valid.sum(), 1))
    flight = FlightResult(
        variant=vname,
        scenario=sname,
        fidelity=fid,
        n=res.n,
        outcomes=counts,
        metrics=summary_metrics,
        worst_run=worst,
        seconds=round(seconds, 3),
        messages=tuple(m for m, o in zip(res.messages(), ok) if not o)[:5],
        quantities=quantities,
    )
    return flight, data, checks, res
