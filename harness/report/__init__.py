"""The HTML report of one run: the paper's tables and figures rebuilt from `results/<run-id>/` alone.

`build_report(run_dir, out_root)` reads a complete run (results.csv, meta.json, files/), puts the
paper's published numbers (configs/paper_reference.toml) beside ours, draws the figures with
matplotlib (Agg) and writes `reports/<run-id>/index.html` with its PNGs and a copy of the raw
results, then points `reports/latest` at it. Nothing here needs an OpenCL device: the report
never imports pyopencl or embreex, so `make report` works on any machine that has the results.

Modules: `data` (medians and lookups over the tidy rows, the Figure 5 crossover), `paper`
(the reference numbers), `html` (escaping, tables, number formats, the page), `figures` (PNGs),
`sections` and `figsections` (one function per report section), `publish` (atomic folder and
the `latest` link), `commands` (`python -m harness report`).
"""

from harness.report.publish import build_report

__all__ = ["build_report"]
