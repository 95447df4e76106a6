"""The conditioning plot of `gonioflow angles --plot`: a PNG, titled by the file's name."""

from __future__ import annotations

import dataclasses

from gonioflow import plot_angles, plotting
from gonioflow.calibrate import calibrate_recording, parse_protocol
from gonioflow.filters.conditioning import angles_frame
from gonioflow.synth import synth_calibration, synth_exercise


def test_the_title_names_the_file_not_a_cut_path(monkeypatch):
    c = synth_calibration(seed=3)
    cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
    ex = synth_exercise("heel_slide", seed=3, repetitions=1)
    long_dir = "/srv/lab/" + "/".join(["a_rather_long_folder_name"] * 8)
    rec = dataclasses.replace(ex.recording, source=f"{long_dir}/06_heel_slide.txt")
    titles = []

    def keep_title(fig, **kw):  # the real png_bytes, after reading the figure's title
        titles.append(fig._suptitle.get_text())
        return plotting.png_bytes(fig, **kw)

    monkeypatch.setattr(plot_angles, "png_bytes", keep_title)
    png = plot_angles.conditioning_png(rec, cal, angles_frame(rec, cal))
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(titles) == 1 and titles[0].startswith("06_heel_slide.txt: ")
    assert "a_rather_long_folder_name" not in titles[0]
    assert "Butterworth" in titles[0]


def test_a_plot_on_the_reused_figure_equals_one_on_a_new_figure(monkeypatch):
    c = synth_calibration(seed=3)
    cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
    heel = synth_exercise("heel_slide", seed=3, repetitions=1).recording
    press = synth_exercise("unilateral_leg_press", seed=3, repetitions=2).recording
    monkeypatch.setattr(plotting, "_REUSED", {})  # the first plot on a new figure
    first = plot_angles.conditioning_png(heel, cal, angles_frame(heel, cal))
    other = plot_angles.conditioning_png(press, cal, angles_frame(press, cal))
    assert other != first
    assert plot_angles.conditioning_png(heel, cal, angles_frame(heel, cal)) == first
