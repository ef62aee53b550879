"""Run one benchmark script and keep what it printed in docs/bench/<script>.txt.

``python benchmarks/record.py benchmarks/bench_env.py [args ...]``: the output goes to the
terminal as it comes and, headed by the command and the UTC date, to the page's data
(docs/performance.md reads these files); of a line redrawn with carriage returns (a progress
bar) the file keeps the last state. The script's exit code is returned; a failed run
leaves the previous file in place.
"""

from __future__ import annotations

import datetime
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "bench"


def main(argv: list[str], out: Path = OUT) -> int:
    if not argv or not argv[0].endswith(".py"):
        print("usage: python benchmarks/record.py benchmarks/SCRIPT.py [args ...]", file=sys.stderr)
        return 2
    script = Path(argv[0])
    proc = subprocess.Popen(
        [sys.executable, str(script), *argv[1:]], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    assert proc.stdout is not None
    lines = []
    for line in proc.stdout:
        print(line, end="", flush=True)
        lines.append(line.rsplit("\r", 1)[-1])  # a progress bar keeps its last state
    if proc.wait() != 0:
        return proc.returncode
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    command = " ".join(["python", script.as_posix(), *argv[1:]])
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{script.stem}.txt").write_text(f"$ {command}   # {date}\n" + "".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
