"""Issue 24 point 6: one frame rate per database (surfanim.data.timing): 4D video resampled to
it against the studio's exact ground truth and on the samba capture; mixed rates refused by
whatever combines sequences."""

import numpy as np
import pytest

from conftest import shared
from surfanim.data.timing import common_rate, resample, resample_times
from surfanim.errors import FrameRateMismatchError


def test_resample_times_keep_the_duration_and_the_source_samples():
    t = resample_times(15, 5.0, 25.0)
    assert len(t) == 71 and t[0] == 0 and t[-1] == pytest.approx(14.0)  # 2.8 s either way
    np.testing.assert_allclose(t[::5], np.arange(15))  # every 5th lands on a source frame
    down = resample_times(100, 25.0, 10.0)  # 3.96 s at 10 fps: 40 frames, the last at 3.9 s
    assert len(down) == 40 and down[-1] == pytest.approx(97.5)
    assert len(resample_times(1, 5.0, 25.0)) == 1


def test_common_rate_names_both_sequences_and_rates():
    assert common_rate({"a": 25.0, "b": 25.0}) == 25.0
    assert common_rate({}) is None
    with pytest.raises(FrameRateMismatchError) as e:
        common_rate({"walk": 25.0, "stand": 25.0, "gallop": 5.0}, "db")
    text = str(e.value)
    assert "\n" not in text and "'walk' at 25 fps" in text and "'gallop' at 5 fps" in text and "--replace" in text


@pytest.fixture(scope="module")
def jogs():
    from surfanim.studio import build_studio

    return {fps: next(iter(build_studio(n_vertices=2000, motions=["jog"], fps=fps))) for fps in (5, 25)}


def test_a_5_fps_studio_jog_resampled_to_25_matches_the_25_fps_ground_truth(jogs):
    slow, truth = jogs[5], jogs[25]
    r = resample(slow, 25.0)
    assert r.fps == 25.0 and r.metadata["resampled_from"] == {"fps": 5.0, "frames": 15}
    assert r.n_frames == 71 and r.duration == pytest.approx(slow.duration, abs=1 / 5)
    # Every 5th frame is a 5 fps sample as it was, and that is the studio's 25 fps frame at the
    # same time up to the skirt's simulation, which depends on its time step (under 3 cm).
    np.testing.assert_array_equal(r.vertices[::5], slow.vertices)
    assert np.abs(r.vertices[::5] - truth.vertices[:71:5]).max() < 0.03
    # In between, linear interpolation: its error is below the motion's own per-frame change at
    # 5 fps, and the root's speed is the true jog's.
    err = np.sqrt(((r.vertices - truth.vertices[:71]) ** 2).sum(-1).mean(-1))
    step5 = np.sqrt(((np.diff(slow.vertices, axis=0)) ** 2).sum(-1).mean(-1))
    assert err.max() < np.median(step5)
    true_speed = truth.distance_travelled() / truth.duration
    assert r.distance_travelled() / r.duration == pytest.approx(true_speed, rel=0.03)


def test_samba_resampled_to_10_fps_keeps_its_frames_at_the_common_times():
    from surfanim.io.ingest import read_source

    samba = read_source(shared("vlasic_samba"), fps=25)[0]
    r = resample(samba, 10.0)
    assert r.n_frames == 70  # 174 intervals of 1/25 s = 6.96 s: frames at 0 .. 6.9 s
    # 10 fps frame 2k is 25 fps frame 5k exactly; frame 2k + 1 is halfway between two.
    np.testing.assert_array_equal(r.vertices[::2], samba.vertices[::5][:35])
    half = 0.5 * (samba.vertices[2:-1:5] + samba.vertices[3::5])[:35]
    np.testing.assert_allclose(r.vertices[1::2], half, atol=1e-6)
