"""The conditioning plot of ``gonioflow angles --plot``: raw, calibrated and filtered angles.

matplotlib is imported only when a plot is asked for, through :func:`gonioflow.plotting.panels`
(the Agg backend: no display needed). The title names the recording by its file name
(:func:`gonioflow.plotting.display_name`), so a long path is never cut.
"""

from __future__ import annotations

from gonioflow.angles_csv import ANGLE_NAMES
from gonioflow.ingest.transfer import nominal_gonio_deg
from gonioflow.plotting import display_name, margins_in, panels, png_bytes


def conditioning_png(rec, cal, result) -> bytes:
    """PNG bytes: per joint, the nominal-degree raw signal, the calibrated and the filtered one.

    Parameters
    ----------
    rec : Recording
        The recording.
    cal : Calibration
        Its calibration (gives each joint's channel).
    result : Conditioned
        What :func:`gonioflow.filters.conditioning.angles_frame` returned.

    Examples
    --------
    >>> from gonioflow.synth import synth_calibration, synth_exercise
    >>> from gonioflow.calibrate import calibrate_recording, parse_protocol
    >>> from gonioflow.filters.conditioning import angles_frame
    >>> c = synth_calibration(seed=3)
    >>> cal = calibrate_recording(c.recording, parse_protocol(c.protocol_toml, source="p"))
    >>> ex = synth_exercise("heel_slide", seed=3, repetitions=1)
    >>> conditioning_png(ex.recording, cal, angles_frame(ex.recording, cal))[:4]
    b'\\x89PNG'
    """
    dev = rec.devices[0]
    names = [name for name in ANGLE_NAMES if name in result.frame.columns]  # joints calibrated
    fig, axes = panels(len(names), 1, figsize=(10, 8), sharex=True, squeeze=False,
                       reuse="conditioning")  # made once per process (plotting.panels)
    for k, (ax, name) in enumerate(zip(axes[:, 0], names, strict=True)):
        jc = cal.joints[name.split("_")[0]]
        ch = dev.channels[dev.channel(jc.channel)]
        raw = dev.samples[:, dev.channel(jc.channel)]
        if ch.units == "counts":
            raw = nominal_gonio_deg(raw, resolution_bits=ch.resolution_bits or 16)
        ax.plot(result.time_s, raw, color="0.75", lw=0.8, label=f"raw {jc.channel} (nominal)")
        ax.plot(result.time_s, result.calibrated_deg[:, k], color="tab:blue", lw=0.8,
                label="calibrated")
        ax.plot(result.frame["time_s"], result.frame[name], color="tab:red", lw=1.2,
                label=f"filtered, {result.report['rate_hz']:g} Hz")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time_s")
    filt = result.report["filter"]
    fig.suptitle(f"{display_name(rec.source)}: {filt['order']}th-order Butterworth, "
                 f"{filt['cutoff_hz']:g} Hz, zero-phase")
    margins_in(fig, left=0.9, right=0.15, top=0.45, bottom=0.55, hspace=0.12)
    return png_bytes(fig, dpi=100)
