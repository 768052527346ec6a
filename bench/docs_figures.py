"""Regenerate the README's figures in ``docs/figures/`` from the bundled scenarios and
campaigns at this commit, through the command line a user runs.

    .venv/bin/python bench/docs_figures.py [--only NAME[,NAME]] [--dpi 100]

Each figure is the command's own output file, reduced for the page: drawn at ``--dpi`` and
stored with a 256-colour palette. The campaigns take about a minute each on 2 cores.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures"
FTCONTROL = [sys.executable, "-m", "ftcontrol"]


def _ftcontrol(*args: str) -> None:
    subprocess.run([*FTCONTROL, *args], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def _reduce(src: Path, name: str) -> Path:
    """``src`` as ``docs/figures/<name>``, with a 256-colour palette."""
    dst = OUT / name
    with Image.open(src) as im:
        im.convert("RGB").quantize(256).save(dst, optimize=True)
    return dst


def panda_lock6(tmp: Path, dpi: str) -> list[Path]:
    _ftcontrol(
        "run", "scenarios/panda_lock6_ft.toml", "--out", str(tmp / "run"), "--no-rerun",
        "--dpi", dpi,
    )  # fmt: skip
    return [_reduce(tmp / "run" / "figures" / "cartesian.png", "panda_lock6_ft_cartesian.png")]


def lock_sweep(tmp: Path, dpi: str) -> list[Path]:
    _ftcontrol("campaign", "campaigns/lock_sweep.toml", "--out", str(tmp / "c"))
    _ftcontrol("analyze", str(tmp / "c"), "--dpi", dpi)
    a = tmp / "c" / "analysis"
    return [
        _reduce(a / "fault_tolerance_map.png", "lock_sweep_fault_tolerance_map.png"),
        _reduce(a / "distributions.png", "lock_sweep_distributions.png"),
    ]


def panda_lock_sweep(tmp: Path, dpi: str) -> list[Path]:
    _ftcontrol("campaign", "campaigns/panda_lock_sweep.toml", "--out", str(tmp / "c"))
    _ftcontrol("analyze", str(tmp / "c"), "--dpi", dpi)
    return [_reduce(tmp / "c" / "analysis" / "fault_tolerance_map.png", "panda_lock_sweep_map.png")]


FIGURES: dict[str, Callable[[Path, str], list[Path]]] = {
    "panda_lock6": panda_lock6,
    "lock_sweep": lock_sweep,
    "panda_lock_sweep": panda_lock_sweep,
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", help=f"comma-separated, of: {', '.join(FIGURES)}")
    p.add_argument("--dpi", default="100", help="resolution drawn at [dots/inch] (100)")
    args = p.parse_args(argv)
    names = args.only.split(",") if args.only else list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        p.error(f"unknown figure {unknown[0]!r}: one of {', '.join(FIGURES)}")
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            for path in FIGURES[name](Path(tmp), args.dpi):
                print(path.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
