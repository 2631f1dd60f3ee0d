"""A small self-contained HTML report: headings, paragraphs, tables and PNG figures.

Figures are written by matplotlib (Agg) next to the HTML file and referenced relatively,
so the report folder can be copied or attached as a whole.
"""
from __future__ import annotations

import html
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable, Sequence

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
h1 { border-bottom: 2px solid #446; } h2 { color: #335; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; }
td, th { border: 1px solid #bbb; padding: 3px 8px; text-align: right; }
th { background: #eef; } td.l, th.l { text-align: left; }
figure { display: inline-block; margin: 0.5em; } figcaption { font-size: 90%; color: #555; }
img { max-width: 520px; border: 1px solid #ddd; }
pre { background: #f6f6f6; padding: 0.6em; }
"""


@dataclass
class Report:
    """Collects sections in order and writes ``index.html`` into ``folder``."""

    folder: str
    title: str
    parts: list = field(default_factory=list)

    def __post_init__(self):
        os.makedirs(self.folder, exist_ok=True)

    def heading(self, text: str) -> None:
        self.parts.append(f"<h2>{html.escape(text)}</h2>")

    def paragraph(self, text: str) -> None:
        self.parts.append(f"<p>{html.escape(text)}</p>")

    def preformatted(self, text: str) -> None:
        self.parts.append(f"<pre>{html.escape(text)}</pre>")

    def table(self, header: Sequence[object], rows: Iterable[Sequence[object]]) -> None:
        """A table; cells are formatted with ``str`` (format numbers before passing them)."""
        def cell(tag: str, v: object, i: int) -> str:
            cls = ' class="l"' if i == 0 else ""
            return f"<{tag}{cls}>{html.escape(str(v))}</{tag}>"
        head = "".join(cell("th", h, i) for i, h in enumerate(header))
        body = "".join("<tr>" + "".join(cell("td", v, i) for i, v in enumerate(r)) + "</tr>" for r in rows)
        self.parts.append(f"<table><tr>{head}</tr>{body}</table>")

    def figure(self, fig: Figure, name: str, caption: str = "") -> str:
        """Save a matplotlib figure as ``name``.png in the folder and show it; returns the path."""
        path = os.path.join(self.folder, f"{name}.png")
        fig.savefig(path, dpi=110, bbox_inches="tight")
        import matplotlib.pyplot as plt

        plt.close(fig)
        self.image(name, caption)
        return path

    def image(self, name: str, caption: str = "") -> None:
        """Show ``name``.png already written into the folder."""
        self.parts.append(f'<figure><img src="{html.escape(name)}.png" alt="{html.escape(caption)}">'
                          f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def write(self) -> str:
        """Write ``index.html``; returns its path."""
        path = os.path.join(self.folder, "index.html")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>"
                     f"<style>{_STYLE}</style></head><body><h1>{html.escape(self.title)}</h1>")
            fh.write("\n".join(self.parts))
            fh.write("</body></html>\n")
        return path
