"""Report sections of the octorotor study's attitude kinds, ``attitude_pid`` and ``it2fnn``.

Stage ``<V>/gains``; for ``it2fnn`` also the recorded controller state of every flight
(``verification/<V>/<S>/<F>/first/log/w_<channel>``, ``…/ebar``, ``…/e``): the weight
norms ‖w_i(t)‖ against M_i, V(t) of (28) for run 0, and the projection and Lyapunov checks
with their explanations.
"""

from __future__ import annotations

import numpy as np

from .. import _figures as F
from .._blocks import (
    Figure,
    Heading,
    Markup,
    Para,
    StageState,
    Table,
    flight_key,
    flights,
    fmt,
    slug,
    verdict_cell,
)
from . import register

CHANNELS = ("phi", "theta", "psi")
SYMBOL = {"phi": "φ", "theta": "θ", "psi": "ψ"}


def _gains(run, variant):
    st = f"{variant}/gains"
    res = run.stage(st)
    out = [Heading("Gains"), StageState(st)]
    if not res:
        return out, None
    out.append(
        Para(
            Markup("Kind <code>{}</code> at {} Hz: {}.").format(
                res.get("kind", ""), fmt(res.get("rate_hz")), res.get("description", "")
            )
        )
    )
    rows = tuple((g.get("name"), g.get("value"), g.get("unit", "")) for g in res.get("gains", []))
    if rows:
        out.append(
            Table(("gain", "value", "unit"), rows, cls="gains", numeric=(False, True, False))
        )
    return out, res


@register("attitude_pid")
def pid_section(run, variant: str) -> list:
    """Gains of an attitude PID variant."""
    return _gains(run, variant)[0]


def lyapunov_v(e, ebar, W, inertia, k) -> np.ndarray:
    """V(t) of (28) for one run, with w* = w(T).

    Parameters
    ----------
    e, ebar : (T, 3) arrays
        Attitude error (rad; η = −e for η_d = 0) and ē = ė + Λe (rad/s).
    W : (T, 3, 6) array
        Weights per channel, N m.
    inertia : (3,) array, kg m²
    k : float
        Adaptation gain.

    Returns
    -------
    (T,) array
    """
    phi, th = -e[:, 0], -e[:, 1]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(th), np.cos(th)
    Wm = np.zeros((e.shape[0], 3, 3))
    Wm[:, 0, 0], Wm[:, 0, 2] = 1.0, -st
    Wm[:, 1, 1], Wm[:, 1, 2] = cp, sp * ct
    Wm[:, 2, 1], Wm[:, 2, 2] = -sp, cp * ct
    M2 = np.einsum("tji,j,tjl->til", Wm, np.asarray(inertia, float), Wm)
    kin = 0.5 * np.einsum("ti,tij,tj->t", ebar, M2, ebar)
    return kin + np.sum((W[-1:] - W) ** 2, axis=(1, 2)) / (2.0 * k)


def _weights(run, k, which="first"):
    return np.stack(
        [np.asarray(run.array(k(f"{which}/log/w_{c}")), float) for c in CHANNELS], axis=1
    )


def _flight_figures(run, variant, res, s, f):
    k = lambda name: flight_key(variant, s, f, name)  # noqa: E731
    needs = (k("t"), k("first/log/e"), k("first/log/ebar")) + tuple(
        k(f"first/log/w_{c}") for c in CHANNELS
    )
    M = np.asarray(res.get("bound") or [np.nan] * 3, float)

    def draw():
        t = np.asarray(run.array(k("t")), float)
        W = _weights(run, k)
        fig, (a1, a2) = F.new_axes(2, width=7.2, height=2.9)
        for i, c in enumerate(CHANNELS):
            a1.plot(t, np.linalg.norm(W[:, i], axis=1) / M[i], label=f"‖w_{SYMBOL[c]}‖/M")
        a1.axhline(1.0, color="k", ls=":", lw=0.8)
        a1.set_xlabel("t (s)")
        a1.set_ylabel("‖w_i(t)‖ / M_i")
        a1.set_title(f"{s} at {f}: weight norms", fontsize=8)
        a1.legend(fontsize=7)
        V = lyapunov_v(
            np.asarray(run.array(k("first/log/e")), float),
            np.asarray(run.array(k("first/log/ebar")), float),
            W,
            res.get("inertia"),
            float(res.get("k")),
        )
        a2.semilogy(t, np.maximum(V, 1e-12))
        a2.set_xlabel("t (s)")
        a2.set_ylabel("V(t) of (28)")
        a2.set_title("Lyapunov function, run 0", fontsize=8)
        return fig

    return Figure(
        f"{slug(variant)}-{slug(s)}-{slug(f)}-weights",
        f"Run 0 of scenario {s} at {f} fidelity: the weight norms ‖w_i(t)‖ over their "
        f"projection radii M_i (dotted: 1) and V(t) of (28) with w* = w(T).",
        draw,
        needs,
        "verification",
    )


@register("it2fnn")
def it2fnn_section(run, variant: str) -> list:
    """Gains, weight norms against M, V(t) of (28) and the two checks of an IT2-FNN variant."""
    out, res = _gains(run, variant)
    if not res:
        return out
    M = res.get("bound") or []
    out.append(
        Para(
            "Projection radii M = "
            + ", ".join(f"{SYMBOL[c]}: {fmt(m)}" for c, m in zip(CHANNELS, M))
            + " N m (‖w_i(0)‖ = "
            + ", ".join(fmt(x) for x in res.get("w0_norm") or [])
            + " N m); radial clamp "
            + (
                "on."
                if res.get("clamp", True)
                else "OFF: the projection check is expected to fail."
            )
        )
    )
    rows = []
    for c in run.results.get("checks", []):
        if c.get("variant") != variant or c.get("kind") != "certificate":
            continue
        rows.append(
            (
                c.get("scenario", ""),
                c.get("fidelity", ""),
                c.get("name", ""),
                fmt(c.get("value")),
                verdict_cell(c.get("verdict")),
                c.get("explanation", ""),
            )
        )
    out.append(Heading("Projection and Lyapunov checks"))
    if rows:
        out.append(
            Table(
                ("scenario", "fidelity", "check", "value", "verdict", "explanation"),
                tuple(rows),
                cls="checks",
                numeric=(False, False, False, True, False, False),
            )
        )
    else:
        out.append(Para("No projection or Lyapunov check was recorded."))
    out.append(
        Para(
            "Theorem 1 of the paper gives V̇ ≤ −ēᵀK_d ē when the torque the network must "
            "supply is exactly w*ᵀΦ with w* in the ball, the adaptation is continuous and the "
            "control torque acts in Euler coordinates without limits. The flights break each "
            "assumption: the torque U is applied in body axes (Euler-coordinate torque WᵀU, "
            "W ≠ I away from level: at θ = −30° the (1, 3) entry −sin θ is 0.5), the law is "
            "sampled at the controller rate, the rotors saturate, the inertia and gyroscopic "
            "coupling are not of the form w*ᵀΦ, and sensor noise and gust torques are "
            "unmatched. The Lyapunov check above says how much V rises and where."
        )
    )
    fl = flights(run)
    for (v, s, f), _rec in fl.items():
        if v == variant:
            out.append(_flight_figures(run, variant, res, s, f))
    return out
