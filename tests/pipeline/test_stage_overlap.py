"""A checks-only stage (the certificates) beside the stages after it: the same run as in order."""

from __future__ import annotations

import dataclasses
import os
import threading

import numpy as np
import pytest
from pipeline_toys import shortened

from workbench import pipeline
from workbench.errors import NumericalError, SpecError
from workbench.parallel import can_fork


def _design():
    return shortened("flagship", count=3, duration=4.0, fidelity=("ideal",))


def _run(design, monkeypatch, threads, certify=None, side="fork", notes=None):
    """run_stages with $WORKBENCH_STAGE_THREADS = threads and $WORKBENCH_SIDE_STAGE = side;
    the certificates stage's function wrapped to note the process and thread it ran in, a
    line in the file ``notes`` (a forked copy's memory is its own), and replaced by
    ``certify`` when given."""
    monkeypatch.setenv("WORKBENCH_STAGE_THREADS", str(threads))
    monkeypatch.setenv("WORKBENCH_SIDE_STAGE", side)
    stages = []
    for st in pipeline.design_stages(design):
        if st.name.endswith("/certificates"):
            assert st.checks_only
            inner = certify or st.func

            def func(_inner=inner, **kw):
                if notes is not None:
                    with open(notes, "a") as fh:
                        fh.write(f"{os.getpid()} {threading.current_thread().name}\n")
                return _inner(**kw)

            st = dataclasses.replace(st, func=func)
        stages.append(st)
    return pipeline.run_stages(design, stages)


def _where(notes):
    """[(ran in this process, thread name)] of the wrapped stage's calls."""
    if not os.path.exists(notes):
        return []
    rows = [line.split(" ", 1) for line in open(notes).read().splitlines()]
    return [(int(pid) == os.getpid(), name) for pid, name in rows]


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


@pytest.mark.parametrize("side", ["fork", "thread"])
def test_certificates_beside_the_verification_give_the_run_in_order(monkeypatch, tmp_path, side):
    design = _design()
    n1, n2 = tmp_path / "inorder", tmp_path / "beside"
    inorder = _run(design, monkeypatch, 1, notes=n1)
    beside = _run(design, monkeypatch, 2, side=side, notes=n2)
    assert _where(n1) == [(True, "MainThread")]
    if side == "thread" or not can_fork():
        assert _where(n2) == [(True, "stage hinf/certificates")]
    else:  # a forked copy, its result sent back pickled (python-control systems included)
        assert _where(n2) == [(False, "MainThread")]
    assert {r.name: r.status for r in inorder[0]}["verification"] == "ok"
    _same(inorder, beside)
    rec = {r.name: r for r in beside[0]}["hinf/certificates"]
    assert rec.status == "ok" and rec.seconds > 0 and 0 < rec.cpu_seconds
    S = rec.result.sensitivity  # a live system, rebuilt from what the copy sent
    ref = {r.name: r for r in inorder[0]}["hinf/certificates"].result.sensitivity
    for k in "ABCD":
        np.testing.assert_array_equal(getattr(S, k), getattr(ref, k))
    assert S.input_labels == ref.input_labels and S.output_labels == ref.output_labels


@pytest.mark.parametrize("side", ["fork", "thread"])
def test_a_failed_certificate_stage_keeps_its_variant_out_of_the_flights_as_in_order(
    monkeypatch, tmp_path, side
):
    design = _design()

    def broken(**kw):
        raise NumericalError("the LMI solver gave up")

    inorder = _run(design, monkeypatch, 1, broken)
    beside = _run(design, monkeypatch, 2, broken, side=side, notes=tmp_path / "n")
    assert [name for _, name in _where(tmp_path / "n")] == [
        "MainThread" if side == "fork" and can_fork() else "stage hinf/certificates"
    ]
    _same(inorder, beside)
    status = {r.name: r.status for r in beside[0]}
    assert status["hinf/certificates"] == "failed" and status["verification"] == "failed"
    (ver,) = [r for r in beside[0] if r.name == "verification"]
    assert "no controller variant" in ver.error["message"]
    assert beside[2] == inorder[2] != 0


@pytest.mark.skipif(not can_fork(), reason="os.fork is POSIX only")
def test_a_forked_copy_that_dies_has_the_stage_run_here_at_the_join(monkeypatch, tmp_path):
    design = _design()
    parent = os.getpid()

    def dies_in_a_copy(**kw):
        if os.getpid() != parent:
            os._exit(7)  # the copy ends without a word
        return certify(**kw)

    (certify,) = [
        st.func for st in pipeline.design_stages(design) if st.name.endswith("/certificates")
    ]
    inorder = _run(design, monkeypatch, 1)
    beside = _run(design, monkeypatch, 2, dies_in_a_copy, notes=tmp_path / "n")
    # the copy's call, then the stage again in this process
    assert _where(tmp_path / "n") == [(False, "MainThread"), (True, "MainThread")]
    _same(inorder, beside)


def test_side_stage_setting_is_checked(monkeypatch):
    monkeypatch.setenv("WORKBENCH_STAGE_THREADS", "2")
    monkeypatch.setenv("WORKBENCH_SIDE_STAGE", "process")
    with pytest.raises(SpecError, match="WORKBENCH_SIDE_STAGE.*'process'"):
        pipeline.run_stages(_design(), pipeline.design_stages(_design()))


def test_stage_threads_setting_is_checked(monkeypatch):
    monkeypatch.setenv("WORKBENCH_STAGE_THREADS", "two")
    with pytest.raises(SpecError, match="WORKBENCH_STAGE_THREADS"):
        pipeline.run_stages(_design(), pipeline.design_stages(_design())[:1])
