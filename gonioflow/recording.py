"""The ``Recording``: what a recorder wrote, in raw form, whatever the file format.

A :class:`Recording` holds one or more :class:`Device` objects (one per acquisition device in the
file, in the file's ``position`` order). A device holds its analog channels' raw integer samples
(ADC counts) or, for recorders that export engineering units, floating-point values; its sequence
counter (nSeq) as written; its digital lines (DI, or BITalino's I1/I2/O1/O2); and the sample index
that follows nSeq, so that dropped samples stay gaps in time instead of being invented.

Nothing here reads files; the readers in :mod:`gonioflow.ingest` build these objects.

Examples
--------
>>> import numpy as np
>>> ch = Channel(number=1, label="knee_fe", sensor="GONIO", resolution_bits=16)
>>> dev = Device(name="00:07:80:00:00:01", family="biosignalsplux", sampling_rate_hz=1000.0,
...              channels=[ch], samples=np.array([[32768], [32770], [32771]]),
...              sample_index=np.array([0, 1, 3]))
>>> dev.time_s.tolist()
[0.0, 0.001, 0.003]
>>> [(g.after_row, g.dropped) for g in dev.gaps]
[(1, 1)]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pandas is imported lazily: the CLI starts faster without it
    import pandas as pd


@dataclass(frozen=True)
class Channel:
    """One analog channel of a device.

    Parameters
    ----------
    number : int
        Hardware channel number, 1-based as OpenSignals writes it (may be non-contiguous).
    label : str
        The user-editable label (the column name in OpenSignals text files).
    sensor : str
        Sensor name, whole, as written ("GONIO", "ECG", "RAW", "cACC", ...).
    resolution_bits : int or None
        ADC resolution; None for channels already in engineering units.
    units : str
        "counts" for raw ADC values, else the engineering unit written by the recorder.
    sampling_rate_hz : float or None
        The channel's own rate when the recorder says it differs from the device's, else None.
    special : dict
        The recorder's ``special`` settings for the channel, as written.
    """

    number: int
    label: str
    sensor: str
    resolution_bits: int | None
    units: str = "counts"
    sampling_rate_hz: float | None = None
    special: dict[str, Any] = field(default_factory=dict)

    @property
    def adc_max(self) -> int | None:
        """Largest value the ADC can write (``2**resolution_bits - 1``), or None."""
        return None if self.resolution_bits is None else (1 << self.resolution_bits) - 1


@dataclass(frozen=True)
class Gap:
    """Samples a device dropped: nSeq jumped by more than one between two rows.

    Parameters
    ----------
    device : str
        Device name.
    after_row : int
        Row index (0-based, into the device's arrays) of the last sample before the gap.
    time_s : float
        Time of that sample.
    dropped : int
        Number of samples missing.
    """

    device: str
    after_row: int
    time_s: float
    dropped: int


@dataclass(frozen=True)
class Event:
    """A marked instant: a rising edge on a digital input or an annotation.

    Parameters
    ----------
    time_s : float
        Time from the start of the recording.
    device : str
        Device the event belongs to.
    source : str
        "DI", "I1", "I2" (digital inputs) or "annotation" (the EventsAnnotation sidecar).
    row : int or None
        Row index into the device's arrays, where the event falls on a sample.
    label : str
        Annotation id or channel, where the source gives one.
    end_s : float or None
        End time, for annotations that span an interval.
    """

    time_s: float
    device: str
    source: str
    row: int | None = None
    label: str = ""
    end_s: float | None = None


@dataclass
class Device:
    """One acquisition device and its samples.

    Parameters
    ----------
    name : str
        Device name as the file keys it (usually a MAC address).
    family : str
        Device family as written ("biosignalsplux", "channeller", "bitalino_rev", ...).
    sampling_rate_hz : float
        Sampling rate of the device (of its rows).
    channels : list of Channel
        Analog channels, in column order.
    samples : ndarray, shape (n_rows, n_channels)
        Raw values: int64 ADC counts, or float64 engineering units.
    sample_index : ndarray of int64, shape (n_rows,)
        Sample number of each row since the first row, following nSeq (gaps skip numbers).
    nseq : ndarray of int64 or None
        The sequence counter as written, if the format has one.
    nseq_bits : int or None
        Width of the counter where it wraps (4 on BITalino, 16 on biosignalsplux HDF5).
    digital : dict of str to ndarray
        Digital lines ("DI", or "I1", "I2", "O1", "O2"), each of shape (n_rows,).
    position : int
        The device's order in the file.
    metadata : dict
        Everything else the header says about the device, as written.
    """

    name: str
    family: str
    sampling_rate_hz: float
    channels: list[Channel]
    samples: np.ndarray
    sample_index: np.ndarray
    nseq: np.ndarray | None = None
    nseq_bits: int | None = None
    digital: dict[str, np.ndarray] = field(default_factory=dict)
    position: int = 0
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        """Number of samples (rows) the device has."""
        return int(self.samples.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        """Time of each row in seconds from the device's first sample (gaps stay gaps)."""
        return self.sample_index / float(self.sampling_rate_hz)

    @property
    def duration_s(self) -> float:
        """Time spanned from the first sample to one period after the last."""
        if self.n_rows == 0:
            return 0.0
        return float(self.sample_index[-1] + 1) / float(self.sampling_rate_hz)

    @property
    def gaps(self) -> list[Gap]:
        """Dropped-sample gaps, in order."""
        steps = np.diff(self.sample_index)
        where = np.flatnonzero(steps > 1)
        t = self.time_s
        return [
            Gap(self.name, int(i), float(t[i]), int(steps[i] - 1)) for i in where
        ]

    @property
    def dropped_samples(self) -> int:
        """Total number of samples missing in gaps."""
        if self.n_rows == 0:
            return 0
        return int(self.sample_index[-1] + 1 - self.n_rows)

    def channel(self, label: str) -> int:
        """Column index of the channel with this label.

        Raises
        ------
        KeyError
            If no channel has that label.
        """
        for i, ch in enumerate(self.channels):
            if ch.label == label:
                return i
        raise KeyError(f"device {self.name} has no channel labelled {label!r}")


@dataclass
class Recording:
    """A recording: its devices, events and file-level metadata.

    Parameters
    ----------
    devices : list of Device
        The devices, in the file's position order.
    format : str
        "opensignals-txt", "opensignals-h5", "edf+" or "datalog-txt".
    source : str
        Path (or name) the recording was read from.
    date, time : str or None
        Date and time of the recording as the file writes them (not normalised).
    events : list of Event
        Rising edges on digital inputs and annotations, in time order.
    rescaled : bool
        True when the values are not the ADC's own (an EDF export rescales them).
    notes : list of str
        Things the reader wants a user to know (rows dropped, rescaling, lower-rate channels).
    header : dict
        The file's header as parsed (the JSON header of OpenSignals files, for instance).
    sha256 : str or None
        SHA-256 of the file's bytes (set by :func:`gonioflow.ingest.read_recording`), provenance.
    """

    devices: list[Device]
    format: str
    source: str
    date: str | None = None
    time: str | None = None
    events: list[Event] = field(default_factory=list)
    rescaled: bool = False
    notes: list[str] = field(default_factory=list)
    header: dict[str, Any] = field(default_factory=dict)
    sha256: str | None = None

    def device(self, name: str) -> Device:
        """The device with this name.

        Raises
        ------
        KeyError
            If the recording has no such device.
        """
        for dev in self.devices:
            if dev.name == name:
                return dev
        raise KeyError(f"no device {name!r}; devices: {', '.join(d.name for d in self.devices)}")

    @property
    def gaps(self) -> list[Gap]:
        """Every device's gaps, device by device."""
        return [g for dev in self.devices for g in dev.gaps]

    @property
    def duration_s(self) -> float:
        """The longest device duration."""
        return max((d.duration_s for d in self.devices), default=0.0)

    def to_dataframe(self, values: str = "raw") -> pd.DataFrame:
        """The samples as a DataFrame, one row per file row.

        Columns: ``time_s`` (from the first device's nSeq), then per device
        ``<device>.<label>_<unit>`` for each channel and ``<device>.<line>`` for each digital line.
        Where another device's time axis differs from the first's (its own gaps), its
        ``<device>.time_s`` column is added. Devices with different row counts cannot share rows:
        that raises ValueError (export them one at a time).

        Parameters
        ----------
        values : {"raw", "deg"}
            "raw": values as recorded (``_counts`` or the recorder's unit).
            "deg": GONIO channels in degrees through PLUX's nominal transfer function
            (a first look only; calibrated angles come from :mod:`gonioflow.calibrate`).

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        from gonioflow.ingest.transfer import nominal_gonio_deg

        if not self.devices:
            return pd.DataFrame({"time_s": np.zeros(0)})
        n = self.devices[0].n_rows
        if any(d.n_rows != n for d in self.devices):
            raise ValueError("devices have different numbers of rows; export them separately")
        first_t = self.devices[0].time_s
        cols: dict[str, np.ndarray] = {"time_s": first_t}
        for dev in self.devices:
            t = dev.time_s
            if dev is not self.devices[0] and not np.array_equal(t, first_t):
                cols[f"{dev.name}.time_s"] = t
            for i, ch in enumerate(dev.channels):
                col = dev.samples[:, i]
                if values == "deg" and ch.sensor.upper() == "GONIO" and ch.units == "counts":
                    cols[f"{dev.name}.{ch.label}_deg"] = nominal_gonio_deg(
                        col, resolution_bits=ch.resolution_bits or 16
                    )
                else:
                    cols[f"{dev.name}.{ch.label}_{_unit_suffix(ch.units)}"] = col
            for line, arr in dev.digital.items():
                cols[f"{dev.name}.{line}"] = arr
        return pd.DataFrame(cols)


def _unit_suffix(units: str) -> str:
    """A column-name-safe unit suffix ("deg", "counts", "mV", "uV" ...)."""
    safe = "".join(c if c.isalnum() else "_" for c in units.replace("µ", "u").replace("°", "deg"))
    return safe or "units"
