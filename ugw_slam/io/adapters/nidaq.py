"""NI-DAQmx acquisition (lab setup of thesis 3.2.3: NI USB-6341, 2-cycle 100 kHz burst).

One acquisition = a finite AO burst on the emitter and a finite AI record on the receiver,
hardware-synchronised: the AO task's start trigger is the AI task's start trigger
(``/<device>/ai/StartTrigger``), so the burst leaves on the same sample-clock edge that starts
the record. AO is started first (it then waits for the trigger), AI second (it fires).
`NidaqAcquisition` describes the sampling-rate checks.

nidaqmx is imported here only; without the NI driver `nidaqmx.Task()` raises
`DaqNotFoundError`, which is not a `DaqError`, so every `nidaqmx.errors.Error` is caught and
turned into a one-line `HardwareError`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import HardwareError
from ugw_slam.io.adapters.base import ACQUISITION_REGISTRY, Acquired

USB_6341_AI_MAX_RATE = 500e3
THESIS_SAMPLING_RATE = 1.25e6


@dataclass(frozen=True)
class NidaqSettings:
    """`[lab.nidaq]` of the lab TOML (docs/hardware.md). Rates in S/s, ranges in V."""

    device: str = "Dev1"
    ao_channel: str = "ao0"
    ai_channel: str = "ai0"
    ao_min: float = -10.0
    ao_max: float = 10.0
    ai_min: float = -5.0
    ai_max: float = 5.0
    ai_terminal: str = "DEFAULT"
    ao_rate: float = 500e3
    ai_rate: float = 500e3
    amplitude: float = 5.0
    record_length: int = 800
    timeout: float = 5.0
    rate_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        for name in ("ao_rate", "ai_rate", "timeout", "amplitude"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise HardwareError(f"lab.nidaq.{name}: must be positive, got {v!r}")
        if not (self.ao_min < self.ao_max and self.ai_min < self.ai_max):
            raise HardwareError("lab.nidaq: voltage ranges need min < max, got "
                                f"ao [{self.ao_min}, {self.ao_max}], "
                                f"ai [{self.ai_min}, {self.ai_max}]")
        if self.amplitude > max(abs(self.ao_min), abs(self.ao_max)):
            raise HardwareError(f"lab.nidaq.amplitude: {self.amplitude} V is outside the "
                                f"AO range [{self.ao_min}, {self.ao_max}] V")
        if isinstance(self.record_length, bool) or self.record_length < 1:
            raise HardwareError(f"lab.nidaq.record_length: must be >= 1 samples, "
                                f"got {self.record_length!r}")

    @property
    def trigger_source(self) -> str:
        return f"/{self.device}/ai/StartTrigger"


def _nidaqmx() -> ModuleType:
    try:
        import nidaqmx
        import nidaqmx.constants
        import nidaqmx.errors
    except ImportError:
        raise HardwareError("nidaqmx is not installed: pip install 'ugw-slam[hardware]' "
                            "(and the NI-DAQmx driver), or use the simulated acquisition") from None
    return nidaqmx


def _check_rate(kind: str, requested: float, maximum: float, device: str) -> None:
    if requested > maximum * (1 + 1e-9):
        hint = ""
        if kind == "AI" and maximum <= USB_6341_AI_MAX_RATE * (1 + 1e-9):
            hint = (f" (a USB-6341 samples AI at most {USB_6341_AI_MAX_RATE / 1e3:.0f} kS/s, "
                    f"below the thesis' {THESIS_SAMPLING_RATE / 1e6:.2f} MHz; set "
                    f"lab.nidaq.ai_rate <= {maximum:g} and signal.sampling_rate to match)")
        raise HardwareError(f"{device}: requested {kind} rate {requested:g} S/s exceeds the "
                            f"device maximum {maximum:g} S/s{hint}")


@ACQUISITION_REGISTRY.register("nidaq", params=NidaqSettings)
class NidaqAcquisition:
    """Burst-and-record acquisition on an NI DAQ; use as a context manager (closes the tasks).

    `excitation` is the unit-amplitude emitted waveform s(t) at `settings.ao_rate` (e.g. the
    Hann-windowed tone burst of the sensing layer); it is scaled by `settings.amplitude` and
    followed by one 0 V sample so the output rests at zero. Any DAQmx error closes both tasks
    (the next `acquire` says so); open a new acquisition to retry.

    Rates: the requested AI and AO rates are checked against the task's `samp_clk_max_rate`
    for the configured channels before timing is set, and the coerced `samp_clk_rate` is read
    back afterwards; `Acquired.sampling_rate` is the coerced AI rate. The USB-6341's AI
    maximum is 500 kS/s (one channel), below the 1.25 MHz of the thesis, and the error says
    so.
    """

    def __init__(self, settings: NidaqSettings, excitation: ArrayLike) -> None:
        burst = np.asarray(excitation, dtype=np.float64)
        if burst.ndim != 1 or burst.size == 0 or not np.all(np.isfinite(burst)):
            raise HardwareError(f"excitation must be a finite 1-D array, got shape {burst.shape}")
        peak = float(np.max(np.abs(burst)))
        if peak > 1.0 + 1e-9:
            raise HardwareError(f"excitation must have unit peak amplitude, got {peak:g}")
        self.settings = settings
        self.ao_buffer: NDArray[np.float64] = np.append(settings.amplitude * burst, 0.0)
        self._nidaqmx = _nidaqmx()
        self._ai: Any = None
        self._ao: Any = None
        self.ai_rate = math.nan
        self.ao_rate = math.nan
        self._guard(self._configure)

    @classmethod
    def with_tone_burst(cls, settings: NidaqSettings, center_frequency: float,
                        cycles: int) -> NidaqAcquisition:
        """Acquisition emitting the Hann-windowed tone burst (sensing layer) at `ao_rate`,
        scaled to unit peak."""
        from ugw_slam.physics.excitation import tone_burst

        burst = tone_burst(center_frequency, cycles, settings.ao_rate)
        return cls(settings, burst / np.max(np.abs(burst)))

    def _guard(self, fn: Any, *args: Any) -> Any:
        errors = self._nidaqmx.errors
        try:
            return fn(*args)
        except HardwareError:
            self.close()
            raise
        except errors.DaqNotFoundError:
            self.close()
            raise HardwareError("NI-DAQmx driver not found: install NI-DAQmx from ni.com "
                                "(Linux: the ni-daqmx packages), or use the simulated "
                                "acquisition") from None
        except errors.Error as exc:
            self.close()
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise HardwareError(f"NI-DAQmx error on {self.settings.device}: {first}") from None

    def _configure(self) -> None:
        s = self.settings
        constants = self._nidaqmx.constants
        finite = constants.AcquisitionType.FINITE
        try:
            terminal = constants.TerminalConfiguration[s.ai_terminal]
        except KeyError:
            names = ", ".join(t.name for t in constants.TerminalConfiguration)
            raise HardwareError(f"lab.nidaq.ai_terminal: {s.ai_terminal!r} is not one "
                                f"of {names}") from None
        self._ai = self._nidaqmx.Task("ugw_ai")
        self._ao = self._nidaqmx.Task("ugw_ao")
        self._ai.ai_channels.add_ai_voltage_chan(f"{s.device}/{s.ai_channel}",
                                                 terminal_config=terminal,
                                                 min_val=s.ai_min, max_val=s.ai_max)
        self._ao.ao_channels.add_ao_voltage_chan(f"{s.device}/{s.ao_channel}",
                                                 min_val=s.ao_min, max_val=s.ao_max)
        _check_rate("AI", s.ai_rate, float(self._ai.timing.samp_clk_max_rate), s.device)
        _check_rate("AO", s.ao_rate, float(self._ao.timing.samp_clk_max_rate), s.device)
        self._ai.timing.cfg_samp_clk_timing(s.ai_rate, sample_mode=finite,
                                            samps_per_chan=s.record_length)
        self._ao.timing.cfg_samp_clk_timing(s.ao_rate, sample_mode=finite,
                                            samps_per_chan=self.ao_buffer.size)
        self._ao.triggers.start_trigger.cfg_dig_edge_start_trig(s.trigger_source)
        self.ai_rate = float(self._ai.timing.samp_clk_rate)
        self.ao_rate = float(self._ao.timing.samp_clk_rate)
        for kind, req, got in (("AI", s.ai_rate, self.ai_rate), ("AO", s.ao_rate, self.ao_rate)):
            if abs(got - req) > s.rate_tolerance * req:
                raise HardwareError(f"{s.device}: {kind} rate {req:g} S/s was coerced to "
                                    f"{got:g} S/s; choose a rate the timebase divides exactly "
                                    f"or raise lab.nidaq.rate_tolerance")

    def _fire(self) -> Acquired:
        s = self.settings
        self._ao.write(self.ao_buffer, auto_start=False)
        self._ao.start()  # armed: waits for /Dev/ai/StartTrigger
        timestamp = time.monotonic()
        self._ai.start()  # fires the shared start trigger
        data = self._ai.read(number_of_samples_per_channel=s.record_length, timeout=s.timeout)
        self._ao.wait_until_done(timeout=s.timeout)
        self._ai.stop()
        self._ao.stop()
        z = np.asarray(data, dtype=np.float64)
        if z.shape != (s.record_length,):
            raise HardwareError(f"{s.device}: expected {s.record_length} AI samples, "
                                f"got shape {z.shape}")
        return Acquired(signal=z, sampling_rate=self.ai_rate, timestamp=timestamp)

    def acquire(self) -> Acquired:
        """Emit the burst and return the AI record (volts) at the coerced AI rate."""
        if self._ai is None:
            raise HardwareError(f"{self.settings.device}: acquisition is closed")
        return self._guard(self._fire)

    def close(self) -> None:
        for task in (self._ao, self._ai):
            if task is not None:
                try:
                    task.close()
                except self._nidaqmx.errors.Error:
                    pass
        self._ai = self._ao = None

    def __enter__(self) -> NidaqAcquisition:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
