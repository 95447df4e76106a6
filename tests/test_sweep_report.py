"""Sweep heat maps (valid PNGs) and the sweep page (well-formed, self-contained, escaped)."""

from __future__ import annotations

import base64
import io
import subprocess
import sys
from html.parser import HTMLParser

import matplotlib.image
import pytest
from test_sweep_summary import case, frame, grid_table, stop_table

from gonioflow import __version__
from gonioflow.studies.report import (
    ise_heatmap_png,
    report_html,
    sweep_pngs,
    torque_heatmap_png,
)
from gonioflow.studies.summary import summarize_sweep

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
VOID = {"meta", "img", "br", "hr", "link", "input", "col", "area", "base", "wbr", "source"}


def decode(png: bytes):
    assert png[:8] == PNG_SIGNATURE
    image = matplotlib.image.imread(io.BytesIO(png), format="png")
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    return image


def test_torque_heatmap_is_a_valid_png():
    image = decode(torque_heatmap_png(grid_table(), "heel_slide"))
    # three panels side by side: wider than tall
    assert image.shape[1] > 2 * image.shape[0]


def test_ise_heatmaps_each_and_worst():
    t = stop_table()  # stopped and failed cases, NaN cells
    each, worst = ise_heatmap_png(t, "a"), ise_heatmap_png(t, "a", joints="worst")
    assert decode(each).shape[1] > decode(worst).shape[1]
    with pytest.raises(ValueError, match="joints"):
        ise_heatmap_png(t, "a", joints="knee")


def test_heatmap_of_a_single_cell_and_log_scale():
    decode(torque_heatmap_png(frame([case(0, "a", 1.7, 70)]), "a"))
    rows = [case(k, "a", h, 70.0, ise=(10.0 ** k, 1.0, 1.0)) for k, h in enumerate((1.5, 1.6,
                                                                                 1.7, 1.8))]
    decode(ise_heatmap_png(frame(rows), "a"))  # spans 1000x: log colour scale


def test_heatmaps_of_an_exercise_whose_cases_all_failed():
    t = frame([case(0, "a", 1.6, 60, status="failed", failure="x"),
               case(1, "a", 1.7, 60, status="failed", failure="x")])
    for png in sweep_pngs(t).values():
        decode(png)


def test_sweep_pngs_names():
    pngs = sweep_pngs(grid_table())
    assert list(pngs) == ["heel_slide_torque_pct_of_limit", "heel_slide_normalized_ise",
                          "leg_press_torque_pct_of_limit", "leg_press_normalized_ise"]
    for png in pngs.values():
        decode(png)


class Checker(HTMLParser):
    """Balanced tags, and every reference to something outside the page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors, self.refs, self.imgs, self.tags = [], [], [], [], []
        self.text = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        attrs = dict(attrs)
        for key in ("src", "href", "srcset", "action", "data"):
            if key in attrs:
                self.refs.append(attrs[key])
        if tag == "img":
            self.imgs.append(attrs)
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
            return
        self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parse(page: str) -> Checker:
    checker = Checker()
    checker.feed(page)
    checker.close()
    assert checker.errors == []
    assert checker.stack == []
    return checker


def test_report_is_well_formed_and_self_contained():
    table = grid_table()
    summary = summarize_sweep(table, path_tolerance_deg=10.0)
    pngs = sweep_pngs(table, exercises=["heel_slide"])
    page = report_html(summary, table, pngs,
                       provenance={"inputs": {"table": "sweep.parquet", "sha256": "ab12"},
                                   "settings": {"max_saturated_s": 0.2}})
    c = parse(page)
    assert page.startswith("<!DOCTYPE html>")
    assert "script" not in c.tags and "link" not in c.tags and "iframe" not in c.tags
    assert all(ref.startswith("data:image/png;base64,") for ref in c.refs)
    assert "http:" not in page and "https:" not in page and "url(" not in page
    # each image embedded, bytes intact
    assert len(c.imgs) == len(pngs)
    for img, (name, png) in zip(c.imgs, pngs.items(), strict=True):
        assert img["alt"] == name
        assert base64.b64decode(img["src"].split(",", 1)[1]) == png
    text = "".join(c.text)
    # the verdict first, before any table
    assert page.index(summary["verdict"]) < page.index("<table")
    assert summary["verdict_beyond_design_range"] in text
    # provenance: inputs, settings, version, axes, with human labels and units
    assert "sweep.parquet" in text and "<td>Max saturated (s)</td><td>0.2</td>" in page
    assert __version__ in text and f"<td>gonioflow version</td><td>{__version__}</td>" in page
    assert "<td>Kp (1/s²)</td><td>150</td>" in page and "_per_s2" not in text
    # each table reads as cards on a phone: every cell labelled with its heading (and group)
    assert '<th colspan="3">Motor saturated</th>' in page
    assert '<td data-label="Motor saturated knee">' in page
    assert '<td data-label="Worst case height (m)">' in page
    assert "1.44, 1.5, 1.6, 1.7, 1.8, 1.85, 1.9" in text
    # shares and worst cases
    assert "21\u00a0(70\u00a0%)" in text  # one line: no-break spaces
    assert "157.2" in text


def test_report_escapes_all_text_and_lists_stopped_and_failed():
    rows = stop_table().to_dict("records")
    for r in rows:
        r["exercise"] = "<b>a&b</b>"
    rows[3]["failure"] = "<script>alert(1)</script>"
    table = frame(rows)
    summary = summarize_sweep(table, path_tolerance_deg=10.0)
    page = report_html(summary, table, {"x<y>": torque_heatmap_png(table, "<b>a&b</b>")},
                       provenance={"inputs <&>": {"file": 'a"b<c>.csv'}})
    c = parse(page)
    assert "<script" not in page and "<b>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;b&gt;a&amp;b&lt;/b&gt;" in page
    assert "Inputs &lt;&amp;&gt;" in page and "a&quot;b&lt;c&gt;.csv" in page
    assert "x&lt;y&gt;" in page
    assert "b" not in c.tags
    text = "".join(c.text)
    assert "Stopped and failed cases (5)" in text
    assert "<script>alert(1)</script>" in text  # shown as text, not markup
    assert 'class="banner unsafe" id="verdict"' in page


def test_report_safe_verdict_class():
    table = frame([case(0, "a", 1.6, 60), case(1, "a", 1.7, 80)])
    summary = summarize_sweep(table, path_tolerance_deg=10.0)
    page = report_html(summary, table, {}, provenance={})
    parse(page)
    assert 'class="banner safe" id="verdict"' in page and "<p>none</p>" in page


def test_import_is_fast_no_matplotlib_or_pandas():
    code = ("import sys, gonioflow.studies.report, gonioflow.studies.summary; "
            "print('matplotlib' in sys.modules, 'pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]
