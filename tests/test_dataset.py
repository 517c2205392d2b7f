"""Dataset builder: shapes, reproducibility, save/load, anticipation arrays, the CLI command."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from catchsim_client import dataset
from catchsim_client.dataset import (
    NOISE_STREAM,
    VELOCITY_WINDOW,
    DepthCamera,
    ThrowDataset,
    anticipation_arrays,
    generate,
)
from catchsim_server.scene import load_scene
from catchsim_server.thrower import ThrowDistribution, throw_from_seed
from catchsim_server.tracker.ideal import causal_slope
from catchsim_server.tracker.noise import camera_rotation, depth_sigma


@pytest.fixture(scope="module")
def ds() -> ThrowDataset:
    return generate(40, seed=3, progress=False)


def test_shapes_lengths_and_padding(ds):
    n, T, _ = ds.phase_a.shape
    assert n == 40 and ds.phase_a.shape[2] == 6 and ds.flight.shape[2] == 3
    assert T == ds.phase_a_len.max() and ds.flight.shape[1] == ds.flight_len.max()
    for i in range(n):
        k, f = ds.phase_a_len[i], ds.flight_len[i]
        assert not np.isnan(ds.phase_a[i, :k]).any() and np.isnan(ds.phase_a[i, k:]).all()
        assert not np.isnan(ds.flight[i, :f]).any() and np.isnan(ds.flight[i, f:]).all()
        assert ds.phase_a_t[i, k - 1] <= ds.release_time[i] < ds.flight_t[i, 0]
    assert ds.phase_a_len.min() >= 30
    assert np.all((ds.snr_db >= 35.0) & (ds.snr_db <= 45.0)) and np.ptp(ds.snr_db) > 2


def test_arrays_agree_with_the_throws_they_came_from(ds):
    for i in (0, 17):
        throw = throw_from_seed(int(ds.seeds[i]), ds.distribution)
        np.testing.assert_array_equal(ds.release[i], throw.release.as_array())
        f = ds.flight_len[i]
        truth, _ = throw.ball_state(ds.flight_t[i, :f])
        np.testing.assert_array_equal(ds.flight_truth[i, :f], truth)
        noise = ds.flight[i, :f] - truth
        assert 0 < np.std(noise) < 0.1


def test_anticipation_arrays(ds):
    X, Y = anticipation_arrays(ds, L=20)
    assert X.shape == (40, 20, 6) and Y.shape == (40, 6)
    np.testing.assert_array_equal(X, ds.phase_a[:, :20])
    np.testing.assert_array_equal(Y, ds.release)
    assert not np.isnan(X).any()
    error = X - ds.phase_a_truth[:, :20]
    assert 0 < np.abs(error[..., :3]).mean() < 0.05
    with pytest.raises(ValueError, match="fewer than"):
        anticipation_arrays(ds, L=int(ds.phase_a_len.min()) + 1)


def test_same_seed_same_samples_and_prefix_stability(ds):
    again = generate(20, seed=3, progress=False)
    np.testing.assert_array_equal(again.seeds, ds.seeds[:20])
    np.testing.assert_array_equal(again.release, ds.release[:20])
    np.testing.assert_array_equal(again.snr_db, ds.snr_db[:20])
    for i in range(20):
        k, f = again.phase_a_len[i], again.flight_len[i]
        np.testing.assert_array_equal(again.phase_a[i, :k], ds.phase_a[i, :k])
        np.testing.assert_array_equal(again.flight[i, :f], ds.flight[i, :f])
    other = generate(5, seed=4, progress=False)
    assert not np.array_equal(other.release, ds.release[:5])


def test_fixed_snr_and_custom_distribution():
    dist = ThrowDistribution(outside_fraction=1.0)
    fixed = generate(5, seed=0, dist=dist, snr_db=40.0, rate_hz=50.0, progress=False)
    np.testing.assert_array_equal(fixed.snr_db, 40.0)
    assert not fixed.inside_aim.any()
    np.testing.assert_allclose(np.diff(fixed.phase_a_t[0, :5]), 0.02)


def test_save_load_round_trip_and_checksum(ds, tmp_path):
    manifest_path = ds.save(tmp_path)
    manifest = json.loads(manifest_path.read_text())
    assert manifest["n"] == 40 and manifest["seed"] == 3 and manifest["rate_hz"] == 100.0
    assert manifest["distribution"]["speed"] == [4.0, 7.0]
    assert manifest["arrays"]["phase_a"]["shape"] == list(ds.phase_a.shape)
    assert manifest["noise"]["setting"] == "sensor" and manifest["noise"]["power"] == "variation"
    back = ThrowDataset.load(tmp_path)
    assert back.noise == ds.noise
    for name, value in ds.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), value)
    assert back.distribution == ds.distribution
    (tmp_path / "throws.npz").write_bytes(b"tampered")
    with pytest.raises(ValueError, match="sha256"):
        ThrowDataset.load(tmp_path)


def test_cli_run_writes_data_and_plots(tmp_path, monkeypatch):
    monkeypatch.setattr(dataset, "scene_distribution", lambda scene: ThrowDistribution())
    parser = argparse.ArgumentParser()
    dataset.add_arguments(parser)
    args = parser.parse_args(["--throws", "12", "--snr-db", "39", "41", "--noise", "dissertation"])
    args.out, args.seed, args.quick = str(tmp_path), 2, False
    assert dataset.run(args) == 0
    back = ThrowDataset.load(tmp_path)
    assert len(back) == 12 and back.seed == 2 and back.noise["setting"] == "dissertation"
    assert np.all((back.snr_db >= 39) & (back.snr_db <= 41))
    for name in ("hand_x.png", "hand_y.png", "hand_z.png", "landing.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_default_phase_a_velocities_are_the_causal_fit_of_the_noisy_positions(ds):
    """Finite at every sample; from the window's length on exactly the line fit of the
    measured positions; before it a fit over the hand resting at its wind-up pose."""
    assert ds.noise["setting"] == "sensor" and ds.noise["velocity"] == "fit"
    w, dt = VELOCITY_WINDOW, 1.0 / ds.rate_hz
    centred = np.arange(w) - (w - 1) / 2
    for i in range(len(ds)):
        n = ds.phase_a_len[i]
        position, velocity = ds.phase_a[i, :n, :3], ds.phase_a[i, :n, 3:]
        assert np.isfinite(velocity).all()
        fit = causal_slope(position, dt, w)
        np.testing.assert_allclose(velocity[w - 1 :], fit[w - 1 :], rtol=1e-9, atol=1e-9)
        # Undo the first fits from the last to the first: each adds one rest sample.
        track = np.vstack([np.full((w - 1, 3), np.nan), position])
        for k in range(w - 2, -1, -1):
            known = centred[1:] @ track[k + 1 : k + w]
            track[k] = (velocity[k] * dt * np.sum(centred**2) - known) / centred[0]
        truth = ds.phase_a_truth[i, :n, :3]
        sigma = np.sqrt(np.var(truth, axis=0) / 10 ** (ds.snr_db[i] / 10))
        assert np.all(np.abs(track[: w - 1] - ds.wind_up[i]) < 5 * sigma)
    # a fit, not truth plus noise: the lag of (w - 1) / 2 samples shows as a bias
    error = ds.phase_a[:, w:20, 3] - ds.phase_a_truth[:, w:20, 3]
    assert abs(np.mean(error)) > 10 * np.std(error) / np.sqrt(error.size)


def test_the_dissertation_setting_reproduces_its_formula():
    """Mean-square power per series and the true velocity plus noise, drawn in order from
    the throw's noise stream: hand positions, hand velocities, ball positions, velocities."""
    old = generate(6, seed=3, progress=False, noise="dissertation")
    assert old.noise["power"] == "measured" and old.noise["velocity"] == "noisy_truth"
    for i in range(len(old)):
        seed = int(old.seeds[i])
        throw = throw_from_seed(seed, old.distribution)
        rng = np.random.default_rng(np.random.SeedSequence((seed, NOISE_STREAM)))
        snr = rng.uniform(35.0, 45.0)
        t = np.arange(int(np.floor(throw.duration * 100 + 1e-9)) + 1) / 100
        position, velocity = throw.ball_state(t)
        noisy = []
        for seen in (t <= throw.phase_a_duration, t > throw.phase_a_duration):
            for truth in (position[seen], velocity[seen]):
                sigma = np.sqrt(np.mean(truth**2, axis=0) / 10 ** (snr / 10))
                noisy.append(truth + sigma * rng.standard_normal(truth.shape))
        n, f = old.phase_a_len[i], old.flight_len[i]
        assert old.snr_db[i] == pytest.approx(snr, rel=1e-15)
        np.testing.assert_allclose(old.phase_a[i, :n], np.hstack(noisy[:2]), rtol=1e-12)
        np.testing.assert_allclose(old.flight[i, :f], noisy[2], rtol=1e-12)
        np.testing.assert_allclose(old.flight_velocity[i, :f], noisy[3], rtol=1e-12, atol=1e-12)


def test_the_settings_differ_only_in_the_noise_and_an_unknown_one_is_refused(ds):
    old = generate(5, seed=3, progress=False, noise="dissertation")
    np.testing.assert_array_equal(old.release, ds.release[:5])
    np.testing.assert_array_equal(old.snr_db, ds.snr_db[:5])
    np.testing.assert_array_equal(old.phase_a_truth, ds.phase_a_truth[:5, : old.phase_a.shape[1]])
    assert not np.array_equal(old.phase_a[0, :10], ds.phase_a[0, :10])
    with pytest.raises(ValueError, match="sensor"):
        generate(1, seed=0, progress=False, noise="camera")  # type: ignore[arg-type]


def test_a_depth_camera_gives_its_noise_model_with_the_sensor_velocity_fit(ds):
    """The error in the camera's frame, divided by the depth model's sigma at each true
    point, has unit spread on every axis (the SNR data's does not: under 1 mm across the
    optical axis where the camera has 2 cm); the same throws, the fitted velocities."""
    camera = DepthCamera.from_scene(load_scene("catch_6dof").camera)
    cam = generate(40, seed=3, progress=False, camera=camera)
    assert cam.noise["mode"] == "depth" and cam.noise["camera"] == camera.as_dict()
    assert cam.noise["velocity"] == "fit" and np.isnan(cam.snr_db).all()
    np.testing.assert_array_equal(cam.release, ds.release)
    rot = camera_rotation(camera.position, camera.target)

    def normalised(d: ThrowDataset) -> np.ndarray:
        seen = ~np.isnan(d.phase_a[..., 0])
        truth, measured = d.phase_a_truth[seen][:, :3], d.phase_a[seen][:, :3]
        depth = np.abs((truth - np.asarray(camera.position)) @ rot[:, 2])
        axial, lateral = depth_sigma(depth, camera.sigma0, camera.k, camera.lateral_k)
        return ((measured - truth) @ rot) / np.stack([lateral, lateral, axial], axis=-1)

    np.testing.assert_allclose(np.std(normalised(cam), axis=0), 1.0, atol=0.05)
    assert np.std(normalised(ds), axis=0)[2] < 0.1
    w, dt = VELOCITY_WINDOW, 1.0 / cam.rate_hz
    n = cam.phase_a_len[0]
    fit = causal_slope(cam.phase_a[0, :n, :3], dt, w)
    np.testing.assert_allclose(cam.phase_a[0, w - 1 : n, 3:], fit[w - 1 :], atol=1e-9)
    with pytest.raises(ValueError, match="line-fit"):
        generate(1, seed=0, progress=False, noise="dissertation", camera=camera)
