"""The twin's sensors as a rig has them: additive noise scaled by each channel's running
RMS (the rig bags' model, shared with the stand-in's rig sensors), multiplicative noise as
an option, and rate, delay and noise together."""
import numpy as np
import pytest

from sommer_twin.physics.parameter_set import ParameterError
from sommer_twin.supervision.detector import SampleBlock
from sommer_twin.supervision.sensors import RunningRms, Sensors, SensorSettings

H = 1e-3  # s, the exchange


def _blocks(whirl_until=2.0, duration=4.0, per_block=20):
    """Blocks of a rotor at 100 rad/s under 50 V whose 1 mm whirl stops at ``whirl_until`` s."""
    t = np.arange(1, int(round(duration / H)) + 1) * H
    x = np.where(t <= whirl_until, 1e-3 * np.cos(100.0 * t), 0.0)
    y = np.where(t <= whirl_until, 1e-3 * np.sin(100.0 * t), 0.0)
    out = []
    for i in range(0, t.size, per_block):
        s = slice(i, i + per_block)
        n = t[s].size
        out.append(SampleBlock(t[s], np.full(n, 50.0), np.full(n, 2.0), np.full((n, 1), 100.0),
                               np.column_stack([x[s], y[s]])))
    return out


def _measure(settings):
    sensors = Sensors(settings, H)
    exact, measured = _blocks(), []
    for b in exact:
        measured.append(sensors.measure(b))
    cat = lambda bs, f: np.concatenate([getattr(b, f) for b in bs])  # noqa: E731
    return {f: (cat(exact, f), cat(measured, f)) for f in ("time", "command", "whirl", "joint_speed")}


def test_additive_noise_is_a_share_of_each_channels_running_rms_and_stays_when_the_whirl_dies():
    got = _measure(SensorSettings(noise=0.01, seed=4))
    assert SensorSettings().noise_model == "additive"
    x, mx = got["whirl"][0][:, 0], got["whirl"][1][:, 0]
    rms = np.sqrt(np.cumsum(x * x) / np.arange(1, x.size + 1))  # over every sample measured so far
    quiet = got["time"][0] > 2.5
    z = (mx - x)[quiet] / (0.01 * rms[quiet])
    assert abs(np.mean(z)) < 0.1 and 0.93 < np.std(z) < 1.07
    assert np.std((mx - x)[quiet]) > 3e-6  # the probe's noise floor reads on a rotor that has stopped whirling
    u, mu = got["command"]
    assert np.std(mu - u) == pytest.approx(0.01 * 50.0, rel=0.05)  # a steady channel: its own value's 1 %


def test_multiplicative_noise_is_an_option_and_vanishes_with_the_signal():
    got = _measure(SensorSettings(noise=0.01, seed=4, noise_model="multiplicative"))
    x, mx = got["whirl"][0], got["whirl"][1]
    quiet = got["time"][0] > 2.5
    assert np.all(mx[quiet] == 0.0)
    loud = got["time"][0] < 2.0
    ratio = (mx[loud, 0] / x[loud, 0])[np.abs(x[loud, 0]) > 1e-4]
    assert 0.009 < np.std(ratio) < 0.011


def test_noise_a_sensor_rate_and_a_delay_together():
    """250 Hz, 5 ms late, 1 % additive: every fourth instant of the exchange, none younger
    than 5 ms at its block's end, each noisy."""
    sensors = Sensors(SensorSettings(noise=0.01, rate_hz=250.0, delay=0.005, seed=2), H)
    seen = []
    for b in _blocks():
        m = sensors.measure(b)
        assert np.all(m.time <= b.time[-1] - 0.005 + 1e-12)
        assert np.allclose(np.rint(m.time / H) % 4, 0)
        seen.append(m)
    speed = np.concatenate([m.joint_speed[:, 0] for m in seen])
    # 4 ms apart from 4 ms on; the last two (3.996 and 4.000 s) are still on their way at 4 s
    assert speed.size == 1000 - 2 and np.std(speed - 100.0) == pytest.approx(1.0, rel=0.1)


def test_the_running_rms_is_the_rigs():
    """One running RMS: the stand-in's rig sensors add theirs with it (an angle column gets
    ``noise`` rad, every other column ``noise`` x its RMS so far)."""
    from sommer_twin.supervision import standin

    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    values = np.column_stack([np.linspace(1.0, 2.0, 50), np.linspace(0.0, 30.0, 50)])
    stream = standin._Stream("rotor/state", ("spin",), [("position", 1)], standin.RigSensorSettings(noise=0.02),
                             rng_a)
    rms = RunningRms()
    for part in np.array_split(values, 5):
        a = stream.noisy("position", part)
        b = rms.add_noise(part, 0.02, rng_b, absolute=[1])
        assert np.array_equal(a, b)
    assert rms.rms[0] == pytest.approx(np.sqrt(np.mean(values[:, 0] ** 2)))


def test_sensor_settings_say_their_noise_model():
    with pytest.raises(ParameterError, match="noise model"):
        SensorSettings(noise=0.01, noise_model="gaussian")
    assert SensorSettings(noise=0.01).to_dict()["noise_model"] == "additive"
    assert "noise_model" not in SensorSettings().to_dict()  # no noise, no model of it
    assert "additive" in SensorSettings(noise=0.01).describe()
