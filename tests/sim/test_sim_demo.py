"""The interim demo runs, every vehicle finishes, and the summary names what it shows."""

from workbench.demo import main


def test_demo_summary(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "ideal      ok" in out and "realistic  ok" in out
    assert "'ok': 100, 'diverged': 0" in out
