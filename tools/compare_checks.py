"""Compare the checks of two run folders: same names, their values and verdicts.

``python tools/compare_checks.py OLD_RUN NEW_RUN`` prints every check of OLD with its value
in both and the relative difference, then the largest difference. It reads results.json of
either layout (``passed``/``detail`` or ``verdict``/``explanation``), so a run folder from an
older version can be compared with a new one; checks are matched by (name, fidelity).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path


def _checks(run: Path) -> dict:
    res = json.loads((Path(run) / "results.json").read_text(encoding="utf-8"))
    out = {}
    for c in res.get("checks", []):
        key = (c["name"], c.get("fidelity", ""), c.get("variant", ""), c.get("scenario", ""))
        out[key] = (float(c["value"]), bool(c.get("verdict", c.get("passed"))))
    return out, res.get("exit_code")


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__)
        return 2
    (old, old_code), (new, new_code) = _checks(argv[0]), _checks(argv[1])
    by_short = {(k[0], k[1]): v for k, v in new.items()}
    worst = 0.0
    missing = 0
    for k, (a, va) in old.items():
        hit = new.get(k) or by_short.get((k[0], k[1]))
        if hit is None:
            print(f"MISSING in new: {k}")
            missing += 1
            continue
        b, vb = hit
        same = a == b or (math.isinf(a) and math.isinf(b)) or (math.isnan(a) and math.isnan(b))
        rel = 0.0 if same else abs(a - b) / max(abs(a), 1e-300)
        worst = max(worst, rel)
        flag = "" if rel <= 1e-9 and va == vb else "   <-- differs"
        print(f"{k[0][:58]:58s} {k[1]:9s} {a:.10g} {b:.10g} rel {rel:.1e} {va}->{vb}{flag}")
    print(
        f"{len(old)} checks, {missing} missing; largest relative difference {worst:.3g}; "
        f"exit codes {old_code} -> {new_code}"
    )
    return 0 if worst <= 1e-9 and not missing and old_code == new_code else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
