"""HTML building blocks: escaping, number formats, tables and the page shell.

Every piece of text that reaches the page goes through `esc` (or a formatter that returns plain
digits and units), so a scene or config string can never inject markup. Missing values show as
an em dash with a title saying they are missing, never as zero.
"""

from __future__ import annotations

import html
import math

MISSING = '<span class="missing" title="not in this run">—</span>'
MB = 2**20  # the paper's MB (its 1258.48 MB is its 1.22 GB)


def esc(text) -> str:
    return html.escape(str(text), quote=True)


def _ok(x) -> bool:
    return x is not None and not (isinstance(x, float) and math.isnan(x))


def sig(x: float, digits: int = 3) -> str:
    """`digits` significant digits without exponent for everyday magnitudes."""
    if x == 0:
        return "0"
    mag = math.floor(math.log10(abs(x)))
    decimals = max(0, digits - 1 - mag)
    return f"{x:,.{decimals}f}"


def num(x, digits: int = 3, unit: str = "") -> str:
    if not _ok(x):
        return MISSING
    return esc(sig(float(x), digits) + (f" {unit}" if unit else ""))


def small(x, digits: int = 3) -> str:
    """Small dimensionless numbers (relative t differences): scientific below 0.001."""
    if not _ok(x):
        return MISSING
    return esc("0" if x == 0 else f"{x:.{digits - 1}e}" if abs(x) < 1e-3 else sig(float(x), digits))


def exact(x) -> str:
    return esc(f"{float(x):,.0f}") if _ok(x) else MISSING


def count(x) -> str:
    if not _ok(x):
        return MISSING
    x = float(x)
    for div, suffix in ((1e9, " G"), (1e6, " M"), (1e3, " K")):
        if abs(x) >= div:
            return esc(f"{x / div:.2f}{suffix}")
    return esc(f"{x:.0f}")


def mbytes(nbytes) -> str:
    """Bytes in the paper's MB, two decimals (KB below 0.1 MB so small smoke scenes stay legible)."""
    if not _ok(nbytes):
        return MISSING
    if nbytes < 0.1 * MB:
        return esc(f"{nbytes / 1024:.2f} KB")
    return esc(f"{nbytes / MB:,.2f} MB")


def paper_mb(mb) -> str:
    return esc(f"{mb:,.2f} MB") if _ok(mb) else MISSING


def printed(x, unit: str, decimals: int | None = None) -> str:
    """A paper number at the precision the paper printed it (`decimals`, or as short as possible)."""
    if not _ok(x):
        return MISSING
    return esc((f"{x:,.{decimals}f}" if decimals is not None else f"{x:g}") + f" {unit}")


def ms(seconds, digits: int = 3) -> str:
    return num(seconds * 1e3, digits, "ms") if _ok(seconds) else MISSING


def ratio(x, digits: int = 3) -> str:
    return num(x, digits, "×")


def pct(x, decimals: int = 1) -> str:
    return esc(f"{100 * x:.{decimals}f} %") if _ok(x) else MISSING


def table(headers: list[str], rows: list[list[str]], caption: str = "", cls: str = "") -> str:
    """A real <table>. Headers are plain text (escaped here); cells are already-formatted HTML."""
    head = "".join(f"<th>{esc(h)}</th>" for h in headers)
    body = "\n".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return (
        f'<div class="scroll"><table class="{esc(cls)}">{cap}<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n'
        f"</tbody></table></div>"
    )


def kv_table(pairs: list[tuple[str, str]], cls: str = "kv") -> str:
    rows = "\n".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>" for k, v in pairs)
    return f'<table class="{esc(cls)}"><tbody>\n{rows}\n</tbody></table>'


def figure(src: str, alt: str, caption_html: str) -> str:
    return f'<figure><img src="{esc(src)}" alt="{esc(alt)}"><figcaption>{caption_html}</figcaption></figure>'


def note(text_html: str, cls: str = "note") -> str:
    return f'<p class="{esc(cls)}">{text_html}</p>'


CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1d232b;
       max-width: 1180px; margin: 2em auto; padding: 0 1.2em; background: #fcfcfd; }
h1 { font-size: 1.7em; margin-bottom: .2em; } h2 { border-bottom: 2px solid #d6dbe3; padding-bottom: .2em;
margin-top: 2.2em; } h3 { margin-top: 1.4em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .92em; }
th, td { border: 1px solid #d6dbe3; padding: .25em .6em; text-align: right; vertical-align: top; }
thead th { background: #eef1f5; text-align: center; } td:first-child, tbody th { text-align: left; }
td { white-space: nowrap; } td:first-child { white-space: normal; } table.text2 td:nth-child(2) { text-align: left; }
table.kv th { background: #f5f6f8; font-weight: 600; }
table.kv td { text-align: left; font-family: ui-monospace, monospace; white-space: normal; overflow-wrap: anywhere; }
tbody tr:nth-child(even) td { background: #f8f9fb; }
caption { caption-side: bottom; text-align: left; color: #59616c; font-size: .9em; padding-top: .3em; }
.paper { color: #7a4a00; } .missing { color: #a0a6ae; } .bad { color: #b00020; font-weight: 600; }
.note { background: #f1f5fb; border-left: 4px solid #6b8fc7; padding: .5em .8em; }
.warn { background: #fff6e5; border-left: 4px solid #d9a13b; padding: .5em .8em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #e1e4ea; background: white; }
figcaption { color: #444c56; font-size: .92em; margin-top: .3em; }
pre { background: #f5f6f8; padding: .8em; overflow-x: auto; font-size: .85em; border: 1px solid #e1e4ea; }
nav ol { columns: 2; } .scroll { overflow-x: auto; } code { font-family: ui-monospace, monospace; font-size: .92em; }
"""


def page(title: str, body: str) -> str:
    return (
        f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n"
    )


def section(sid: str, title: str, body: str) -> str:
    return f'<section id="{esc(sid)}">\n<h2>{esc(title)}</h2>\n{body}\n</section>'
