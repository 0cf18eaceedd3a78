"""Campaigns: thousands of flights of one scenario with sampled parameters, and failure rates.

A design's ``[campaign]`` table flies ``flights`` flights of one scenario for every
variant at the chosen fidelities, each flight with its own draw of the uncertain
parameters (``[campaign.parameters.<name>]``: ``uniform``, ``normal`` with optional
bounds, or ``choice``) and of the scenario's random initial states, in chunks of
``chunk`` flights.  Chunk k uses child k of ``SeedSequence(simulation.seed)`` spawned
under the campaign's own key, so a chunk's flights (its draws, noise and turbulence)
are the same whichever executor runs it: in this process (default), a process pool
(``--workers N``) or a Dask cluster (``--scheduler tcp://host:8786``, through
``Client(address).get_executor()``).  Every variant flies the same draws.

What varies per flight inside one vectorised batch (exactly, through the simulator's
per-vehicle environment): ``mass`` and ``k_r`` (the plant's mass and rotational drag, every
axis; each flight flies exactly as that vehicle alone would, except that with the
computation delay the command held until the controller's first one arrives is the nominal
vehicle's hover input), ``inertia_factor`` (plant
inertia ÷ nominal), ``thrust_factor``
(≤ 1: thrust and reaction-torque coefficients k_f, k_m of every rotor ÷ nominal),
``wind_speed`` (mean wind along the scenario's wind direction, x when it has none),
``turbulence`` (Dryden σ: a unit-σ Dryden process scaled per vehicle),
``attitude_noise`` and ``rate_noise`` (band-limited sensor noise added to the measured
attitude and rates), ``fault_rotor`` and ``fault_time``
(a rotor lost in flight; flights that lose different rotors fly as separate batches).
The controllers are always the nominal design's: they are not told the draws.

A flight's metrics are the verification stage's, on its own plant: the saturation time
counts both the zero floor and the top speed, and a yaw-rate error is measured against the
spin rate r̄ of the plant flown (its spinning equilibrium with its drawn mass and k_r:
r̄ = m g d / k_r scales exactly as m / k_r about the nominal plant's r̄, which the inertia
and a common k_f, k_m factor leave unchanged).

A chunk returns per-flight metrics only (one value per requirement, the outcome and
the drawn parameters).  A flight fails a requirement when its metric exceeds the
limit (or is not finite); the failure probability is the fraction failed, with the
Wilson and the Clopper–Pearson 95 % intervals of ``scipy.stats.binomtest``.  The worst
flight of each requirement is flown again here, alone, with its own seed and draw,
for the report's plots (and its metric is checked against the chunk's).

Chunks are saved as they finish under ``<out>/.<run folder>.chunks/`` (one ``.npz``
each, written atomically, with a manifest of the design hash); a run interrupted
half-way resumes from them when run again with the same design and ``--out``, and
the folder is removed once the run folder is in place.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import model_validator

from ..errors import SpecError
from ..results import Check, Result, live
from ._base import Int, Name, Num, Spec, field as sfield

__all__ = [
    "Distribution",
    "CampaignParameters",
    "CampaignSpec",
    "CampaignResult",
    "run_design_campaign",
    "draw_parameters",
    "failure_interval",
]

#: Spawn key of the campaign's seeds under ``simulation.seed`` (apart from verification's).
CAMPAIGN_KEY = 14


class Distribution(Spec):
    """One sampled parameter: ``uniform`` on [low, high], ``normal`` (mean, std), clipped to
    [low, high] when given, or ``choice`` among ``values`` (equally likely, or ``weights``).

    Examples
    --------
    >>> from workbench.pipeline import Distribution
    >>> Distribution(distribution="normal", mean=1.0, std=0.05, low=0.9).high is None
    True
    >>> Distribution(distribution="choice", values=(1, 2)).values
    (1.0, 2.0)
    """

    distribution: Literal["uniform", "normal", "choice"] = sfield(doc="the law")
    low: Num | None = sfield(None, doc="uniform: lower end; normal: clip below (optional)")
    high: Num | None = sfield(None, doc="uniform: upper end; normal: clip above (optional)")
    mean: Num | None = sfield(None, doc="normal: mean")
    std: Num | None = sfield(None, ge=0, doc="normal: standard deviation")
    values: tuple[Num, ...] = sfield((), doc="choice: the values")
    weights: tuple[Num, ...] = sfield((), doc="choice: their probabilities (default equal)")

    @model_validator(mode="after")
    def _complete(self):
        d = self.distribution
        if d == "uniform":
            if self.low is None or self.high is None:
                raise ValueError("uniform: expected low and high")
            if not self.high >= self.low:
                raise ValueError(
                    f"got low = {self.low:g}, high = {self.high:g}; expected low <= high"
                )
        elif d == "normal":
            if self.mean is None or self.std is None:
                raise ValueError("normal: expected mean and std (and optionally low, high)")
            if self.low is not None and self.high is not None and not self.high >= self.low:
                raise ValueError(
                    f"got low = {self.low:g}, high = {self.high:g}; expected low <= high"
                )
        else:
            if not self.values:
                raise ValueError("choice: expected at least one value in values")
            if self.weights and (
                len(self.weights) != len(self.values)
                or any(w < 0 for w in self.weights)
                or not math.isclose(sum(self.weights), 1.0, rel_tol=1e-9, abs_tol=1e-12)
            ):
                raise ValueError(
                    f"weights: got {list(self.weights)}; expected {len(self.values)} "
                    f"non-negative numbers summing to 1"
                )
        return self

    def support(self) -> tuple[float, float]:
        """The smallest and largest value it can draw."""
        if self.distribution == "choice":
            return min(self.values), max(self.values)
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        return lo, hi

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws."""
        if self.distribution == "uniform":
            return rng.uniform(self.low, self.high, n)
        if self.distribution == "normal":
            x = rng.normal(self.mean, self.std, n)
            lo, hi = self.support()
            return np.clip(x, lo, hi)
        p = np.asarray(self.weights, float) if self.weights else None
        return rng.choice(np.asarray(self.values, float), size=n, p=p)


#: name -> (unit, meaning, allowed (low, high) of the values, choice only)
PARAMETERS = {
    "mass": ("kg", "vehicle mass", (0.0, math.inf), False),
    "k_r": ("N m s", "body rotational drag, every axis", (0.0, math.inf), False),
    "inertia_factor": ("-", "plant inertia ÷ nominal", (0.0, math.inf), False),
    "thrust_factor": ("-", "k_f and k_m of every rotor ÷ nominal (at most 1)", (0.0, 1.0), False),
    "wind_speed": (
        "m/s",
        "mean wind speed along the scenario's wind direction",
        (0.0, math.inf),
        False,
    ),
    "turbulence": (
        "m/s",
        "Dryden gust intensity σ (replaces the scenario's)",
        (0.0, math.inf),
        False,
    ),
    "attitude_noise": (
        "rad",
        "σ of band-limited (25 Hz) noise on the measured attitude",
        (0.0, math.inf),
        False,
    ),
    "rate_noise": (
        "rad/s",
        "σ of band-limited (25 Hz) noise on the measured rates",
        (0.0, math.inf),
        False,
    ),
    "fault_rotor": (
        "-",
        "1-based rotor lost in flight (choice of integers)",
        (1.0, math.inf),
        True,
    ),
    "fault_time": ("s", "when that rotor is lost", (0.0, math.inf), False),
}


class CampaignParameters(Spec):
    """The sampled parameters of a campaign (each optional; see the module's table).

    Examples
    --------
    >>> from workbench.pipeline import CampaignParameters
    >>> p = CampaignParameters(thrust_factor={"distribution": "uniform", "low": 0.8, "high": 1.0})
    >>> p.thrust_factor.support(), p.mass is None
    ((0.8, 1.0), True)
    """

    mass: Distribution | None = sfield(None, unit="kg", doc=PARAMETERS["mass"][1])
    k_r: Distribution | None = sfield(None, unit="N m s", doc=PARAMETERS["k_r"][1])
    inertia_factor: Distribution | None = sfield(
        None, unit="-", doc=PARAMETERS["inertia_factor"][1]
    )
    thrust_factor: Distribution | None = sfield(None, unit="-", doc=PARAMETERS["thrust_factor"][1])
    wind_speed: Distribution | None = sfield(None, unit="m/s", doc=PARAMETERS["wind_speed"][1])
    turbulence: Distribution | None = sfield(None, unit="m/s", doc=PARAMETERS["turbulence"][1])
    attitude_noise: Distribution | None = sfield(
        None, unit="rad", doc=PARAMETERS["attitude_noise"][1]
    )
    rate_noise: Distribution | None = sfield(None, unit="rad/s", doc=PARAMETERS["rate_noise"][1])
    fault_rotor: Distribution | None = sfield(
        None, unit="-", doc=PARAMETERS["fault_rotor"][1] + "; choice only"
    )
    fault_time: Distribution | None = sfield(
        None, unit="s", doc=PARAMETERS["fault_time"][1] + " (default 0 s)"
    )

    @model_validator(mode="after")
    def _ranges(self):
        errs = []
        for name, (_, _, (lo, hi), choice_only) in PARAMETERS.items():
            d = getattr(self, name)
            if d is None:
                continue
            if choice_only and d.distribution != "choice":
                errs.append(
                    f"{name}.distribution: got {d.distribution!r}; expected 'choice' "
                    f"({PARAMETERS[name][1]})"
                )
                continue
            a, b = d.support()
            if d.distribution == "normal" and (
                lo > -math.inf and d.low is None or hi < math.inf and d.high is None
            ):
                errs.append(
                    f"{name}: a normal law needs low and high within [{lo:g}, {hi:g}] "
                    f"(clip bounds), got low = {d.low}, high = {d.high}"
                )
            elif a < lo or b > hi or (name in ("inertia_factor", "mass") and a <= 0):
                errs.append(
                    f"{name}: got values in [{a:g}, {b:g}]; expected within [{lo:g}, {hi:g}]"
                )
            if name == "fault_rotor" and any(v != int(v) for v in d.values):
                errs.append(
                    f"fault_rotor.values: got {list(d.values)}; expected whole rotor numbers"
                )
        if self.fault_time is not None and self.fault_rotor is None:
            errs.append("fault_time: given without fault_rotor; expected the rotor it is lost")
        if errs:
            raise ValueError("; ".join(errs))
        return self

    def drawn(self) -> dict:
        """name -> Distribution of the parameters given, in the table's order."""
        return {k: getattr(self, k) for k in PARAMETERS if getattr(self, k) is not None}


class CampaignSpec(Spec):
    """A Monte-Carlo campaign of one scenario: how many flights, chunks, what is sampled.

    Examples
    --------
    >>> from workbench.pipeline import CampaignSpec
    >>> c = CampaignSpec(flights=1000, parameters={"inertia_factor": {
    ...     "distribution": "uniform", "low": 0.8, "high": 1.2}})
    >>> c.flights, c.chunk, c.fidelity, list(c.parameters.drawn())
    (1000, 500, ('realistic',), ['inertia_factor'])
    """

    flights: Int = sfield(
        1000, ge=1, le=10_000_000, doc="flights per variant and fidelity (`--flights` overrides it)"
    )
    chunk: Int = sfield(
        500, ge=1, le=100_000, doc="flights per task (one vectorised batch, one seed)"
    )
    scenario: Name | None = sfield(None, doc="the scenario flown; default: the first")
    variants: tuple[Name, ...] = sfield((), doc="variants flown; empty: every variant")
    fidelity: tuple[Literal["ideal", "realistic"], ...] = sfield(
        ("realistic",), min_length=1, doc="fidelities flown (each in simulation.fidelity)"
    )
    failure_probability_max: Num | None = sfield(
        None,
        ge=0,
        le=1,
        doc="a check per variant and fidelity: the upper end of the Clopper–Pearson 95 % "
        "interval of the overall failure probability is at most this",
    )
    parameters: CampaignParameters = sfield(CampaignParameters, doc="the sampled parameters")


def campaign_cross_errors(d) -> list[str]:
    """Cross-field problems of ``[campaign]`` as ``"dotted.key: message"`` lines."""
    c = getattr(d, "campaign", None)
    if c is None:
        return []
    errs = []
    if c.scenario is not None and d.scenarios is not None and c.scenario not in d.scenarios:
        errs.append(
            f"campaign.scenario: got {c.scenario!r}; expected one of {', '.join(map(repr, d.scenarios))}"
        )
    for n in c.variants:
        if d.controllers is not None and n not in d.controllers:
            errs.append(
                f"campaign.variants: got {n!r}; expected one of {', '.join(map(repr, d.controllers))}"
            )
    if d.simulation is not None:
        for f in c.fidelity:
            if f not in d.simulation.fidelity:
                errs.append(
                    f"campaign.fidelity: got {f!r}; expected one of simulation.fidelity = "
                    f"{list(d.simulation.fidelity)}"
                )
    return errs


def campaign_flights(d) -> int:
    """Single-vehicle flights the campaign of design ``d`` flies (0 without one)."""
    c = getattr(d, "campaign", None)
    if c is None:
        return 0
    return int(c.flights) * (len(c.variants) or len(d.controllers)) * len(c.fidelity)


def campaign_steps(d) -> float:
    """Vehicle-steps the campaign of design ``d`` simulates (0 without one)."""
    c = getattr(d, "campaign", None)
    if c is None:
        return 0.0
    sc = d.scenarios[c.scenario] if c.scenario else next(iter(d.scenarios.values()))
    nv = len(c.variants) or len(d.controllers)
    return float(c.flights) * nv * len(c.fidelity) * sc.duration * d.simulation.physics_hz


# ------------------------------------------------------------------ drawing


def draw_parameters(spec: CampaignSpec, n: int, seed: np.random.SeedSequence) -> dict:
    """The sampled parameters of ``n`` flights from one chunk's seed.

    Parameters
    ----------
    spec : CampaignSpec
    n : int
        Flights in the chunk.
    seed : numpy.random.SeedSequence
        The chunk's seed (not consumed: its first child draws the parameters).

    Returns
    -------
    dict
        name -> (n,) array, in the order of the parameters table; each from its own
        stream, so adding a parameter does not change the others' draws.

    Examples
    --------
    >>> import numpy as np
    >>> spec = CampaignSpec(parameters={"thrust_factor": {
    ...     "distribution": "uniform", "low": 0.9, "high": 1.0}})
    >>> p = draw_parameters(spec, 4, np.random.SeedSequence(1))
    >>> p["thrust_factor"].shape, bool(((0.9 <= p["thrust_factor"]) & (p["thrust_factor"] <= 1)).all())
    ((4,), True)
    """
    from ..sim import child_seed

    out = {}
    for name, dist in spec.parameters.drawn().items():
        k = list(PARAMETERS).index(name)
        out[name] = dist.draw(np.random.default_rng(child_seed(seed, 0, k)), n)
    return out


# ------------------------------------------------------------------ per-flight disturbances and faults


class _Scaled:
    """A disturbance whose output is multiplied per vehicle.

    Dryden filters and white noise are linear in σ, so vehicle i sees a process of
    intensity σ_i = scale_i × σ with the same spectrum: the same law as a disturbance
    built with σ_i (not the same sample path as one, whose initial-state factorisation
    may differ)."""

    def __init__(self, inner, scale):
        self.inner = inner
        self.target = inner.target
        self.scale = np.asarray(scale, float)[:, None]

    def reset(self, n, rng):
        self.inner.reset(n, rng)

    def sample(self, t, dt):
        v = self.inner.sample(t, dt)
        if isinstance(v, dict):
            return {k: w * self.scale for k, w in v.items()}
        return v * self.scale

    def values(self, times, dt):
        """Samples at m successive times, (m, n, dim): the inner disturbance's ``values``
        (or its samples one by one) times the scale, as m :meth:`sample` calls give them."""
        from ..sim import batched_values

        batched = batched_values(self.inner)  # None when ``values`` does not stand for sample
        if batched is not None:
            return batched(times, dt) * self.scale
        rows = [self.inner.sample(t, dt) for t in times]
        rows = [r[self.target] if isinstance(r, dict) else r for r in rows]
        return np.stack(rows) * self.scale


@dataclass(frozen=True)
class _Factors:
    """At t = 0: each vehicle's inertia and rotor coefficients scaled by its draw, its own
    mass and k_r."""

    inertia: np.ndarray | None
    thrust: np.ndarray | None
    mass: np.ndarray | None = None
    k_r: np.ndarray | None = None
    t: float = 0.0

    def apply(self, env) -> None:
        if self.mass is not None or self.k_r is not None:
            env.set_body(mass=self.mass, k_r=self.k_r)
        if self.inertia is not None:
            env.inertia_scale[:] = env.inertia_scale * self.inertia
        if self.thrust is not None:
            env.rotor_effectiveness[...] = env.rotor_effectiveness * self.thrust[:, None]


# ------------------------------------------------------------------ one chunk

_SETUP: dict = {}


def _setup(raw: dict):
    """(design, vehicle, model, {variant: (ctx, results, controller)}) of a design, built
    once per process (a process that already holds it, as the parent does, reuses it)."""
    from ._kinds import get_kind
    from ._spec import parse_design
    from ._stages import build_model, build_vehicle, run_variant, variant_context

    key = json.dumps(raw, sort_keys=True, default=str)
    if key in _SETUP:
        return _SETUP[key]
    design = parse_design(raw, check_vehicle=False)
    veh = build_vehicle(design)
    model = build_model(design, veh)
    variants = {}
    for name in _variants(design):
        ctx = variant_context(design, name, veh, model)
        res = run_variant(ctx)
        variants[name] = (ctx, res, get_kind(ctx.spec.kind).controller(ctx, res))
    _SETUP.clear()  # one design at a time per process
    _SETUP[key] = (design, veh, model, variants)
    return _SETUP[key]


def _remember(design, veh, model, variants_done: dict) -> None:
    """Seed the per-process cache with the runner's own results (no second synthesis)."""
    from ._kinds import get_kind

    key = json.dumps(design.to_dict(), sort_keys=True, default=str)
    variants = {}
    for name in _variants(design):
        if name in variants_done:
            ctx, res = variants_done[name]
            variants[name] = (ctx, res, get_kind(ctx.spec.kind).controller(ctx, res))
    _SETUP.clear()
    _SETUP[key] = (design, veh, model, variants)


_THREAD = threading.local()


def _own_controller(controller):
    """This thread's copy of a cached controller.

    A controller keeps the state of the flights it flies (``reset(n)`` sizes it), so two
    chunks flown at once by threads of one process (``workbench run --threads``, a Dask
    worker with several threads) must not share one: the thread that built it flies it,
    every other thread a deep copy made once."""
    if threading.current_thread() is threading.main_thread():
        return controller
    copies = getattr(_THREAD, "copies", None)
    if copies is None:
        copies = _THREAD.copies = {}
    hit = copies.get(id(controller))
    if hit is None or hit[0] is not controller:
        hit = copies[id(controller)] = (controller, copy.deepcopy(controller))
    return hit[1]


def _variants(design) -> list:
    c = design.campaign
    return list(c.variants) if c.variants else list(design.controllers)


def _scenario(design):
    c = design.campaign
    name = c.scenario or next(iter(design.scenarios))
    return name, design.scenarios[name]


def _requirements(design, variant, sname, fid):
    from ._stages import _requirements_for

    return [r for r in _requirements_for(design, variant, sname) if fid in r.fidelity]


def _r_trim(design, model, vehicle, fid, g, n):
    """The spin rate r̄ each flight's plant holds (float, or (n, 1) with drawn mass, k_r).

    The verification stage's r̄ of the nominal plant flown, scaled by m / k_r about the
    yaw axis: the spinning trim balances the weight with thrusts linear in it, and the
    yaw torque they give against k_r r̄, so r̄ ∝ m / k_r exactly."""
    from ._stages import _plant_r_bar

    r0 = _plant_r_bar(design, model, vehicle, fid)
    if model.kind != "rotor_failure" or model.failed_rotor is None:
        return r0
    if "mass" not in g and "k_r" not in g:
        return r0
    m = g["mass"] if "mass" in g else np.full(n, vehicle.mass)
    k = g["k_r"] if "k_r" in g else np.full(n, float(vehicle.k_r[2]))
    with np.errstate(divide="ignore"):
        return (r0 * (m / vehicle.mass) * (float(vehicle.k_r[2]) / k))[:, None]


def _fly_group(
    design, veh, model, controller, ctx_name, sname, scen, fid, idx, p, x0, sim_seed, keep=False
):
    """Fly the flights ``idx`` of a chunk that share one lost rotor."""
    from ..sim import simulate, vehicle_seed
    from . import _scenarios as sc
    from ._metrics import per_run_metric
    from ._stages import _bounds, _fidelity, _reference, _sensors

    sim = design.simulation
    n = len(idx)
    nr = veh.sim_vehicle.n_rotors
    g = {k: v[idx] for k, v in p.items()}
    vehicle = veh.sim_vehicle
    working = np.ones(nr, bool)
    if model.failed_rotor is not None:
        working[model.failed_rotor - 1] = False
    for f in scen.faults:
        if f.kind == "rotor_loss":
            working[f.rotor - 1] = False
    faults = [
        _Factors(g.get("inertia_factor"), g.get("thrust_factor"), g.get("mass"), g.get("k_r"))
    ]
    faults += sc.faults(scen, model.failed_rotor)
    if "fault_rotor" in g:
        rotor = int(g["fault_rotor"][0])
        if not 1 <= rotor <= nr:
            raise SpecError(
                "campaign.parameters.fault_rotor",
                f"got rotor {rotor}; {vehicle.name} has rotors 1..{nr}",
            )
        working[rotor - 1] = False
        from ..dynamics.faults import RotorLoss

        times = g.get("fault_time", np.zeros(n))
        for t in np.unique(times):
            faults.append(RotorLoss(t=float(t), rotor=rotor, vehicles=np.flatnonzero(times == t)))
    dist = _disturbances(scen, g, n)
    ref, ref_f = _reference(design, model, scen)
    decimate = max(1, int(round(sim.physics_hz / sim.log_hz)))
    res = simulate(
        vehicle,
        controller,
        x0[idx],
        scen.duration,
        dt=1.0 / sim.physics_hz,
        fidelity=_fidelity(design, fid),
        ref=ref,
        disturbances=dist,
        faults=faults,
        sensors=_sensors(sim),
        seed=[vehicle_seed(sim_seed, int(i)) for i in idx],
        decimate=decimate,
        bounds=_bounds(sim, scen),
    )
    r_log = np.array([ref_f(float(t)) for t in res.t])
    common = dict(
        t=res.t,
        x=res.x,
        u_cmd=res.u_cmd,
        valid=res.valid,
        ok=res.ok,
        u_max=res.u_max,
        u_min=res.u_min,
        r_trim=_r_trim(design, model, vehicle, fid, g, n),
        working=working,
        p_ref=r_log[:, :3],
        yaw_ref=r_log[:, 9],
    )
    values = [
        per_run_metric(r.metric, after=r.after, **common)
        for r in _requirements(design, ctx_name, sname, fid)
    ]
    codes = np.array([o.code for o in res.outcome], np.int8)
    return values, codes, (res, r_log) if keep else None


def _disturbances(scen, g, n):
    """The scenario's disturbances with the drawn wind, turbulence and sensor noise."""
    from ..dynamics.disturbances import ConstantWind, DrydenTurbulence, SensorNoise
    from . import _scenarios as sc

    w = scen.wind
    drawn_wind = "wind_speed" in g or "turbulence" in g
    base = (
        sc.disturbances(
            scen.model_copy(
                update={"wind": w.model_copy(update={"mean": (0.0, 0.0, 0.0), "turbulence": 0.0})}
            )
        )
        if drawn_wind
        else sc.disturbances(scen)
    )
    out = list(base)
    if drawn_wind:
        mean = np.asarray(w.mean, float)
        speed0 = float(np.linalg.norm(mean))
        direction = mean / speed0 if speed0 > 0 else np.array([1.0, 0.0, 0.0])
        speed = g["wind_speed"] if "wind_speed" in g else np.full(n, speed0)
        if np.any(speed > 0):
            out.append(ConstantWind(speed[:, None] * direction[None, :], target="wind_velocity"))
        sigma = g["turbulence"] if "turbulence" in g else np.full(n, w.turbulence)
        if np.any(sigma > 0):
            # the scenario's Dryden model (scales 50, 50, 10 m) at the nominal airspeed, σ = 1
            airspeed = max(speed0, 1.0)
            dryden = DrydenTurbulence(
                [1.0] * 3,
                [50.0, 50.0, 10.0],
                airspeed=airspeed,
                heading=math.atan2(direction[1], direction[0]),
            )
            out.append(_Scaled(dryden, sigma))
    # three components each, added to the quaternion's vector part (a small rotation δ about
    # a body axis moves it by δ/2) or to the body rates
    for name, first, sig in (("attitude_noise", 7, 0.5), ("rate_noise", 10, 1.0)):
        if name in g and np.any(g[name] > 0):
            noise = SensorNoise(3, sigma=sig, bandwidth=25.0, first=first)
            out.append(_Scaled(noise, g[name]))
    return out


def _chunk_inputs(design, model, scen, n, seed):
    """(parameters, x0, simulator seed) of a chunk of ``n`` flights."""
    from ..sim import child_seed
    from . import _scenarios as sc

    p = draw_parameters(design.campaign, n, seed)
    x_seed = int(child_seed(seed, 1).generate_state(1, np.uint64)[0])
    chunk_scen = scen.model_copy(
        update={"initial_states": scen.initial_states.model_copy(update={"count": n})}
    )
    x0 = sc.initial_states(x_seed, chunk_scen, model.trim_state, model.r_bar)
    return p, x0, child_seed(seed, 2)


def _groups(p, n):
    """Index arrays of the flights that lose the same rotor (all of them without one)."""
    if "fault_rotor" not in p:
        return [np.arange(n)]
    _, inv = np.unique(p["fault_rotor"], return_inverse=True)
    return [np.flatnonzero(inv.ravel() == j) for j in range(inv.max() + 1)]


def fly_chunk(task: dict, seed: np.random.SeedSequence) -> dict:
    """Fly one chunk of a design's campaign: per-flight metrics, outcomes and draws.

    A module-level function (picklable for a process pool or a Dask cluster); the
    worker builds the design's controllers once and keeps them.

    Parameters
    ----------
    task : dict
        ``design`` (the resolved design as plain data) and ``n`` (flights).
    seed : numpy.random.SeedSequence
        The chunk's seed.

    Returns
    -------
    dict
        ``param/<name>`` (n,), ``metric/<variant>/<fidelity>/<i>`` (n,) for requirement
        i of that flight, ``outcome/<variant>/<fidelity>`` (n,) outcome codes.
    """
    design, veh, model, variants = _setup(task["design"])
    sname, scen = _scenario(design)
    n = int(task["n"])
    p, x0, sim_seed = _chunk_inputs(design, model, scen, n, seed)
    out = {f"param/{k}": v for k, v in p.items()}
    groups = _groups(p, n)
    for vname, (_ctx, _res, cached) in variants.items():
        controller = _own_controller(cached)
        for fid in design.campaign.fidelity:
            reqs = _requirements(design, vname, sname, fid)
            vals = [np.full(n, np.nan) for _ in reqs]
            codes = np.zeros(n, np.int8)
            for idx in groups:
                v, c, _ = _fly_group(
                    design, veh, model, controller, vname, sname, scen, fid, idx, p, x0, sim_seed
                )
                for a, b in zip(vals, v):
                    a[idx] = b
                codes[idx] = c
            for i, a in enumerate(vals):
                out[f"metric/{vname}/{fid}/{i}"] = a
            out[f"outcome/{vname}/{fid}"] = codes
    return out


# ------------------------------------------------------------------ statistics


def failure_interval(failed: int, n: int, confidence: float = 0.95) -> dict:
    """Fraction failed with its Wilson and Clopper–Pearson intervals.

    Parameters
    ----------
    failed : int
        Flights that failed.
    n : int
        Flights flown (at least 1).
    confidence : float, default 0.95

    Returns
    -------
    dict
        ``failed``, ``n``, ``fraction``, ``wilson`` and ``clopper_pearson`` ([low, high]),
        from ``scipy.stats.binomtest(failed, n).proportion_ci``.

    Examples
    --------
    Two failures in ten flights (Wilson: 0.057 to 0.510; Clopper–Pearson: 0.025 to 0.556).

    >>> r = failure_interval(2, 10)
    >>> [round(x, 3) for x in r["wilson"]], [round(x, 3) for x in r["clopper_pearson"]]
    ([0.057, 0.51], [0.025, 0.556])
    """
    from scipy.stats import binomtest

    if not (isinstance(n, (int, np.integer)) and n >= 1 and 0 <= failed <= n):
        raise SpecError(
            "failure_interval",
            f"got failed = {failed!r}, n = {n!r}; expected 0 <= failed <= n, n >= 1",
        )
    bt = binomtest(int(failed), int(n))
    w = bt.proportion_ci(confidence_level=confidence, method="wilson")
    cp = bt.proportion_ci(confidence_level=confidence, method="exact")
    return {
        "failed": int(failed),
        "n": int(n),
        "fraction": failed / n,
        "wilson": [float(w.low), float(w.high)],
        "clopper_pearson": [float(cp.low), float(cp.high)],
    }


@dataclass(frozen=True, eq=False)
class CampaignResult(Result):
    """Stage ``campaign``: failure probabilities per requirement and overall, with intervals.

    Attributes
    ----------
    scenario : str
    flights : int
        Flights per variant and fidelity.
    chunk : int
    chunks : int
    executor : str
    resumed : int
        Chunks read back from an interrupted run.
    resubmitted : int
        Chunks submitted again after their worker died.
    parameters : dict
        name -> {unit, meaning, distribution table}.
    summaries : tuple of dict
        One per variant and fidelity: ``variant``, ``fidelity``, ``requirements``
        (each: metric, after, max, unit, failed, n, fraction, wilson, clopper_pearson,
        worst: {value, flight, parameters, reflown_value}; flight None when every flight
        gave the same value) and ``overall``.
    data : dict
        Per-flight arrays (``<variant>/<fidelity>/metric/<i>``, ``param/<name>``,
        ``outcome``) and the worst flights' histories.

    Examples
    --------
    >>> from workbench.pipeline import CampaignResult
    >>> {"summaries", "data"} <= set(CampaignResult.__dataclass_fields__)
    True
    """

    scenario: str
    flights: int
    chunk: int
    chunks: int
    executor: str
    resumed: int
    resubmitted: int
    seconds: float
    parameters: dict
    summaries: tuple
    data: dict = field(default_factory=dict)
    check_list: tuple = live(())

    def arrays(self) -> dict:
        return dict(self.data)

    def checks(self) -> tuple:
        return self.check_list

    def summary(self, variant: str, fidelity: str) -> dict:
        """The summary of one variant at one fidelity."""
        for s in self.summaries:
            if (s["variant"], s["fidelity"]) == (variant, fidelity):
                return s
        raise KeyError(f"no campaign summary for {variant}/{fidelity}")


# ------------------------------------------------------------------ the stage


class _ChunkStore:
    """Chunks saved as they finish (one npz each, atomic) beside the run folder."""

    def __init__(self, folder: Path | None, manifest: dict):
        self.folder = folder
        self.manifest = manifest
        if folder is None:
            return
        mf = folder / "manifest.json"
        if folder.is_dir():
            try:
                same = json.loads(mf.read_text(encoding="utf-8")) == manifest
            except (OSError, ValueError):
                same = False
            if not same:  # another design's or a corrupt store: start again
                shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".manifest.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(manifest), encoding="utf-8")
        os.replace(tmp, mf)

    def load(self) -> dict:
        done = {}
        if self.folder is None:
            return done
        for f in sorted(self.folder.glob("chunk-*.npz")):
            try:
                with np.load(f, allow_pickle=False) as z:
                    done[int(f.stem.split("-")[1])] = {k: z[k] for k in z.files}
            except (OSError, ValueError, EOFError, KeyError):
                f.unlink(missing_ok=True)  # a torn file: fly that chunk again
        return done

    def save(self, i: int, result: dict) -> None:
        if self.folder is None:
            return
        tmp = self.folder / f".chunk-{i:06d}.{os.getpid()}.tmp.npz"
        np.savez(tmp, **result)
        os.replace(tmp, self.folder / f"chunk-{i:06d}.npz")


def run_design_campaign(
    design,
    vehicle,
    model,
    variants: dict,
    *,
    executor=None,
    workers: int | None = None,
    chunk_dir: Path | None = None,
) -> CampaignResult:
    """Fly a design's ``[campaign]``: every chunk on the executor, then the statistics.

    Parameters
    ----------
    design : Design
        With a ``campaign`` table.
    vehicle, model : the common stage results
    variants : dict
        Variant name -> (VariantContext, {stage: result}) of the variants whose stages
        succeeded (the campaign flies those of them it names).
    executor : concurrent.futures.Executor, optional
        Default: in this process.  A ``Client(address).get_executor()`` of a Dask cluster.
    workers : int, optional
        A process pool of this many workers instead (rebuilt if a worker dies).
    chunk_dir : Path, optional
        Where chunks are saved as they finish and read back on a rerun (no saving when None).

    Returns
    -------
    CampaignResult

    Examples
    --------
    A hundred flights of the Crazyflie PD hold with a sampled thrust loss, in chunks of 50.

    >>> from pathlib import Path
    >>> import workbench as wb
    >>> from workbench import pipeline
    >>> d = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
    >>> d = pipeline.with_changes(d, {"controllers": {"pd": d.controllers["pd"].to_plain()},
    ...     "scenarios.hold.duration": 1.0, "requirements": [
    ...         {"metric": "max_altitude_error", "max": 0.02, "fidelity": ["ideal"]}],
    ...     "campaign": {"flights": 100, "chunk": 50, "fidelity": ["ideal"], "scenario": "hold",
    ...         "parameters": {"thrust_factor": {"distribution": "uniform", "low": 0.9, "high": 1.0}}}})
    >>> v = pipeline.build_vehicle(d); m = pipeline.build_model(d, v)
    >>> ctx = pipeline.variant_context(d, "pd", v, m)
    >>> c = run_design_campaign(d, v, m, {"pd": (ctx, pipeline.run_variant(ctx))})
    >>> s = c.summary("pd", "ideal")["overall"]
    >>> s["n"], c.chunks, 0 < s["fraction"] < 1
    (100, 2, True)
    """
    import time

    from ..sim import run_campaign
    from ._spec import METRICS

    spec = design.campaign
    t0 = time.perf_counter()
    _remember(design, vehicle, model, variants)
    sname, scen = _scenario(design)
    names = [v for v in _variants(design) if v in variants]
    sizes = [min(spec.chunk, spec.flights - k) for k in range(0, spec.flights, spec.chunk)]
    raw = design.to_dict()
    root = np.random.SeedSequence(design.simulation.seed, spawn_key=(CAMPAIGN_KEY,))
    store = _ChunkStore(
        chunk_dir,
        {"design_hash": design.hash, "flights": spec.flights, "chunk": spec.chunk},
    )
    done = store.load()
    camp = run_campaign(
        fly_chunk,
        [{"design": raw, "n": n} for n in sizes],
        executor=executor,
        seed=root,
        workers=workers,
        done=done,
        on_result=store.save,
    )
    chunks = camp.results
    data: dict = {}
    for k in chunks[0]:
        if k.startswith("param/"):
            data[k] = np.concatenate([c[k] for c in chunks])
    summaries, checks = [], []
    for vname in names:
        for fid in spec.fidelity:
            reqs = _requirements(design, vname, sname, fid)
            pre = f"{vname}/{fid}"
            outcome = np.concatenate([c[f"outcome/{pre}"] for c in chunks])
            data[f"{pre}/outcome"] = outcome
            any_failed = np.zeros(outcome.size, bool)
            rows = []
            for i, r in enumerate(reqs):
                vals = np.concatenate([c[f"metric/{pre}/{i}"] for c in chunks])
                data[f"{pre}/metric/{i}"] = vals
                bad = ~(vals <= r.max)  # NaN and inf fail
                any_failed |= bad
                score = np.where(np.isfinite(vals), vals, np.inf)
                w = int(np.argmax(score))
                same = bool(np.all(score == score[0]))  # no worst flight to show
                rows.append(
                    {
                        "metric": r.metric,
                        "after": float(r.after),
                        "max": float(r.max),
                        "unit": METRICS[r.metric][0],
                        **failure_interval(int(bad.sum()), int(vals.size)),
                        "worst": {
                            "value": float(vals[w]),
                            "flight": None if same else w,
                            "same_in_every_flight": same,
                            "parameters": {}
                            if same
                            else {
                                k[6:]: float(v[w])
                                for k, v in data.items()
                                if k.startswith("param/")
                            },
                        },
                    }
                )
            overall = failure_interval(int(any_failed.sum()), int(outcome.size))
            summaries.append(
                {"variant": vname, "fidelity": fid, "requirements": rows, "overall": overall}
            )
            if spec.failure_probability_max is not None:
                hi = overall["clopper_pearson"][1]
                checks.append(
                    Check(
                        "campaign failure probability (95 % upper bound)",
                        "requirement",
                        bool(hi <= spec.failure_probability_max),
                        hi,
                        float(spec.failure_probability_max),
                        "-",
                        "<=",
                        fid,
                        vname,
                        sname,
                        f"{overall['failed']} of {overall['n']} flights failed a requirement: "
                        f"{overall['fraction']:.4g}, Clopper–Pearson 95 % [{overall['clopper_pearson'][0]:.4g}, "
                        f"{hi:.4g}]",
                    )
                )
    _refly_worst(design, vehicle, model, variants, sname, scen, sizes, root, summaries, data)
    params = {
        k: {"unit": PARAMETERS[k][0], "meaning": PARAMETERS[k][1], **d.to_plain()}
        for k, d in spec.parameters.drawn().items()
    }
    return CampaignResult(
        scenario=sname,
        flights=spec.flights,
        chunk=spec.chunk,
        chunks=len(sizes),
        executor=camp.executor,
        resumed=int(camp.info.get("resumed", 0)),
        resubmitted=int(camp.info.get("resubmitted", 0)),
        seconds=round(time.perf_counter() - t0, 3),
        parameters=params,
        summaries=tuple(summaries),
        data=data,
        check_list=tuple(checks),
    )


def refly(design, vehicle, model, controller, vname, fid, flight: int, sizes, root):
    """Fly flight ``flight`` of the campaign again, alone: (SimResult, reference log, metrics).

    Its chunk's draws and initial state, its own seed: the same flight as in the chunk.
    """
    from ..sim import child_seed

    sname, scen = _scenario(design)
    k, j = divmod(flight, design.campaign.chunk)
    seed = child_seed(root, k)
    p, x0, sim_seed = _chunk_inputs(design, model, scen, sizes[k], seed)
    idx = np.array([j])
    vals, _, (res, r_log) = _fly_group(
        design, vehicle, model, controller, vname, sname, scen, fid, idx, p, x0, sim_seed, keep=True
    )
    return res, r_log, [float(v[0]) for v in vals]


def _refly_worst(design, vehicle, model, variants, sname, scen, sizes, root, summaries, data):
    """The worst flight of each requirement, flown again alone for the report's plots."""
    from ..dynamics import quat_to_euler
    from ._stages import map_flights

    cache = _SETUP[json.dumps(design.to_dict(), sort_keys=True, default=str)][3]
    # the distinct worst flights, flown at once in threads (each on its own copy of the
    # controller: a controller keeps the state of the flight it flies)
    todo = sorted(
        {
            (s["variant"], s["fidelity"], row["worst"]["flight"])
            for s in summaries
            for row in s["requirements"]
            if row["worst"]["flight"] is not None  # None: every flight gave the same value
        },
        key=str,
    )

    def fly(job, own_copy):
        vname, fid, w = job
        controller = cache[vname][2]
        if own_copy:
            controller = copy.deepcopy(controller)
        return refly(design, vehicle, model, controller, vname, fid, w, sizes, root)

    flown = dict(zip(todo, map_flights(fly, todo)))
    for s in summaries:
        vname, fid = s["variant"], s["fidelity"]
        for i, row in enumerate(s["requirements"]):
            w = row["worst"]["flight"]
            if w is None:
                continue
            res, r_log, vals = flown[(vname, fid, w)]
            row["worst"]["reflown_value"] = vals[i]
            pre = f"{vname}/{fid}/worst/{i}"
            data[f"{pre}/t"] = res.t
            data[f"{pre}/euler"] = quat_to_euler(res.x[0, :, 6:10])
            data[f"{pre}/position"] = res.x[0, :, 0:3]
            data[f"{pre}/ref_position"] = r_log[:, :3]
