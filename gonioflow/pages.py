"""The one HTML helper for every page gonioflow writes: one stylesheet, one escape, one table.

Pages are self-contained (images embedded as ``data:`` URIs, the stylesheet inline), so that a
report can be mailed or archived as one file. The stylesheet is readable from a phone's width to
1280 px and more without horizontal scrolling, and prints on A4 without cutting a plot.

Examples
--------
>>> body = [heading("Scores"), table(["joint", "ISE (deg²)"], [["knee", 1.23456]])]
>>> html = page("a <replay>", body)
>>> html.startswith("<!DOCTYPE html>"), "<title>a &lt;replay&gt;</title>" in html
(True, True)
>>> "<td>1.235</td>" in html
True
"""

from __future__ import annotations

import base64
import html as _html
from collections.abc import Collection, Iterable, Sequence

__all__ = ["STYLESHEET", "Markup", "banner", "cell", "details", "escape", "figure", "flatten",
           "fmt", "heading", "label", "link", "page", "raw", "table"]

#: The stylesheet of every page (screen and print).
STYLESHEET = """
*,*::before,*::after{box-sizing:border-box}
body{font-family:system-ui,sans-serif;max-width:72em;margin:.5em auto 1em;padding:0 1em;
 line-height:1.4;color:#222}
h1{font-size:1.35em;margin:.3em 0}h2{font-size:1.2em;margin:1.2em 0 .4em}
h3{font-size:1em}
p,li,td,th,figcaption,summary{overflow-wrap:break-word}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;margin:.5em 0;font-size:90%}
caption{text-align:left;font-size:90%;color:#555;caption-side:top;padding:.2em 0}
th,td{border:1px solid #bbb;padding:2px 6px;text-align:right;vertical-align:top}
th:first-child,td:first-child{text-align:left}
thead tr+tr th:first-child:not(.text){text-align:right}th[colspan]{text-align:center}
th{background:#f3f3f3}
td.text,th.text{text-align:left}
img{max-width:100%;height:auto}
figure{margin:.8em 0}figcaption{font-size:85%;color:#555}
.banner,.verdict,.beyond{padding:.5em .8em;border-radius:4px;margin:.5em 0}
.banner>p:first-child,.verdict{font-weight:bold;margin:.1em 0}
.banner ul{margin:.2em 0;padding-left:1.4em}.banner li{font-weight:normal}
.banner .advice{font-weight:normal;margin:.3em 0 0}
.safe,.ok,.completed{background:#dfd;border:1px solid #8c8}
.unsafe,.stop,.stopped,.not_safe{background:#fdd;border:1px solid #c88}
.aborted{background:#fed;border:1px solid #d96}
.note,.beyond,.not-replayed{background:#eee;border:1px solid #ccc}
.paper{color:#666;font-size:90%}
.status{display:inline-block;padding:0 .4em;border-radius:3px;font-weight:bold;margin:.1em 0}
.thumb img{width:16em;max-width:100%;display:block}
ul.links{margin:0;padding-left:1.1em}
p.files{font-size:85%;margin:.2em 0}
table.index td,table.index th{text-align:left}table.index td:nth-child(2){width:17em}
table.index td:nth-child(3){min-width:12em}table.index td:nth-child(4){min-width:14em}
details{margin:.5em 0}summary{cursor:pointer;font-weight:bold}
code{font-size:90%}
@media (max-width:40em){
 body{padding:0 .5em}
}
@media (max-width:40em),print{
 table.cards,table.cards tbody,table.cards tr,table.cards td,table.cards th,
 table.cards caption{display:block;width:100%}
 table.cards thead{display:none}
 table.cards tr{border:1px solid #bbb;margin:.6em 0;padding:.3em}
 table.cards td,table.cards th{border:none;text-align:left}
 table.cards td[data-label]::before{content:attr(data-label) ": ";font-weight:bold}
 table.index td:nth-child(n){width:auto;min-width:0}
}
@media print{
 body{max-width:none;margin:0;padding:0;font-size:10pt}
 figure,img,table,tr,.banner{break-inside:avoid;page-break-inside:avoid}
 img{max-height:24cm;max-width:100%}
 .scroll{overflow:visible}
 table{font-size:8pt;max-width:100%}th,td{padding:1px 3px;overflow-wrap:anywhere}
 details{display:block}details>*{display:block}
 details::details-content{display:block;content-visibility:visible}
 a{color:inherit;text-decoration:none}
}
@page{size:A4;margin:1.5cm}
"""


def escape(text: object) -> str:
    """HTML-escape ``str(text)`` (quotes too).

    Examples
    --------
    >>> escape('a<b & "c"')
    'a&lt;b &amp; &quot;c&quot;'
    """
    return _html.escape(str(text), quote=True)


def fmt(value: object) -> str:
    """A value as table text: ``-`` for None, yes/no for booleans, 4 significant digits.

    Examples
    --------
    >>> [fmt(v) for v in (None, True, 3, 0.000123456, "x")]
    ['-', 'yes', '3', '0.0001235', 'x']
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


class Markup(str):
    """Text that is already HTML: :func:`table` and :func:`cell` put it in as it is.

    Make it with :func:`raw` (from parts escaped by :func:`escape` or built by this module).
    """

    __slots__ = ()


def raw(html_text: str) -> Markup:
    """Mark HTML built here (links, images, lists) as safe to put in a table cell unescaped.

    Examples
    --------
    >>> table(["file"], [[raw(link("a.csv", "a<b"))]])
    '<div class="scroll"><table><thead><tr><th>file</th></tr></thead><tbody><tr><td><a href="a.csv">a&lt;b</a></td></tr></tbody></table></div>'
    """  # noqa: E501
    return Markup(html_text)


def cell(value: object) -> str:
    """A value as cell HTML: :class:`Markup` as it is, anything else formatted and escaped.

    Examples
    --------
    >>> cell(0.000123456), cell("<b>"), cell(raw("<b>x</b>"))
    ('0.0001235', '&lt;b&gt;', '<b>x</b>')
    """
    if isinstance(value, Markup):
        return str(value)
    return escape(fmt(value))


def table(header: Sequence[object], rows: Iterable[Sequence[object]], *,
          caption: str | None = None, css: str | None = None,
          row_css: Sequence[str | None] | None = None, labels: bool = False,
          groups: Sequence[tuple[object, int]] | None = None,
          text_columns: Collection[int] = ()) -> str:
    """An HTML table (in a horizontally scrollable box); every cell formatted and escaped.

    Parameters
    ----------
    header : sequence
        Column headings (escaped; :class:`Markup` as it is).
    rows : iterable of sequences
        Cells: formatted by :func:`fmt` and escaped, :class:`Markup` put in as it is.
    caption : str, optional
        The table's ``<caption>`` (escaped).
    css : str, optional
        The table's class (``cards``: one card per row on a phone's width, see the stylesheet).
    row_css : sequence of str or None, optional
        A class per row.
    labels : bool
        Give every cell its column's heading as ``data-label`` (what a card shows); under a
        group, the group's heading and the column's.
    groups : sequence of (heading, span), optional
        A first heading row over the columns: each group spans ``span`` columns, in order,
        the spans adding up to the columns; a group whose heading is empty leaves its
        columns' headings on both rows. With ``labels``, a group's heading starts its
        columns' labels (not a :class:`Markup` heading's: it is HTML, not a label).
    text_columns : collection of int, optional
        Columns (0-based) of words, aligned left (class ``text``); numbers align right.

    Examples
    --------
    >>> table(["a"], [[1.0], [None]])
    '<div class="scroll"><table><thead><tr><th>a</th></tr></thead><tbody><tr><td>1</td></tr><tr><td>-</td></tr></tbody></table></div>'
    >>> "<caption>c</caption>" in table(["a"], [[1]], caption="c", css="cards")
    True
    >>> grouped = table(["n", "min", "max"], [[1, 2, 3]], groups=[("", 1), ("Knee", 2)],
    ...                 labels=True)
    >>> grouped[grouped.index("<thead>"):grouped.index("</thead>") + 8]
    '<thead><tr><th rowspan="2">n</th><th colspan="2">Knee</th></tr><tr><th>min</th><th>max</th></tr></thead>'
    >>> '<td data-label="Knee max">3</td>' in grouped
    True
    >>> '<tbody><tr><td class="text">knee</td><td>3</td>' in table(
    ...     ["joint", "deg"], [["knee", 3]], text_columns={0})
    True
    """  # noqa: E501
    names = [cell(h) if not isinstance(h, Markup) else "" for h in header]
    if groups is not None and all(heading == "" for heading, _ in groups):
        _grouped_head(header, groups, names, text_columns)  # (checks the spans)
        groups = None  # no heading over any column: one heading row
    if groups is None:
        head = "<tr>" + "".join(f"<th{_text(k, text_columns)}>{cell(h)}</th>"
                                for k, h in enumerate(header)) + "</tr>"
    else:
        head = _grouped_head(header, groups, names, text_columns)
    body = []
    for i, row in enumerate(rows):
        rc = row_css[i] if row_css is not None and i < len(row_css) else None
        tds = "".join(
            "<td" + _text(k, text_columns)
            + (f' data-label="{names[k]}"' if labels and k < len(names) and names[k] else "")
            + ">" + cell(c) + "</td>" for k, c in enumerate(row))
        body.append((f'<tr class="{escape(rc)}">' if rc else "<tr>") + tds + "</tr>")
    cap = f"<caption>{escape(caption)}</caption>" if caption else ""
    cls = f' class="{escape(css)}"' if css else ""
    return (f'<div class="scroll"><table{cls}>{cap}<thead>{head}</thead><tbody>'
            f"{''.join(body)}</tbody></table></div>")


def _text(column: int, text_columns: Collection[int]) -> str:
    return ' class="text"' if column in text_columns else ""


def _grouped_head(header: Sequence[object], groups: Sequence[tuple[object, int]],
                  names: list[str], text_columns: Collection[int]) -> str:
    """The two heading rows of :func:`table` with ``groups``; prefixes ``names`` in place."""
    spans = [span for _, span in groups]
    if any(not isinstance(n, int) or n < 1 for n in spans) or sum(spans) != len(header):
        raise ValueError(f"groups span {sum(spans)} columns, the table has {len(header)}")
    top, below, k = [], [], 0
    for heading, span in groups:
        if heading == "":
            top += [f'<th rowspan="2"{_text(j, text_columns)}>{cell(header[j])}</th>'
                    for j in range(k, k + span)]
        else:
            top.append(f'<th colspan="{span}">{cell(heading)}</th>')
            below += [f"<th{_text(j, text_columns)}>{cell(header[j])}</th>"
                      for j in range(k, k + span)]
            if not isinstance(heading, Markup):
                for j in range(k, k + span):
                    names[j] = f"{cell(heading)} {names[j]}" if names[j] else ""
        k += span
    return f"<tr>{''.join(top)}</tr><tr>{''.join(below)}</tr>"


def link(href: str, text: object) -> str:
    """An ``<a>`` to ``href`` (a relative file name, say), both escaped.

    Examples
    --------
    >>> link("a b.html", "report <1>")
    '<a href="a b.html">report &lt;1&gt;</a>'
    """
    return f'<a href="{escape(href)}">{escape(text)}</a>'


#: Units of a key's suffix, for :func:`label` (longest first).
UNIT_SUFFIXES = (
    ("_deg2_s", "deg² s"), ("_deg2", "deg²"), ("_deg_s", "deg s"), ("_rad_s2", "rad/s²"),
    ("_rad_s", "rad/s"), ("_per_s2", "1/s²"), ("_per_s", "1/s"), ("_dps2", "deg/s²"),
    ("_dps", "deg/s"), ("_kg_m2", "kg m²"), ("_deg", "deg"), ("_rad", "rad"), ("_nm", "N m"),
    ("_hz", "Hz"), ("_kg", "kg"), ("_ms", "ms"), ("_us", "µs"), ("_m", "m"), ("_s", "s"),
    ("_pct", "%"),
)


#: Labels of settings and provenance keys that the words and the unit would not give.
KEY_LABELS = {
    "model_mass_error": "Model mass error (fraction)", "rom_k_sd": "ROM tightened by (SD)",
    "gonioflow_version": "gonioflow version", "kp": "Kp (1/s²)", "g_m_s2": "g (m/s²)",
    "kfr_nms_per_rad": "Kfr (N m s/rad)",
}


def label(key: str, labels: dict[str, str] | None = None) -> str:
    """A human label for a snake_case key: from ``labels``, :data:`KEY_LABELS`, or its words.

    ``labels`` first, then :data:`KEY_LABELS`, else the key's words and the unit of its suffix
    (:data:`UNIT_SUFFIXES`); a dotted key is labelled by its parts joined with ``›``.

    Examples
    --------
    >>> label("normalized_ise_deg2"), label("backrest_deg"), label("plant.height_m")
    ('Normalized ISE (deg²)', 'Backrest (deg)', 'Plant › Height (m)')
    >>> label("kp_per_s2"), label("kp_per_s2", {"kp_per_s2": "Kp"})
    ('Kp (1/s²)', 'Kp')
    """
    if labels and key in labels:
        return labels[key]
    if key in KEY_LABELS:
        return KEY_LABELS[key]
    if "." in key:
        return " › ".join(label(part, labels) for part in key.split("."))
    for suffix, unit in UNIT_SUFFIXES:
        if key.endswith(suffix) and len(key) > len(suffix):
            return f"{_words(key[:-len(suffix)])} ({unit})"
    return _words(key)


#: Words of a key written as their abbreviation in a label.
ABBREVIATIONS = {"rom": "ROM", "ise": "ISE", "iae": "IAE", "rms": "RMS", "tcp": "TCP",
                 "sha256": "SHA-256", "csv": "CSV", "id": "ID"}


def _words(key: str) -> str:
    words = [ABBREVIATIONS.get(w, w) for w in key.replace("_", " ").split()]
    text = " ".join(words)
    return text[:1].upper() + text[1:]


def flatten(value: object, prefix: str = "") -> list[tuple[str, object]]:
    """Nested dicts as ``(dotted.key, value)`` rows; lists of values joined with commas.

    A list holding dicts or lists gives a row per value, its items numbered from 1.

    Examples
    --------
    >>> flatten({"a": {"b": 1, "c": [1, 2.5]}})
    [('a.b', 1), ('a.c', '1, 2.5')]
    >>> flatten({"files": [{"name": "a.csv"}, {"name": "b.csv"}]})
    [('files.1.name', 'a.csv'), ('files.2.name', 'b.csv')]
    """
    if isinstance(value, dict):
        out: list[tuple[str, object]] = []
        for k, v in value.items():
            out += flatten(v, f"{prefix}.{k}" if prefix else str(k))
        return out
    if isinstance(value, list):
        if any(isinstance(v, dict | list) for v in value):
            return [row for i, v in enumerate(value, start=1)
                    for row in flatten(v, f"{prefix}.{i}" if prefix else str(i))]
        return [(prefix, ", ".join(fmt(v) for v in value))]
    return [(prefix, value)]


def heading(text: str, level: int = 2) -> str:
    """An escaped heading ``<hN>``.

    Examples
    --------
    >>> heading("a & b", 3)
    '<h3>a &amp; b</h3>'
    """
    return f"<h{level}>{escape(text)}</h{level}>"


def figure(name: str, png: bytes, *, caption: str | None = None) -> str:
    """A PNG embedded as a ``data:`` URI in a ``<figure>``, its caption escaped.

    Examples
    --------
    >>> figure("a<b", b"\\x89PNG")
    '<figure><img alt="a&lt;b" src="data:image/png;base64,iVBORw=="><figcaption>a&lt;b</figcaption></figure>'
    """  # noqa: E501
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    text = escape(caption if caption is not None else name)
    return f'<figure><img alt="{escape(name)}" src="{uri}"><figcaption>{text}</figcaption>' \
           "</figure>"


def banner(kind: str, text: str, items: Iterable[str] = (), *,
           advice: Iterable[str] = ()) -> str:
    """A verdict banner: ``kind`` is a style class (``safe``, ``unsafe``, ``aborted``, ``note``).

    ``items`` are the reasons (a list under the verdict), ``advice`` what to do about them.

    Examples
    --------
    >>> banner("unsafe", "NOT safe", ["knee lags"])
    '<div class="banner unsafe" id="verdict"><p>NOT safe</p><ul><li>knee lags</li></ul></div>'
    >>> "What to do:</p><ul><li>slow down</li></ul>" in banner("unsafe", "NOT safe",
    ...                                                     advice=["slow down"])
    True
    """
    li = "".join(f"<li>{escape(i)}</li>" for i in items)
    lst = f"<ul>{li}</ul>" if li else ""
    tips = "".join(f"<li>{escape(i)}</li>" for i in advice)
    if tips:
        lst += f'<p class="advice">What to do:</p><ul>{tips}</ul>'
    return f'<div class="banner {escape(kind)}" id="verdict"><p>{escape(text)}</p>{lst}</div>'


def details(summary: str, parts: Iterable[str]) -> str:
    """A folded ``<details>`` section (HTML parts inside, already escaped).

    Examples
    --------
    >>> details("Settings", ["<p>x</p>"])
    '<details><summary>Settings</summary><p>x</p></details>'
    """
    return f"<details><summary>{escape(summary)}</summary>{''.join(parts)}</details>"


def page(title: str, body: Iterable[str], *, lang: str = "en", lead: Iterable[str] = ()) -> str:
    """A whole self-contained page: the title as ``<title>`` and ``<h1>``, then the body parts.

    ``lead`` parts (a verdict :func:`banner`) come first, above the ``<h1>``. No script: the
    print stylesheet shows a closed ``<details>``'s content (``::details-content``).

    Examples
    --------
    >>> p = page("T", ["<p>x</p>"])
    >>> "<h1>T</h1>" in p and p.rstrip().endswith("</html>")
    True
    """
    parts = ["<!DOCTYPE html>", f'<html lang="{escape(lang)}">', "<head>",
             '<meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{escape(title)}</title>", f"<style>{STYLESHEET}</style>", "</head>",
             "<body>", *lead, f"<h1>{escape(title)}</h1>", *body, "</body>", "</html>"]
    return "\n".join(parts) + "\n"
