"""No measured figure in a comment or docstring of `kernels/`, `harness/` or `reference_cpu/`.

Comments say what a thing is for and why it is right; a speed, a ratio between two runs, a
percentage of a measurement or a measured time is true of one machine on one day and goes in
docs/RESULTS.md or a commit message. The scan reads Python comments (tokenize) and docstrings
(ast), and the `//` and `/* */` comments of the OpenCL and C++ sources; user-facing strings
(messages, report text, help) are not comments and are not read. `ALLOWED` lists the few
figures that are not measurements of this code's speed, each with its reason.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("kernels", "harness", "reference_cpu")
C_SUFFIXES = (".cl", ".h", ".cpp", ".hpp")

NUMBER = r"\d+(?:\.\d+)?(?:\s*-\s*\d+(?:\.\d+)?)?"  # 1.2, 1.2-1.8
FIGURES = {
    "a speed ratio": re.compile(rf"{NUMBER}\s*x\s+(?:faster|slower|the|its|over|as fast)\b", re.I),
    "a bare ratio": re.compile(rf"\b{NUMBER}\s*x(?=\s*[,;.)(])"),
    "x faster": re.compile(r"x\s+(?:faster|slower)\b", re.I),
    "a ray rate": re.compile(rf"{NUMBER}\s*M?rays/s|M?rays/s\s*(?:of|at|:)?\s*{NUMBER}", re.I),
    "a percentage": re.compile(rf"{NUMBER}\s*%"),
    "a measured time": re.compile(rf"{NUMBER}\s*(?:s|ms|min|µs|us)\b"),
}

# (path, text the figure sits in): figures that are not a measurement of this code's speed.
ALLOWED = {
    # The limits a config is held to state the measured costs they are derived from (the rule).
    ("harness/limits.py", ""),
}


def python_comments(text: str) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python source."""
    out = [
        (tok.start[0], tok.string)
        for tok in tokenize.generate_tokens(io.StringIO(text).readline)
        if tok.type == tokenize.COMMENT
    ]
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                if isinstance(body[0].value.value, str):
                    out.append((body[0].lineno, body[0].value.value))
    return out


C_TOKENS = re.compile(r'//[^\n]*|/\*.*?\*/|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'', re.S)


def c_comments(text: str) -> list[tuple[int, str]]:
    """(line, text) of every `//` and `/* */` comment of a C, C++ or OpenCL source (strings skipped)."""
    return [
        (text.count("\n", 0, m.start()) + 1, m.group())
        for m in C_TOKENS.finditer(text)
        if m.group().startswith(("//", "/*"))
    ]


def comments(path: Path) -> list[tuple[int, str]]:
    text = path.read_text()
    return python_comments(text) if path.suffix == ".py" else c_comments(text)


def figures(text: str) -> list[tuple[str, str]]:
    """(kind, matched text) of every figure in a comment's text."""
    flat = " ".join(text.split())
    return [(kind, m.group()) for kind, pattern in FIGURES.items() for m in pattern.finditer(flat)]


def sources() -> list[Path]:
    return sorted(
        p
        for folder in FOLDERS
        for p in (ROOT / folder).rglob("*")
        if p.suffix in (".py", *C_SUFFIXES) and ".venv" not in p.parts and "build" not in p.parts
    )


def _allowed(rel: str, comment: str) -> bool:
    return any(rel == path and snippet in comment for path, snippet in ALLOWED)


def test_no_measured_figures_in_comments():
    found = []
    for path in sources():
        rel = path.relative_to(ROOT).as_posix()
        for line, comment in comments(path):
            if _allowed(rel, comment):
                continue
            found += [f"{rel}:{line}: {kind}: {what!r}" for kind, what in figures(comment)]
    assert not found, "measured figures in comments (move them to docs/RESULTS.md):\n" + "\n".join(found)


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("the packet measured 1.2-1.8 x the one-ray walk", "a speed ratio"),
        ("1.1 x faster on Lucy", "a speed ratio"),
        ("about 2x faster", "x faster"),
        ("measured no faster: 0.90-1.04 x, in the runs below", "a bare ratio"),
        ("lose where cells are small (lucy: 0.8 x)", "a bare ratio"),
        ("12.5 Mrays/s on PoCL", "a ray rate"),
        ("about 60 % of the candidates", "a percentage"),
        ("8 items 375 ms; 64 items 647 ms", "a measured time"),
        ("8 of the 56\n   s of a build", "a measured time"),
    ],
)
def test_the_scan_finds_figures(text, kind):
    assert kind in {k for k, _ in figures(text)}


@pytest.mark.parametrize(
    "text",
    [
        "12 floats per triangle",
        "a 4 x 2 or 4 x 4 pixel block",
        "1024 x 1024 rays",
        "uint32 words (4 B each)",
        "W of kernels/rank.h: 256 cells",
        "2^32 - 1 slots",
        "x + Mx * y",
    ],
)
def test_the_scan_passes_what_is_not_a_measurement(text):
    assert figures(text) == []


def test_comments_are_read_and_strings_are_not():
    py = 'MSG = "3 x faster"  # 4 x faster\n\n\ndef f():\n    """5 %."""\n    return "6 %"\n'
    assert [t for _, t in python_comments(py)] == ["# 4 x faster", "5 %."]
    c = 'const char *s = "// 7 %"; // 8 %\n/* 9\n % */ int x; char q = \'"\';\n// 10 %\n'
    assert c_comments(c) == [(1, "// 8 %"), (2, "/* 9\n % */"), (4, "// 10 %")]


def test_every_allowance_names_a_scanned_file():
    scanned = {p.relative_to(ROOT).as_posix() for p in sources()}
    assert {path for path, _ in ALLOWED} <= scanned
