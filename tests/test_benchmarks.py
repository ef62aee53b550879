"""The benchmark scripts still run against the code they measure (a figure in
docs/bench is only as good as the run that printed it): each on a tiny case, in its own
process, since some swap methods for timers or stubs while they run."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_vector_runs_every_part_on_a_tiny_case():
    args = ["--scenario", "tiny", "--copies", "1", "2", "--decisions", "200"]
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_vector.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    for line in ("B =   2, copy=False", "where a decision's time goes", "no maps, vector or mask"):
        assert line in out.stdout, out.stdout
    assert "memory per copy" in out.stdout


def test_compiled_floor_runs_beside_the_engine():
    args = ["--copies", "1", "2", "--decisions", "200"]
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "compiled_floor.py"), *args],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "B =   2:" in out.stdout and "ObjectSearchVectorEnv, B = 2" in out.stdout, out.stdout
