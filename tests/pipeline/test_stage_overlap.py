"""A checks-only stage (the certificates) beside the stages after it: the same run as in order."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
from pipeline_toys import shortened

from workbench import pipeline
from workbench.errors import NumericalError, SpecError


def _design():
    return shortened("flagship", count=3, duration=4.0, fidelity=("ideal",))


def _run(design, monkeypatch, threads, certify=None):
    """run_stages with $WORKBENCH_STAGE_THREADS = threads; the certificates stage's function
    wrapped to note the thread it ran on (and replaced by ``certify`` when given)."""
    monkeypatch.setenv("WORKBENCH_STAGE_THREADS", str(threads))
    seen = []
    stages = []
    for st in pipeline.design_stages(design):
        if st.name.endswith("/certificates"):
            assert st.checks_only
            inner = certify or st.func

            def func(_inner=inner, **kw):
                seen.append(threading.current_thread().name)
                return _inner(**kw)

            st = dataclasses.replace(st, func=func)
        stages.append(st)
    return pipeline.run_stages(design, stages), seen


def _same(a, b):
    (ra, ca, code_a), (rb, cb, code_b) = a, b
    assert [(r.name, r.status) for r in ra] == [(r.name, r.status) for r in rb]
    assert code_a == code_b
    assert [(c.name, c.verdict, c.value) for c in ca] == [(c.name, c.verdict, c.value) for c in cb]
    for x, y in zip(ra, rb):
        assert (x.error or {}).get("message") == (y.error or {}).get("message")
        if x.status == "ok":
            xa, ya = x.result.arrays(), y.result.arrays()
            assert sorted(xa) == sorted(ya)
            for k in xa:
                np.testing.assert_array_equal(np.asarray(xa[k]), np.asarray(ya[k]), err_msg=k)


def test_certificates_beside_the_verification_give_the_run_in_order(monkeypatch):
    design = _design()
    inorder, seen1 = _run(design, monkeypatch, 1)
    beside, seen2 = _run(design, monkeypatch, 2)
    assert seen1 == ["MainThread"] and seen2 == ["stage hinf/certificates"]
    assert {r.name: r.status for r in inorder[0]}["verification"] == "ok"
    _same(inorder, beside)
    rec = {r.name: r for r in beside[0]}["hinf/certificates"]
    assert rec.status == "ok" and rec.seconds > 0 and 0 < rec.cpu_seconds


def test_a_failed_certificate_stage_keeps_its_variant_out_of_the_flights_as_in_order(monkeypatch):
    design = _design()

    def broken(**kw):
        raise NumericalError("the LMI solver gave up")

    inorder, _ = _run(design, monkeypatch, 1, broken)
    beside, seen = _run(design, monkeypatch, 2, broken)
    assert seen == ["stage hinf/certificates"]
    _same(inorder, beside)
    status = {r.name: r.status for r in beside[0]}
    assert status["hinf/certificates"] == "failed" and status["verification"] == "failed"
    (ver,) = [r for r in beside[0] if r.name == "verification"]
    assert "no controller variant" in ver.error["message"]
    assert beside[2] == inorder[2] != 0


def test_stage_threads_setting_is_checked(monkeypatch):
    monkeypatch.setenv("WORKBENCH_STAGE_THREADS", "two")
    with pytest.raises(SpecError, match="WORKBENCH_STAGE_THREADS"):
        pipeline.run_stages(_design(), pipeline.design_stages(_design())[:1])
