"""NI-DAQmx adapter: only the `nidaqmx.Task` boundary is faked; calls and order are asserted."""

from __future__ import annotations

import numpy as np
import pytest

nidaqmx = pytest.importorskip("nidaqmx")

from nidaqmx.constants import AcquisitionType, TerminalConfiguration  # noqa: E402

from ugw_slam.core.errors import HardwareError  # noqa: E402
from ugw_slam.io.adapters.nidaq import NidaqAcquisition, NidaqSettings  # noqa: E402

MAX_RATE = {"ugw_ai": 500e3, "ugw_ao": 900e3}  # USB-6341, one channel each


class _Recorder:
    """Records every attribute call on a dotted path into the shared log."""

    def __init__(self, log: list, path: str) -> None:
        self._log, self._path = log, path

    def __getattr__(self, name: str) -> _Recorder:
        return _Recorder(self._log, f"{self._path}.{name}")

    def __call__(self, *args, **kwargs):
        self._log.append((self._path, args, kwargs))


class FakeTimebase(_Recorder):
    def __init__(self, log: list, path: str, name: str, coerce: float) -> None:
        super().__init__(log, path)
        self.samp_clk_max_rate = MAX_RATE[name]
        self._coerce = coerce
        self.samp_clk_rate = float("nan")

    def cfg_samp_clk_timing(self, rate, **kwargs):
        self._log.append((self._path + ".cfg_samp_clk_timing", (rate,), kwargs))
        self.samp_clk_rate = rate * self._coerce


class FakeTask:
    """Stands in for nidaqmx.Task: records calls as (task.method, args, kwargs)."""

    log: list = []
    coerce = 1.0
    record = np.zeros(0)

    def __init__(self, new_task_name: str = "") -> None:
        self.name = new_task_name
        self.log.append(("Task", (new_task_name,), {}))
        self.ai_channels = _Recorder(self.log, f"{self.name}.ai_channels")
        self.ao_channels = _Recorder(self.log, f"{self.name}.ao_channels")
        self.triggers = _Recorder(self.log, f"{self.name}.triggers")
        self.timing = FakeTimebase(self.log, f"{self.name}.timing", new_task_name, self.coerce)

    def _call(self, method: str, *args, **kwargs):
        self.log.append((f"{self.name}.{method}", args, kwargs))

    def write(self, data, **kwargs):
        self._call("write", np.asarray(data).copy(), **kwargs)

    def start(self):
        self._call("start")

    def read(self, **kwargs):
        self._call("read", **kwargs)
        return self.record.tolist()

    def wait_until_done(self, **kwargs):
        self._call("wait_until_done", **kwargs)

    def stop(self):
        self._call("stop")

    def close(self):
        self._call("close")


@pytest.fixture
def fake(monkeypatch):
    FakeTask.log = []
    FakeTask.coerce = 1.0
    FakeTask.record = np.sin(np.arange(800) * 0.1)
    monkeypatch.setattr(nidaqmx, "Task", FakeTask)
    return FakeTask


BURST = np.hanning(11) * np.sin(np.linspace(0, 4 * np.pi, 11))


def test_calls_and_order(fake) -> None:
    settings = NidaqSettings(device="Dev3", ai_terminal="RSE", amplitude=4.0, record_length=800)
    with NidaqAcquisition(settings, BURST) as daq:
        setup = list(fake.log)
        fake.log.clear()
        got = daq.acquire()
        fire = list(fake.log)
        fake.log.clear()
    finite = AcquisitionType.FINITE
    assert [c[0] for c in setup] == [
        "Task", "Task", "ugw_ai.ai_channels.add_ai_voltage_chan",
        "ugw_ao.ao_channels.add_ao_voltage_chan", "ugw_ai.timing.cfg_samp_clk_timing",
        "ugw_ao.timing.cfg_samp_clk_timing",
        "ugw_ao.triggers.start_trigger.cfg_dig_edge_start_trig"]
    assert setup[2][1:] == (("Dev3/ai0",), {"terminal_config": TerminalConfiguration.RSE,
                                            "min_val": -5.0, "max_val": 5.0})
    assert setup[3][1:] == (("Dev3/ao0",), {"min_val": -10.0, "max_val": 10.0})
    assert setup[4][1:] == ((500e3,), {"sample_mode": finite, "samps_per_chan": 800})
    assert setup[5][1:] == ((500e3,), {"sample_mode": finite, "samps_per_chan": 12})
    assert setup[6][1] == ("/Dev3/ai/StartTrigger",)
    assert [c[0] for c in fire] == ["ugw_ao.write", "ugw_ao.start", "ugw_ai.start", "ugw_ai.read",
                                    "ugw_ao.wait_until_done", "ugw_ai.stop", "ugw_ao.stop"]
    written = fire[0][1][0]
    np.testing.assert_allclose(written, np.append(4.0 * BURST, 0.0))
    assert fire[0][2] == {"auto_start": False}
    assert fire[3][2] == {"number_of_samples_per_channel": 800, "timeout": 5.0}
    assert [c[0] for c in fake.log] == ["ugw_ao.close", "ugw_ai.close"]
    np.testing.assert_array_equal(got.signal, fake.record)
    assert got.sampling_rate == 500e3 and got.signal.dtype == np.float64


def test_thesis_rate_is_refused_with_the_usb6341_limit(fake) -> None:
    with pytest.raises(HardwareError, match=r"1\.25e\+06 S/s exceeds the device maximum 500000 "
                                            r"S/s \(a USB-6341 samples AI at most 500 kS/s"):
        NidaqAcquisition(NidaqSettings(ai_rate=1.25e6), BURST)
    assert [c[0] for c in fake.log][-2:] == ["ugw_ao.close", "ugw_ai.close"]
    assert not any(c[0].endswith("cfg_samp_clk_timing") for c in fake.log)


def test_coerced_rate_is_read_back_and_checked(fake) -> None:
    fake.coerce = 1.0 + 1e-3
    with pytest.raises(HardwareError, match="AI rate 500000 S/s was coerced to 500500 S/s"):
        NidaqAcquisition(NidaqSettings(), BURST)


def test_tone_burst_buffer(fake) -> None:
    from ugw_slam.physics.excitation import tone_burst

    with NidaqAcquisition.with_tone_burst(NidaqSettings(amplitude=2.0), 100e3, 2) as daq:
        burst = tone_burst(100e3, 2, 500e3)
        np.testing.assert_allclose(daq.ao_buffer, np.append(2.0 * burst / np.abs(burst).max(), 0))
        assert np.abs(daq.ao_buffer).max() == pytest.approx(2.0)


def test_bad_settings() -> None:
    with pytest.raises(HardwareError, match="amplitude"):
        NidaqSettings(amplitude=12.0)
    with pytest.raises(HardwareError, match="record_length"):
        NidaqSettings(record_length=0)


def test_missing_driver_is_one_clear_error(monkeypatch) -> None:
    def no_driver(*args, **kwargs):
        raise nidaqmx.errors.DaqNotFoundError("Could not find an installation of NI-DAQmx.")

    monkeypatch.setattr(nidaqmx, "Task", no_driver)
    assert not issubclass(nidaqmx.errors.DaqNotFoundError, nidaqmx.errors.DaqError)
    with pytest.raises(HardwareError, match="^NI-DAQmx driver not found"):
        NidaqAcquisition(NidaqSettings(), BURST)


def test_missing_driver_for_real() -> None:
    try:
        nidaqmx.Task().close()
    except nidaqmx.errors.DaqNotFoundError:
        pass
    else:
        pytest.skip("an NI-DAQmx driver is installed here")
    with pytest.raises(HardwareError, match="^NI-DAQmx driver not found"):
        NidaqAcquisition(NidaqSettings(), BURST)


def test_device_error_is_one_line(monkeypatch, fake) -> None:
    def broken_start(self):
        raise nidaqmx.errors.DaqError("Device not present.\nTask Name: ugw_ao", -200324)

    monkeypatch.setattr(FakeTask, "start", broken_start)
    daq = NidaqAcquisition(NidaqSettings(), BURST)
    with pytest.raises(HardwareError, match=r"^NI-DAQmx error on Dev1: Device not present\.$"):
        daq.acquire()
    with pytest.raises(HardwareError, match="closed"):
        daq.acquire()
