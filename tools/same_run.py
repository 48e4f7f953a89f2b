#!/usr/bin/env python3
"""Behaviour-unchanged check of two mission output folders.

    python3 tools/same_run.py OUT_A OUT_B

Compares `report.json` of the two folders with every key whose name holds
"second", "wall_clock", "elapsed" or ends in "_s" removed (timings differ run to
run; seeded outcomes must not), and `as_built.ply` byte for byte when both
folders have one, or against `as_built.ply.sha256` (the hex digest) where a folder keeps only
that (the baselines committed under docs/sessions/baselines/). Prints each difference (JSON path, value in A, value in B) and
exits 0 when there is none, 1 otherwise, 2 on unreadable input.
"""

import hashlib
import json
import sys
from pathlib import Path


def timing_key(k: str) -> bool:
    return "second" in k or "wall_clock" in k or "elapsed" in k or k.endswith("_s")


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not timing_key(k)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


def diff(a, b, path, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append((f"{path}.{k}", a.get(k, "<missing>"), b.get(k, "<missing>")))
            else:
                diff(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((f"{path}[len]", len(a), len(b)))
        for i, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{i}]", out)
    elif a != b:
        out.append((path, a, b))


def ply_digest(d: Path):
    """sha256 of d/as_built.ply, or the digest kept in d/as_built.ply.sha256, or None."""
    if (d / "as_built.ply").exists():
        return hashlib.sha256((d / "as_built.ply").read_bytes()).hexdigest()
    if (d / "as_built.ply.sha256").exists():
        return (d / "as_built.ply.sha256").read_text().split()[0]
    return None


def main() -> int:
    if len(sys.argv) != 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    da, db = Path(sys.argv[1]), Path(sys.argv[2])
    try:
        ra = strip(json.loads((da / "report.json").read_text()))
        rb = strip(json.loads((db / "report.json").read_text()))
    except (OSError, ValueError) as e:
        print(f"cannot read a report: {e}", file=sys.stderr)
        return 2
    out = []
    diff(ra, rb, "report", out)
    for p, x, y in out[:50]:
        print(f"{p}: {x!r} | {y!r}")
    if len(out) > 50:
        print(f"... {len(out) - 50} more")
    print(f"report.json: {len(out)} differences (timing keys removed)")
    ha, hb = ply_digest(da), ply_digest(db)
    ply_same = True
    if ha and hb:
        ply_same = ha == hb
        print(f"as_built.ply: {'identical' if ply_same else 'DIFFERENT'} (sha256 {ha[:12]} | {hb[:12]})")
    else:
        print("as_built.ply: not in both folders, not compared")
    return 0 if not out and ply_same else 1


if __name__ == "__main__":
    sys.exit(main())
