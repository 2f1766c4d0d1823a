"""gridbench: reproduce and extend 'Compressed Grids for GPU Ray Tracing of Large Models'."""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNELS = ROOT / "kernels"
