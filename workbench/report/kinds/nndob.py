"""Report section of the spherical-UAV attitude variants (kinds ``nndob`` and ``pi``).

Stages ``<V>/gains`` (both) and ``<V>/observer`` (``nndob``).  Each variant gets its gains,
the linear predictions of its channels and, for ``nndob``, the V₂ check and the Fig. 4
sweep as small multiples.  The first variant of these kinds in the run also gets the
side-by-side comparison of every ``nndob``/``pi`` variant in every scenario: the peak
attitude errors (after the first second and after the transients), the commanded flap
deflections against their limits, the fraction of samples with an allocation limit active,
and the disturbance estimate against the applied torque.  These read the flights' arrays,
including the controller's recorded state (``…/first/log/<name>``).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _figures as F
from .._blocks import (
    Cell,
    Figure,
    Heading,
    Note,
    Para,
    StageState,
    Table,
    fidelities,
    flight_key,
    fmt,
    scenarios,
    slug,
    variant_info,
    variants,
)
from . import register

KINDS = ("nndob", "pi")
SETTLE = 2.5  # s left out after each command step (5 outer-loop time constants at k = 2)
PAPER = {"nndob": 0.4, "pi": 2.0}  # deg, the paper's scenario-2 attitude errors


def _design(run) -> dict:
    import tomllib

    try:
        return tomllib.loads(run.design_toml)
    except Exception:  # noqa: BLE001 - a report shows what it can
        return {}


def _steps(run, scenario) -> list:
    ref = (_design(run).get("scenarios", {}).get(scenario) or {}).get("reference") or {}
    return [float(t) for t in (ref.get("times") or [])[1:]]


def _torque(run, scenario, t):
    sc = _design(run).get("scenarios", {}).get(scenario) or {}
    out = np.zeros((np.size(t), 3))
    for d in sc.get("disturbances", []):
        if d.get("kind") != "torque":
            continue
        start = float(d.get("start", 0.0))
        s = np.sin(2 * np.pi * float(d.get("frequency", 0.0)) * (t - start))[:, None]
        on = (t >= start)[:, None]
        off = np.asarray(d.get("offset", [0, 0, 0]), float)
        amp = np.asarray(d.get("amplitude", [0, 0, 0]), float)
        out += on * (off + amp * s)
    return out


def _errors(run, v, s, f):
    """(t, |η − η_C| (T, 3) deg, peak after 1 s, peak after the transients) or None."""
    keys = [flight_key(v, s, f, k) for k in ("t", "first/euler", "first/log/command")]
    if not all(k in run.arrays for k in keys):
        return None
    t, eul, cmd = (run.array(k) for k in keys)
    err = np.degrees(np.abs(np.angle(np.exp(1j * (eul - cmd[:, :3])))))
    m1 = t >= 1.0
    m2 = m1 & (t >= SETTLE)
    for ts in _steps(run, s):
        m2 &= ~((t >= ts) & (t < ts + SETTLE))
    return t, err, err[m1].max(axis=0), err[m2].max(axis=0)


def _attitude_variants(run) -> list:
    return [v for v in variants(run) if variant_info(run, v).get("kind") in KINDS]


def _limits(run, vs) -> list:
    """What the actuators and the linear loops allow, against what the scenarios ask."""
    out = []
    g = next((run.stage(f"{v}/gains") for v in vs if run.stage(f"{v}/gains")), None)
    auth = (g or {}).get("authority") or {}
    if auth:
        out.append(
            Para(
                f"At hover thrust ({fmt(auth.get('thrust'))} N) the flaps give at most "
                f"{1e3 * float(auth['roll_pitch']):.1f} mN m of roll or pitch torque and the "
                f"rotors {1e3 * float(auth['yaw']):.1f} mN m of yaw torque (one rotor at its top "
                f"speed)."
            )
        )
        for s in scenarios(run):
            dur = float((_design(run).get("scenarios", {}).get(s) or {}).get("duration", 0.0))
            t = np.linspace(0.0, dur, max(2, int(dur * 200) + 1))
            Td = np.abs(_torque(run, s, t)).max(axis=0)
            over = [
                (name, 1e3 * float(Td[i]), 1e3 * float(lim))
                for i, (name, lim) in enumerate(
                    (
                        ("roll", auth["roll_pitch"]),
                        ("pitch", auth["roll_pitch"]),
                        ("yaw", auth["yaw"]),
                    )
                )
                if Td[i] > lim
            ]
            for name, x, lim in over:
                out.append(
                    Note(
                        f"Scenario {s}: the applied {name} torque reaches {x:.1f} mN m, more "
                        f"than the {lim:.1f} mN m the actuators give at hover: no controller and "
                        f"no allocation can hold {name} there; the allocation clips and the "
                        f"attitude is lost."
                    )
                )
    for v in vs:
        res = run.stage(f"{v}/gains") or {}
        bad = [c["channel"] for c in res.get("channels") or [] if not c.get("stable_lag", True)]
        if bad:
            out.append(
                Note(
                    f"{variant_info(run, v).get('label') or v}: the linearised "
                    f"{', '.join(bad)} loop is unstable with the actuator lag (it is stable "
                    f"without): its realistic-fidelity flights cannot hold attitude."
                )
            )
    return out


def _comparison(run) -> list:
    vs = _attitude_variants(run)
    out = [
        Heading("Side by side: every attitude variant in every scenario"),
        Para(
            f"Peak |η − η_C| of the first run, per axis in degrees: after the first second, "
            f"and after the transients (the first {SETTLE:g} s and {SETTLE:g} s after each "
            f"command step left out: the outer P loop's first-order response to a step is "
            f"then within 0.7 %). The paper's scenario-2 values: NN-DOB ±{PAPER['nndob']:g}°, "
            f"PI ±{PAPER['pi']:g}°. Flaps: the largest commanded |α| against the ±45° limit; "
            f"clipped: the fraction of samples with a rotor-speed or flap limit active."
        ),
    ]
    out += _limits(run, vs)
    rows = []
    for s in scenarios(run):
        for f in fidelities(run):
            for v in vs:
                e = _errors(run, v, s, f)
                fl = run.arrays.get(flight_key(v, s, f, "first/log/flaps"))
                cf = run.arrays.get(flight_key(v, s, f, "first/log/clipped_fraction"))
                outc = run.arrays.get(flight_key(v, s, f, "outcome"))
                ok = outc is not None and int(np.max(outc)) == 0
                rows.append(
                    (
                        s,
                        f,
                        variant_info(run, v).get("label") or v,
                        Cell("yes" if ok else "NO", "pass" if ok else "fail"),
                        "—" if e is None else ", ".join(f"{x:.2f}" for x in e[2]),
                        "—" if e is None else ", ".join(f"{x:.2f}" for x in e[3]),
                        "—" if fl is None else f"{math.degrees(float(np.abs(fl).max())):.1f}",
                        "—" if cf is None else f"{100 * float(cf[-1, 0]):.1f} %",
                    )
                )
    out.append(
        Table(
            (
                "scenario",
                "fidelity",
                "variant",
                "flew to the end",
                "peak after 1 s (φ, θ, ψ) °",
                "after the transients °",
                "max |α| °",
                "clipped",
            ),
            tuple(rows),
            cls="attitude-comparison",
        )
    )
    for s in scenarios(run):
        needs = tuple(
            flight_key(v, s, f, k)
            for v in vs
            for f in fidelities(run)
            for k in ("t", "first/euler", "first/log/command")
        )

        def draw(s=s):
            fids = fidelities(run)
            fig, axes = F.new_axes(len(fids), nrows=3, width=3.4 * len(fids), height=6.0)
            for j, f in enumerate(fids):
                for v in vs:
                    e = _errors(run, v, s, f)
                    if e is None:
                        continue
                    for i in range(3):
                        axes[i * len(fids) + j].plot(
                            e[0], e[1][:, i], lw=0.9, label=variant_info(run, v).get("label") or v
                        )
                for i, name in enumerate(("φ", "θ", "ψ")):
                    ax = axes[i * len(fids) + j]
                    ax.set_ylabel(f"|{name} − {name}_C| [°]", fontsize=7)
                    ax.set_yscale("symlog", linthresh=0.1)
                    ax.axhline(PAPER["nndob"], color="k", ls=":", lw=0.7)
                    ax.axhline(PAPER["pi"], color="k", ls="--", lw=0.7)
                    if i == 0:
                        ax.set_title(f"{s}, {f}", fontsize=8)
                axes[2 * len(fids) + j].set_xlabel("t [s]")
            axes[0].legend(fontsize=6)
            return fig

        out.append(
            Figure(
                f"attitude-errors-{slug(s)}",
                f"Scenario {s}: attitude errors of each variant (first run; dotted "
                f"±{PAPER['nndob']:g}° and dashed ±{PAPER['pi']:g}°, the paper's NN-DOB and "
                f"PI values in its scenario 2).",
                draw,
                needs,
            )
        )
    # the estimate against the applied torque, where a torque is applied
    dis = [
        s
        for s in scenarios(run)
        if any(
            d.get("kind") == "torque"
            for d in (_design(run).get("scenarios", {}).get(s) or {}).get("disturbances", [])
        )
    ]
    nd = [v for v in vs if variant_info(run, v).get("kind") == "nndob"]
    for s in dis:
        needs = tuple(
            flight_key(v, s, f, k)
            for v in nd
            for f in fidelities(run)
            for k in ("t", "first/log/torque_estimate")
        )

        def draw_est(s=s):
            fids = fidelities(run)
            fig, axes = F.new_axes(len(fids), nrows=3, width=3.4 * len(fids), height=6.0)
            for j, f in enumerate(fids):
                t = run.array(flight_key(nd[0], s, f, "t"))
                Td = _torque(run, s, t)
                for i, name in enumerate("LMN"):
                    ax = axes[i * len(fids) + j]
                    ax.plot(t, 1e3 * Td[:, i], "k", lw=1.2, label="applied")
                    for v in nd:
                        est = run.array(flight_key(v, s, f, "first/log/torque_estimate"))
                        ax.plot(t, 1e3 * est[:, i], lw=0.8, label=variant_info(run, v).get("label"))
                    ax.set_ylabel(f"{name} [mN m]", fontsize=7)
                    if i == 0:
                        ax.set_title(f"{s}, {f}", fontsize=8)
                axes[2 * len(fids) + j].set_xlabel("t [s]")
            axes[0].legend(fontsize=6)
            return fig

        if nd:
            out.append(
                Figure(
                    f"disturbance-estimate-{slug(s)}",
                    f"Scenario {s}: the NN-DOB's estimate as a body torque (I₀ D̂, or "
                    f"I₀ J⁻¹ D̂ for NL-MIMO) against the applied torque. The estimate also "
                    f"holds ω × Iω, the actuator lag and the inertia error.",
                    draw_est,
                    needs,
                )
            )
    return out


def _observer(run, v) -> list:
    st = f"{v}/observer"
    res = run.stage(st)
    out = [Heading("V₂ and the Fig. 4 sweep"), StageState(st)]
    if not res:
        return out
    rows = []
    for key, label in (("constant", "constant"), ("time_varying", "time-varying")):
        r = res.get(key) or {}
        ok = bool(r.get("verdict"))
        rows.append(
            (
                label,
                r.get("disturbance", ""),
                Cell("yes" if ok else "no", "pass" if ok else "fail"),
                r.get("max_increase"),
                r.get("final_error"),
                r.get("explanation", ""),
            )
        )
    out.append(
        Para(
            "V₂ = ½e² + ‖W* − W‖²/(2η₁) + (δ − δ̂)²/(2η₂) along an accurate ODE solve of the "
            "ψ channel as a single integrator (α, η of this variant; W* = 0, δ = D(t)). "
            "Eq. (30) promises V̇₂ = −αe² for a constant D only; for a time-varying D, V₂ "
            "need not decrease, and the check says whether it does."
        )
    )
    out.append(
        Table(
            ("disturbance", "D", "V₂ non-increasing", "largest step increase", "|e| at 20 s", ""),
            tuple(rows),
            cls="v2",
        )
    )
    fig4 = res.get("fig4") or []
    if fig4:
        out.append(
            Table(
                ("α (1/s)", "η (1/s)", "∫|e| dt"),
                tuple((r["alpha"], r["eta"], r["iae"]) for r in fig4),
                cls="fig4",
                numeric=(True, True, True),
            )
        )
    needs = (f"{st}/fig4_t", f"{st}/fig4_x")

    def draw():
        t, x = run.array(f"{st}/fig4_t"), run.array(f"{st}/fig4_x")
        fig, axes = F.new_axes(3, nrows=2, width=7.2, height=4.4, sharey=True, sharex=True)
        for k, r in enumerate(fig4):
            ax = axes[k]
            ax.plot(t, x[k], lw=1.0)
            ax.axhline(1.5, color="k", ls=":", lw=0.7)
            ax.set_title(f"α = {r['alpha']:g}, η = {r['eta']:g}", fontsize=8)
            if k >= 3:
                ax.set_xlabel("t [s]")
            if k % 3 == 0:
                ax.set_ylabel("r [rad/s]")
        return fig

    out.append(
        Figure(
            f"{slug(v)}-fig4",
            "Fig. 4 of the paper as small multiples: the sampled single-integrator law "
            "(1 kHz) stepping x_C = 1.5 rad/s against a constant disturbance, for α ∈ {6, 15} "
            "(rows) × η ∈ {0.2, 2, 6} (columns).",
            draw,
            needs,
            st,
        )
    )
    return out


@register(*KINDS)
def section(run, variant: str) -> list:
    """Gains, linear predictions, the observer checks and (first variant) the comparison."""
    st = f"{variant}/gains"
    res = run.stage(st)
    out = [Heading("Gains and linear predictions"), StageState(st)]
    if res:
        out.append(Para(res.get("description", "")))
        out.append(
            Table(
                ("gain", "value", "unit"),
                tuple(
                    (g.get("name"), fmt(g.get("value")), g.get("unit", "")) for g in res["gains"]
                ),
                cls="gains",
            )
        )
        rows = []
        for c in res.get("channels") or []:
            gi, gl = c.get("gain_ideal") or {}, c.get("gain_lag") or {}
            rows.append(
                (
                    c["channel"],
                    c["max_real_pole_ideal"],
                    Cell(
                        "yes" if c["stable_ideal"] else "NO",
                        "pass" if c["stable_ideal"] else "fail",
                    ),
                    c["max_real_pole_lag"],
                    Cell("yes" if c["stable_lag"] else "NO", "pass" if c["stable_lag"] else "fail"),
                    ", ".join(f"{k} Hz: {fmt(x)}" for k, x in gi.items()) or "—",
                    ", ".join(f"{k} Hz: {fmt(x)}" for k, x in gl.items()) or "—",
                )
            )
        out.append(
            Para(
                "Each channel linearised (outer P loop, inner law; the NN-DOB about e = 0 with "
                "the integral gain η_eff = η(1 + ‖Φ(0)‖²) and the feed-forward), without and "
                "with the actuator lag τ_m: the largest real part of the closed-loop poles, and "
                "|e/D|, the angle (rad) per rad/s² of disturbance at the torque frequencies."
            )
        )
        out.append(
            Table(
                (
                    "channel",
                    "max Re p, no lag",
                    "stable",
                    "max Re p, with lag",
                    "stable",
                    "|e/D|, no lag",
                    "|e/D|, with lag",
                ),
                tuple(rows),
                cls="channels",
            )
        )
    if variant_info(run, variant).get("kind") == "nndob":
        out += _observer(run, variant)
    vs = _attitude_variants(run)
    if vs and vs[0] == variant:
        out += _comparison(run)
    elif vs:
        out.append(Note(f"The side-by-side comparison is in the section of {vs[0]}."))
    return out
