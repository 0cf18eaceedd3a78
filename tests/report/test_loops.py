"""The loop-shaping story of an H∞ design: S, T, KS, SG and the disturbance responses.

Oracles: the state-space closed loops of python-control (an independent computation of
S and T, and S + T = I), the Hamiltonian H∞ norm behind the certified M_s, the controller's
own response where the loop gain is small (K S ≈ K), closed-form first-order responses and
the DC gain of the closed loop.
"""

from __future__ import annotations

from pathlib import Path

import control as ct
import numpy as np
import pytest

from workbench import pipeline
from workbench.pipeline.kinds.hinf_loopsyn import disturbance_steps, loop_functions
from workbench.report import write_reports
from workbench.runs import load_run

DESIGNS = Path(__file__).resolve().parents[2] / "designs"


def _plant_and_controller():
    """A frozen 2×2 plant with coupling and a 2×2 dynamic controller (literals)."""
    s = ct.tf("s")
    G = ct.ss(
        ct.tf(
            [[[2.0], [0.5]], [[0.3], [1.0]]],
            [[[1.0, 3.0, 2.0], [1.0, 1.0]], [[1.0, 2.0], [1.0, 4.0, 3.0]]],
        )
    )
    k1 = ct.ss(5.0 * (s + 1) / (s + 10))
    k2 = ct.ss(3.0 * (s + 2) / (s + 20))
    return G, ct.append(k1, k2)


def _sv(sys, w):
    r = np.moveaxis(np.asarray(sys(1j * w, squeeze=False)), -1, 0)
    return np.linalg.svd(r, compute_uv=False).T


def test_loop_functions_match_state_space_closed_loops():
    G, K = _plant_and_controller()
    w = np.logspace(-2, 3, 60)
    f = loop_functions(G, K, w)
    I2 = ct.ss([], [], [], np.eye(2))
    S = ct.feedback(I2, G * K)
    T = ct.feedback(G * K, I2)
    # S + T = I at every sample frequency (from the state-space loops, not from f)
    resp = np.asarray(S(1j * w, squeeze=False)) + np.asarray(T(1j * w, squeeze=False))
    np.testing.assert_allclose(resp, np.repeat(np.eye(2)[:, :, None], w.size, axis=2), atol=1e-9)
    np.testing.assert_allclose(f["S_out"], _sv(S, w), rtol=1e-8)
    np.testing.assert_allclose(f["T_out"], _sv(T, w), rtol=1e-8)
    np.testing.assert_allclose(f["S_in"], _sv(ct.feedback(I2, K * G), w), rtol=1e-8)
    np.testing.assert_allclose(f["KS"], _sv(ct.feedback(K, G), w), rtol=1e-8)
    np.testing.assert_allclose(f["SG"], _sv(ct.feedback(G, K), w), rtol=1e-8)
    # a coupled 2×2 loop: S at the input differs from S at the output
    assert np.max(np.abs(f["S_out"] - f["S_in"])) > 1e-3


def test_disturbance_steps_first_order_closed_form():
    # G = 1/(s + 1), K = 2: y = S d = (s + 1)/(s + 3) d, y(t) = 1/3 + (2/3) e^{-3t};
    # input disturbance y = G/(1 + GK) d = 1/(s + 3) d, y(t) = (1 - e^{-3t})/3
    t = np.linspace(0.0, 3.0, 301)
    r = disturbance_steps(ct.tf([1], [1, 1]), ct.tf([2], [1]), t)
    np.testing.assert_allclose(r["output"][:, 0, 0], 1 / 3 + 2 / 3 * np.exp(-3 * t), atol=1e-6)
    np.testing.assert_allclose(r["input"][:, 0, 0], (1 - np.exp(-3 * t)) / 3, atol=1e-6)


@pytest.fixture(scope="module")
def flagship(tmp_path_factory):
    """The flagship design's stages up to its certificates (no flights), with its report."""
    design = pipeline.load_design(DESIGNS / "flagship.toml")
    stages = [s for s in pipeline.design_stages(design) if s.name != "verification"]
    res = pipeline.run(design, out=tmp_path_factory.mktemp("loops"), stages=stages)
    write_reports(res.run_dir, ("html",))
    return res


def test_peak_sensitivity_is_the_certified_ms(flagship):
    cert = flagship["hinf/certificates"]
    sm = cert.loops_summary
    bound = next(i for i in cert.items if i["name"].startswith("bounded-real"))
    hinf = ct.ss(cert.sensitivity)
    from workbench.synthesis import hinfnorm

    norm, _ = hinfnorm(hinf.A, hinf.B, hinf.C, hinf.D)
    # the refined grid peak of σ(S_o) of the reduced loop is the H∞ norm of S (Hamiltonian)
    assert sm["peak_S_out_reduced"] == pytest.approx(norm, rel=1e-4)
    assert sm["peak_S_out_reduced"] <= norm * (1 + 1e-9)
    # and the LMI's certified bound is an upper bound that is tight
    assert bound["value"] >= sm["peak_S_out_reduced"] * (1 - 1e-6)
    assert bound["value"] == pytest.approx(sm["peak_S_out_reduced"], rel=1e-3)


def test_saved_loops_keep_s_plus_t_and_ks_meets_the_controller(flagship):
    syn, red = flagship["hinf/synthesis"], flagship["hinf/reduction"]
    cert = flagship["hinf/certificates"]
    loops, sm = cert.loops, cert.loops_summary
    G, Kr = syn.G, red.K_reduced
    w = loops["omega"]
    # S + T = I at sample frequencies of the saved loop, from the state-space closed loop
    n = G.noutputs
    S = ct.feedback(ct.ss([], [], [], np.eye(n)), ct.ss(G) * ct.ss(Kr))
    T = ct.feedback(ct.ss(G) * ct.ss(Kr), np.eye(n))
    idx = np.arange(0, w.size, 37)
    ssum = np.asarray(S(1j * w[idx], squeeze=False)) + np.asarray(T(1j * w[idx], squeeze=False))
    np.testing.assert_allclose(ssum, np.repeat(np.eye(n)[:, :, None], idx.size, 2), atol=1e-8)
    np.testing.assert_allclose(loops["S_out_reduced"][:, idx], _sv(S, w[idx]), rtol=1e-6)
    np.testing.assert_allclose(loops["T_out_reduced"][:, idx], _sv(T, w[idx]), rtol=1e-6)
    # at the Nyquist frequency the loop gain is small, so K S_o is K itself
    wn = np.array([sm["nyquist"]])
    assert np.max(_sv(ct.ss(G) * ct.ss(Kr), wn)) < 0.1
    k_at_nyquist = float(_sv(ct.ss(Kr), wn)[0, 0])
    assert sm["KS_nyquist_reduced"] == pytest.approx(k_at_nyquist, rel=0.1)
    # and K is strictly proper (D_K = 0), so K S_o rolls off beyond it
    assert sm["K_D_reduced"] == 0.0
    assert loops["KS_reduced"][0, -1] < sm["KS_nyquist_reduced"]


def test_disturbance_responses_start_whole_and_settle_at_the_dc_gain(flagship):
    syn, red = flagship["hinf/synthesis"], flagship["hinf/reduction"]
    loops = flagship["hinf/certificates"].loops
    G = ct.ss(syn.G)
    n = G.noutputs
    sm = flagship["hinf/certificates"].loops_summary
    assert sm["settled"] and loops["t"][-1] >= 5 * sm["slowest_time_constant"]
    for tag, K in (("full", red.K_full), ("reduced", red.K_reduced)):
        out, inp = loops[f"dist_output_{tag}"], loops[f"dist_input_{tag}"]
        # an output step is seen whole at once (G strictly proper) ...
        np.testing.assert_allclose(out[0], np.eye(n), atol=1e-9)
        assert np.all(inp[0] == pytest.approx(0.0, abs=1e-9))
        # ... and both settle at the closed loops' DC gains (five slowest time constants)
        dc_out = ct.dcgain(ct.feedback(ct.ss([], [], [], np.eye(n)), G * ct.ss(K)))
        dc_in = ct.dcgain(ct.feedback(G, ct.ss(K)))
        scale = np.max(np.abs(dc_in))
        np.testing.assert_allclose(out[-1], dc_out, atol=0.02)
        np.testing.assert_allclose(inp[-1], dc_in, atol=0.02 * scale)


def test_report_shows_the_loop_functions(flagship):
    run = load_run(flagship.run_dir)
    html = (flagship.run_dir / "report.html").read_text(encoding="utf-8")
    assert "Closed-loop functions and disturbance responses" in html
    for fid in ("loops-out", "loops-in", "loops-ks", "dist-output", "dist-input"):
        assert f"hinf-{fid}" in html
        assert (flagship.run_dir / "figures" / f"hinf-{fid}.svg").stat().st_size > 1000
    # the certified M_s is in the table beside the peak of σ(S_o)
    assert "certified bound on M_s" in html
    sm = run.stage("hinf/certificates")["loops_summary"]
    assert sm["input_output_differ"] is True
    # the loop-shape fit numbers are shown, band by band
    assert "mean deviation (dB)" in html
    for band in ("low", "below", "above", "high"):
        assert f"<td>{band}</td>" in html


def test_a_loop_too_slow_to_settle_says_so(tmp_path):
    """The Crazyflie rotor-failure loop (target 1000/(10 s + 1)) has a mode far slower than
    its 100 rad/s crossover: the steps stop at 400/ω_c and the caption says they have not
    settled, with the mode's time constant."""
    design = pipeline.load_design(DESIGNS / "crazyflie_rotor_failure.toml")
    stages = [s for s in pipeline.design_stages(design) if s.name != "verification"]
    res = pipeline.run(design, out=tmp_path, stages=stages)
    write_reports(res.run_dir, ("html",))
    cert = res["hinf/certificates"]
    sm, t = cert.loops_summary, cert.loops["t"]
    syn, red = res["hinf/synthesis"], res["hinf/reduction"]
    slow = min(
        float(np.min(np.abs(np.linalg.eigvals(ct.feedback(ct.ss(syn.G), ct.ss(k)).A).real)))
        for k in (red.K_full, red.K_reduced)
    )
    assert sm["slowest_time_constant"] == pytest.approx(1 / slow, rel=1e-9)
    assert not sm["settled"] and t[-1] == pytest.approx(400 / sm["crossover"])
    assert 5 * sm["slowest_time_constant"] > t[-1]
    html = (res.run_dir / "report.html").read_text(encoding="utf-8")
    assert "has not settled by then" in html
