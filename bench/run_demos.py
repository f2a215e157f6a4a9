"""Every demo at its full setting (and at --small), each in its own process, with its wall time.

    python bench/run_demos.py [--out outputs/bench_demos] [--only NAME ...] [--no-small]

Wall time is that of ``python demos/NAME.py --out DIR`` from start-up to the last picture
(JAX and the imports included), the same as ``morphofold demo NAME`` takes. Each demo's numbers
(the ``key = value`` lines it prints) go in the table too. Writes a markdown table to stdout and
bench/results/demos.md; the run times in the demos' docstrings come from it.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NUMBER = re.compile(r"^  (\w+) = (\S+)$")


def run_one(name: str, out: Path, small: bool) -> tuple[float, int, dict[str, str]]:
    """(wall s, exit code, numbers printed) of one demo run in a fresh process."""
    cmd = [sys.executable, str(ROOT / "demos" / f"{name}.py"), "--out", str(out)] + (["--small"] if small else [])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    started = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - started
    if proc.returncode:
        sys.stderr.write(proc.stdout + proc.stderr)
    numbers = {m.group(1): m.group(2) for m in map(NUMBER.match, proc.stdout.splitlines()) if m}
    return wall, proc.returncode, numbers


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT))
    from morphofold.demos import list_demos

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench_demos")
    parser.add_argument("--only", nargs="*", default=None, help="demo names (default: all)")
    parser.add_argument("--no-small", action="store_true", help="skip the --small runs")
    args = parser.parse_args(argv)
    names = args.only or [d.name for d in list_demos(ROOT / "demos")]
    rows, failed = [], 0
    for name in names:
        wall, code, numbers = run_one(name, args.out / name, small=False)
        small_wall = None if args.no_small else run_one(name, args.out / f"{name}_small", small=True)[0]
        failed += code != 0
        shown = "failed" if code else f"{wall:.0f} s"
        small_shown = "-" if small_wall is None else f"{small_wall:.0f} s"
        rows.append(f"| {name} | {shown} | {small_shown} | " + ", ".join(f"{k} = {v}" for k, v in numbers.items()) + " |")
        print(rows[-1], flush=True)
    table = "\n".join(["| demo | full setting | --small | numbers (full setting) |", "|---|---|---|---|", *rows])
    text = (f"# Demos: wall time at the full setting and at --small\n\n`python bench/run_demos.py`, "
            f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores (shared machine).\n\n{table}\n")
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    (ROOT / "bench" / "results" / "demos.md").write_text(text)
    print("\n" + table)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
