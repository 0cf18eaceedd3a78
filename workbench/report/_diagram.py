"""Block diagram of what runs in the simulator for one controller variant, as SVG.

The blocks come from the saved run alone: the resolved design (the variant's table, the
scenarios' wind, disturbances and faults, the simulation settings), the model stage
(actuator model) and the verification stage's fidelity switches (motor lag, saturation,
controller rates and delay, sensor noise).  A block that runs at some fidelities only
(e.g. the motor lag, realistic only) is drawn dashed and says where it runs.

:func:`diagram_blocks` lists the blocks (the structure); :func:`diagram_svg` lays them
out: the forward path top to bottom (reference, prefilter, controller and its inner
loops, allocation, clipping and rate limits, sampling and delay, actuator, plant), the
measurement path back up on the left (sensors, noise), what acts on the vehicle on the
right (wind, disturbances, faults).  No layout engine: a column of fixed-size boxes.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass

from markupsafe import escape

from ..runs import SavedRun
from ._blocks import Figure, Heading, slug, variant_info

__all__ = ["Block", "diagram_blocks", "diagram_svg", "diagram_figure"]

#: the forward path's blocks, in signal order (ids); the others are placed beside it
FORWARD = (
    "reference",
    "prefilter",
    "controller",
    "inner_law",
    "altitude_loop",
    "allocation",
    "clipping",
    "rate_limit",
    "sampling",
    "delay",
    "saturation",
    "actuator",
    "plant",
)
FEEDBACK = ("sensors", "noise")
EXTERNAL = ("wind", "disturbances", "faults")


@dataclass(frozen=True)
class Block:
    """One block of the diagram.

    Attributes
    ----------
    id : str
        What it is: one of :data:`FORWARD`, :data:`FEEDBACK` or :data:`EXTERNAL`.
    label : str
        Its name in the diagram.
    detail : str
        One line on its settings (wrapped in the box).
    where : tuple of str
        The fidelities it runs at (empty: every one).
    """

    id: str
    label: str
    detail: str = ""
    where: tuple = ()


def _g(d: dict | None, *keys, default=None):
    for k in keys:
        if not isinstance(d, dict):
            return default
        d = d.get(k)
    return default if d is None else d


def _find(table, key):
    """Values of ``key`` anywhere in a nested design table."""
    out = []
    if isinstance(table, dict):
        for k, v in table.items():
            if k == key:
                out.append(v)
            out += _find(v, key)
    elif isinstance(table, list):
        for v in table:
            out += _find(v, key)
    return out


def _settings(run: SavedRun) -> dict:
    """fidelity -> its switches, from the verification stage or, failing that, the design."""
    ver = run.stage("verification") or {}
    got = ver.get("fidelity_settings") or {}
    if got:
        return got
    sim = _g(run.results, "design", "simulation", default={})
    fids = sim.get("fidelity") or ["ideal", "realistic"]
    out = {}
    for f in fids:
        real = f == "realistic"
        out[f] = {
            "motor_lag": real,
            "saturation": real,
            "controller_rates": real,
            "controller_delay": real and bool(sim.get("delay", True)),
            "sensor_noise": real,
        }
    return out


def _where(settings: dict, switch: str) -> tuple | None:
    """The fidelities where ``switch`` is on: () for all, None for none."""
    on = tuple(f for f, s in settings.items() if s.get(switch))
    if not on:
        return None
    return () if len(on) == len(settings) else on


def _fmt(x) -> str:
    return f"{float(x):g}"


def diagram_blocks(run: SavedRun, variant: str) -> list[Block]:
    """The blocks of ``variant``'s loop as the simulator flies it, in layout order.

    Parameters
    ----------
    run : SavedRun
        The run folder (the resolved design and whatever stages ran).
    variant : str
        The controller variant's name.

    Returns
    -------
    list of Block
        Every block the design enables (and only those).

    Examples
    --------
    A hover PD at ideal fidelity only: no motor lag, no sampling, perfect sensors.

    >>> from workbench.runs import SavedRun
    >>> design = {"controllers": {"pd": {"kind": "cascaded_pd", "label": "PD", "rate_hz": 500}},
    ...           "simulation": {"fidelity": ["ideal"], "physics_hz": 1000},
    ...           "scenarios": {"hold": {}}, "vehicle": {"preset": "crazyflie21"},
    ...           "model": {"kind": "hover"}}
    >>> run = SavedRun(path=None, results={"design": design}, arrays={}, design_toml="")
    >>> [b.id for b in diagram_blocks(run, "pd")]
    ['reference', 'controller', 'allocation', 'plant', 'sensors']
    """
    design = run.results.get("design", {}) or {}
    table = _g(design, "controllers", variant, default={}) or {}
    model = design.get("model") or {}
    sim = design.get("simulation") or {}
    scenarios = design.get("scenarios") or {}
    settings = _settings(run)
    ver_info = _g(run.stage("verification"), "variants", variant, default={}) or {}
    kind = table.get("kind", ver_info.get("kind", "?"))
    label = table.get("label") or ver_info.get("label") or variant
    rate = table.get("rate_hz", ver_info.get("rate_hz"))
    out: list[Block] = []

    refs = sorted({str(_g(sc, "reference", "kind", default="hold")) for sc in scenarios.values()})
    out.append(Block("reference", "reference r(t)", ", ".join(refs)))
    filters = [f for f in _find(table, "ref_filter") if f]
    if filters:
        poles = ", ".join(_fmt(w) for w in filters[0])
        out.append(Block("prefilter", "reference prefilter", f"Π ω/(s + ω), ω = {poles} rad/s"))
    at = f" at {_fmt(rate)} Hz" if rate else ""
    out.append(Block("controller", f"controller: {label}", f"kind {kind}{at}"))
    if kind == "hinf_loopsyn" and model.get("kind") == "rotor_failure":
        law = _g(table, "inner_loop", "law", default="rates")
        out.append(Block("inner_law", "feedback-linearising law", f"u = α(x) + β(x) v ('{law}')"))
        il = table.get("inner_loop") or {}
        gains = ", ".join(f"{k} {_fmt(il.get(f'altitude_{k}', 0.0))}" for k in ("kp", "kd", "ki"))
        out.append(Block("altitude_loop", "altitude loop (PID)", gains))
    n = _g(run.stage("vehicle"), "n_rotors")
    lost = model.get("failed_rotor") if model.get("kind") == "rotor_failure" else None
    alloc = f"to {n} rotors" if n else "to the rotors"
    if lost:
        alloc += f", rotor {lost} lost (its command is 0)"
    out.append(Block("allocation", "allocation (mixer)", alloc))
    clips = [c for c in _find(table, "clipping") if c and c != "none"]
    if clips:
        clip = clips[0]
        if kind == "hinf_loopsyn" and model.get("kind") != "rotor_failure" and clip == "priority":
            clip = "naive"  # the hover loop clips each rotor alone
        out.append(Block("clipping", "force clipping", f"'{clip}' to [0, F_max]"))
    rates = [r for r in _find(table, "force_rate_max") if r]
    if rates:
        out.append(Block("rate_limit", "force-rate limit", f"{_fmt(rates[0])} N/s per rotor"))
    w = _where(settings, "controller_rates")
    if w is not None:
        hz = f"{_fmt(rate)} Hz" if rate else "the controller rate"
        out.append(Block("sampling", "sample and hold", f"controller at {hz}, zero-order hold", w))
    w = _where(settings, "controller_delay")
    if w is not None:
        period = f" ({_fmt(1e3 / float(rate))} ms)" if rate else ""
        out.append(Block("delay", "computation delay", f"one controller sample{period}", w))
    w = _where(settings, "saturation")
    if w is not None:
        out.append(Block("saturation", "rotor-speed saturation", "[Ω_min, Ω_max] per rotor", w))
    w = _where(settings, "motor_lag")
    if w is not None:
        tau = _g(run.stage("model"), "actuator", "tau_m")
        detail = f"1/(τ_m s + 1), τ_m = {_fmt(tau)} s" if tau else "first-order lag per rotor"
        out.append(Block("actuator", "motor dynamics", detail, w))
    vname = _g(run.stage("vehicle"), "name") or _g(design, "vehicle", "preset", default="vehicle")
    phys = sim.get("physics_hz")
    out.append(
        Block(
            "plant",
            f"vehicle: {vname}",
            "nonlinear rigid body" + (f", RK4 at {_fmt(phys)} Hz" if phys else ""),
        )
    )
    out.append(Block("sensors", "measurement", "full state"))
    noise = sim.get("noise") or {}
    units = {"attitude": "rad", "rates": "rad/s", "position": "m", "velocity": "m/s"}
    sig = [
        f"{k} {_fmt(v)} {units.get(k, '')}".strip()
        for k, v in noise.items()
        if isinstance(v, (int, float)) and v > 0
    ]
    w = _where(settings, "sensor_noise")
    if w is not None and sig:
        out.append(Block("noise", "sensor noise", "σ: " + ", ".join(sig), w))
    winds = [
        s
        for s, sc in scenarios.items()
        if any(
            (isinstance(x, (int, float)) and x != 0)
            or (isinstance(x, list) and any(v != 0 for v in x))
            for x in (_g(sc, "wind", default={}) or {}).values()
        )
    ]
    if winds:
        parts = []
        for s in winds:
            wd = scenarios[s].get("wind") or {}
            mean = math.hypot(*[float(x) for x in (wd.get("mean") or [0.0])])
            bits = [f"{_fmt(mean)} m/s mean" if mean else "", ""]
            if wd.get("turbulence"):
                bits[1] = f"σ {_fmt(wd['turbulence'])} m/s"
            if any(wd.get("force") or []):
                bits.append("a force")
            parts.append(", ".join(b for b in bits if b) + f" ({s})")
        out.append(Block("wind", "wind", "; ".join(parts)))
    dist = [s for s, sc in scenarios.items() if sc.get("disturbances")]
    if dist:
        kinds = sorted(
            {str(d.get("kind", "?")) for s in dist for d in scenarios[s]["disturbances"]}
        )
        out.append(
            Block("disturbances", "disturbances", ", ".join(kinds) + " in " + ", ".join(dist))
        )
    faults = [s for s, sc in scenarios.items() if sc.get("faults")]
    if faults:
        kinds = sorted({str(f.get("kind", "?")) for s in faults for f in scenarios[s]["faults"]})
        out.append(Block("faults", "faults", ", ".join(kinds) + " in " + ", ".join(faults)))
    return out


# ------------------------------------------------------------------ layout

_W, _H, _GAP = 250, 54, 14  # box width, height, vertical gap (px)
_X = 200  # left edge of the forward column
_SIDE = 150  # width of the side columns' boxes


def _box(b: Block, x: float, y: float, w: float, uid: str) -> str:
    dashed = ' stroke-dasharray="5 3"' if b.where else ""
    detail = b.detail + (f" ({', '.join(b.where)} only)" if b.where else "")
    lines = textwrap.wrap(detail, max(int(w / 5.4), 10))[:3]
    text = [
        f'<text x="{x + w / 2:.1f}" y="{y + 14:.1f}" font-family="sans-serif" font-size="11" font-weight="bold" text-anchor="middle" fill="#123">{escape(b.label)}</text>',
        *(
            f'<text x="{x + w / 2:.1f}" y="{y + 27 + 10.5 * i:.1f}" font-family="sans-serif" font-size="9.5" text-anchor="middle" fill="#345">{escape(t)}</text>'
            for i, t in enumerate(lines)
        ),
    ]
    return (
        f'<g class="block" id="{uid}-{b.id}" data-block="{b.id}">'
        f'<rect x="{x:.1f}" y="{y:.1f}" width="{w:.1f}" height="{_H}" rx="4" '
        f'fill="#f6f8fb" stroke="#345"{dashed}/>' + "".join(text) + "</g>"
    )


def _arrow(points, uid: str, cls: str = "sig") -> str:
    pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in points)
    return (
        f'<polyline points="{pts}" class="{cls}" fill="none" stroke="#345" '
        f'stroke-width="1.2" marker-end="url(#{uid}-arrow)"/>'
    )


def diagram_svg(blocks: list[Block], *, title: str = "", uid: str = "diagram") -> str:
    """The SVG text of a block diagram (forward path down, measurement back up).

    Parameters
    ----------
    blocks : list of Block
        From :func:`diagram_blocks`.
    title : str, optional
        Accessible title of the figure.
    uid : str, optional
        Prefix of the element ids, unique within the page (one diagram per variant).

    Returns
    -------
    str
        An ``<svg>`` element (no XML header) that scales to its container's width;
        each block is a ``<g class="block" data-block="<id>">``.

    Examples
    --------
    >>> import xml.etree.ElementTree as ET
    >>> svg = diagram_svg([Block("reference", "r"), Block("plant", "vehicle")])
    >>> root = ET.fromstring(svg)
    >>> [g.get("data-block") for g in root.iter("{http://www.w3.org/2000/svg}g")]
    ['reference', 'plant']
    """
    fwd = [b for b in blocks if b.id in FORWARD]
    fb = [b for b in blocks if b.id in FEEDBACK]
    ext = [b for b in blocks if b.id in EXTERNAL]
    parts: list[str] = []
    pos: dict[str, tuple[float, float]] = {}
    y = 20.0
    for b in fwd:
        pos[b.id] = (_X, y)
        parts.append(_box(b, _X, y, _W, uid))
        y += _H + _GAP
    bottom = y
    cx = _X + _W / 2
    for a, b in zip(fwd, fwd[1:]):  # the forward path
        parts.append(_arrow([(cx, pos[a.id][1] + _H), (cx, pos[b.id][1] - 1)], uid))
    plant_y = pos["plant"][1] if "plant" in pos else bottom - _H - _GAP
    ctrl_y = pos["controller"][1] if "controller" in pos else 20.0
    # measurement: the plant's output to the left, then up the left column (sensors, then
    # their noise) and back into the controller
    xl, wl = 10.0, _X - 40.0
    mid = xl + wl / 2
    for i, b in enumerate(fb):
        by = plant_y - i * (_H + _GAP)
        pos[b.id] = (xl, by)
        parts.append(_box(b, xl, by, wl, uid))
    if fb:
        parts.append(_arrow([(_X, plant_y + _H / 2), (xl + wl + 1, plant_y + _H / 2)], uid))
        for a, b in zip(fb, fb[1:]):
            parts.append(_arrow([(mid, pos[a.id][1]), (mid, pos[b.id][1] + _H + 1)], uid))
        top = pos[fb[-1].id][1]
        parts.append(
            _arrow(
                [(mid, top), (mid, ctrl_y + _H / 2), (_X - 1, ctrl_y + _H / 2)],
                uid,
                cls="fb",
            )
        )
    # what acts on the vehicle: a column on the right, arrows into the plant
    xr = _X + _W + 40
    n = len(ext)
    for i, b in enumerate(ext):
        by = plant_y - (n - 1 - i) * (_H + _GAP)
        pos[b.id] = (xr, by)
        parts.append(_box(b, xr, by, _SIDE, uid))
        parts.append(
            _arrow(
                [
                    (xr, by + _H / 2),
                    (_X + _W + 20, by + _H / 2),
                    (_X + _W + 20, plant_y + _H / 2),
                    (_X + _W + 1, plant_y + _H / 2),
                ],
                uid,
            )
        )
    width = xr + (_SIDE + 10 if ext else 0)
    height = math.ceil(bottom + 4)
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:.0f} {height}" '
        f'width="{width:.0f}" height="{height}" class="block-diagram" role="img" '
        f'style="max-width: 100%; height: auto">'
        + (f"<title>{escape(title)}</title>" if title else "")
        + f'<defs><marker id="{uid}-arrow" viewBox="0 0 10 10" refX="9" refY="5" '
        'markerWidth="7" markerHeight="7" orient="auto-start-reverse">'
        '<path d="M 0 0 L 10 5 L 0 10 z" fill="#345"/></marker>'
        "</defs>"
    )
    return head + "".join(parts) + "</svg>"


def diagram_figure(run: SavedRun, variant: str) -> list:
    """A heading and the block-diagram figure of ``variant`` (blocks for its section).

    Parameters
    ----------
    run : SavedRun
        The run folder.
    variant : str
        The controller variant's name.

    Returns
    -------
    list
        ``[Heading, Figure]``; the figure draws :func:`diagram_svg` of
        :func:`diagram_blocks`, its caption lists where the blocks come from.

    Examples
    --------
    >>> from workbench.runs import SavedRun
    >>> design = {"controllers": {"pd": {"kind": "cascaded_pd", "rate_hz": 500}},
    ...           "simulation": {"fidelity": ["ideal"]}, "scenarios": {"hold": {}}}
    >>> run = SavedRun(path=None, results={"design": design}, arrays={}, design_toml="")
    >>> heading, fig = diagram_figure(run, "pd")
    >>> fig.id, fig.draw().startswith("<svg")
    ('pd-diagram', True)
    """
    blocks = diagram_blocks(run, variant)
    info = variant_info(run, variant)
    partial = sorted({f for b in blocks for f in b.where})
    caption = (
        "What the simulator flies for this variant, from the design and the run: the forward "
        "path top to bottom, the measurement back to the controller on the left, what acts "
        "on the vehicle on the right."
        + (f" Dashed blocks run at the {', '.join(partial)} fidelity only." if partial else "")
        + (f" The controller: {info['description']}." if info.get("description") else "")
    )

    def draw():
        return diagram_svg(blocks, title=f"block diagram of {variant}", uid=f"{slug(variant)}-bd")

    return [Heading("Block diagram"), Figure(f"{slug(variant)}-diagram", caption, draw)]
