"""A report as a list of blocks (headings, paragraphs, tables, figures), rendered twice: to
Markdown with the figures as PNG files beside it, and to one self-contained HTML page with the
same figures embedded (base64), so the page can be mailed or archived on its own. Figures are
:class:`matplotlib.figure.Figure` objects (:mod:`brachium.plotting`: no pyplot, no backend
chosen), rendered once when the report is written, with the run id in their PNG metadata."""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from brachium import plotting
from brachium.runs import RunDirectory

#: resolution of a report's figures [dots per inch]
DPI = 100

_STYLE = ("body{font-family:system-ui,sans-serif;max-width:60em;margin:2em auto;padding:0 1em;"
          "color:#222}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
          "padding:.25em .6em;text-align:right}th{background:#eee}td:first-child,"
          "th:first-child{text-align:left}img{max-width:100%}figcaption{color:#555;"
          "font-size:.9em}code{background:#f4f4f4;padding:0 .2em}")


def fmt(value: Any, digits: int = 4) -> str:
    """A table cell: numbers with ``digits`` significant digits, None/NaN as an en dash."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:
            return "–"
        return f"{value:.{digits}g}"
    return str(value)


@dataclass
class Document:
    """Blocks of a report; :meth:`write` renders ``report.md``, ``report.html`` and
    ``figures/*.png`` into a run directory (:class:`brachium.runs.RunDirectory`)."""

    title: str
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(("heading", (level, text)))

    def paragraph(self, text: str) -> None:
        self.blocks.append(("paragraph", text))

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        self.blocks.append(("table", (list(header), [list(r) for r in rows])))

    def figure(self, name: str, fig: Figure, caption: str) -> None:
        self.blocks.append(("figure", (name, fig, caption)))

    def markdown(self) -> str:
        """The report in Markdown (figures as ``figures/<name>.png``)."""
        lines = [f"# {self.title}", ""]
        for kind, data in self.blocks:
            if kind == "heading":
                lines += ["#" * data[0] + " " + data[1], ""]
            elif kind == "paragraph":
                lines += [data, ""]
            elif kind == "table":
                header, rows = data
                lines.append("| " + " | ".join(header) + " |")
                lines.append("|" + "|".join("---" for _ in header) + "|")
                lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
                lines.append("")
            else:
                name, _, caption = data
                lines += [f"![{caption}](figures/{name}.png)", "", f"*{caption}*", ""]
        return "\n".join(lines)

    def html(self, images: Mapping[str, bytes]) -> str:
        """The report as one HTML page, the figures embedded from ``images`` (PNG bytes by
        figure name)."""
        body = [f"<h1>{html.escape(self.title)}</h1>"]
        for kind, data in self.blocks:
            if kind == "heading":
                body.append(f"<h{data[0]}>{html.escape(data[1])}</h{data[0]}>")
            elif kind == "paragraph":
                body.append(f"<p>{html.escape(data)}</p>")
            elif kind == "table":
                header, rows = data
                cells = "".join(f"<th>{html.escape(h)}</th>" for h in header)
                body.append(f"<table><tr>{cells}</tr>")
                for row in rows:
                    tds = "".join(f"<td>{html.escape(fmt(v))}</td>" for v in row)
                    body.append(f"<tr>{tds}</tr>")
                body.append("</table>")
            else:
                name, _, caption = data
                encoded = base64.b64encode(images[name]).decode("ascii")
                body.append(f'<figure><img alt="{html.escape(name)}" '
                            f'src="data:image/png;base64,{encoded}"><figcaption>'
                            f"{html.escape(caption)}</figcaption></figure>")
        return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>"
                f"{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>"
                + "\n".join(body) + "</body></html>\n")

    def write(self, run: RunDirectory) -> list[Path]:
        """Write ``figures/<name>.png``, ``report.md`` and ``report.html`` into the run
        directory ``run``, each atomically."""
        images = {data[0]: plotting.png_bytes(data[1], dpi=DPI, metadata=run.png_metadata)
                  for kind, data in self.blocks if kind == "figure"}
        written = [run.write_bytes(f"figures/{name}.png", png) for name, png in images.items()]
        written.append(run.write_bytes("report.md", self.markdown().encode()))
        written.append(run.write_bytes("report.html", self.html(images).encode()))
        return written


__all__ = ["DPI", "Document", "fmt"]
