"""The simulated fingertip: its physics against a brute-force reference, and the structure of its
data (flat surface, edge, air) in numbers."""

import jax
import numpy as np
import pytest

from palpate.world import EdgePose
from palpate.world.fingertip import (
    FingertipParams,
    SimulatedFingertip,
    _press_profile,
    _receptive_field,
    simulate_taps,
    taxel_positions_mm,
    taxel_pressure,
)

PARAMS = FingertipParams()
ANGLES = np.arange(72) * 5.0
HOLD = slice(30, 70)  # samples well inside the hold phase


def hold_mean(taps):
    """Mean counts of each taxel over the hold, ``[..., taxel]``."""
    return np.asarray(taps, float)[..., HOLD, :].mean(-2)


def repeats(key, angle_deg, offset_mm, n=64):
    return simulate_taps(PARAMS, key, np.full(n, angle_deg), np.full(n, offset_mm))


def brute_force_pressure(params, angle_deg, offset_mm, depth_mm, onset_s):
    """Pressure at every sample with no depth tabulation: the indentation at each quadrature point
    at each sample's depth, weighted by the receptive field."""
    offsets, weights = _receptive_field(params)
    points = taxel_positions_mm(params)[:, None, :] + offsets[None]
    n = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    over = np.clip(0.5 - (points @ n + offset_mm) / params.quadrature_mm, 0.0, 1.0)
    gap = (points**2).sum(-1) / (2 * params.tip_radius_mm)
    depth = depth_mm * np.asarray(_press_profile(params, onset_s), float)
    out = np.zeros((params.n_samples, len(points)))
    for t, d in enumerate(depth):
        out[t] = (np.maximum(d - gap, 0.0) * over) @ weights
    return out


@pytest.mark.parametrize("angle_deg, offset_mm", [(0.0, -9.0), (35.0, 0.0), (250.0, 1.7)])
def test_pressure_matches_brute_force(angle_deg, offset_mm):
    fast = np.asarray(taxel_pressure(PARAMS, angle_deg, offset_mm, 1.5, 0.2))
    slow = brute_force_pressure(PARAMS, angle_deg, offset_mm, 1.5, 0.2)
    np.testing.assert_allclose(fast[HOLD], slow[HOLD], rtol=1e-4, atol=1e-6)  # exact on the hold
    np.testing.assert_allclose(fast, slow, atol=0.03 * slow.max())  # interpolated on the ramps


def test_press_profile_rests_presses_holds_releases():
    # a tap whose press, hold and release end inside the 2 s window (the calibrated defaults'
    # release runs past it: the window cuts it, as a recording cuts a slow tapper)
    profile = np.asarray(_press_profile(PARAMS._replace(press_s=0.3, hold_s=1.0), 0.2))
    assert profile.shape == (100,)
    assert profile[:10].max() == 0.0 and profile[-5:].max() == 0.0
    np.testing.assert_allclose(profile[HOLD], 1.0)
    assert np.all(np.diff(profile[10:25]) >= 0) and np.all(np.diff(profile[75:90]) <= 0)


def test_receptive_field_is_a_normalised_4mm_kernel():
    offsets, weights = _receptive_field(PARAMS._replace(foam_spread_mm=0.8))
    np.testing.assert_allclose(weights.sum(), 1.0)
    radius = np.hypot(*offsets.T)
    inside = (weights * (radius <= 2.0)).sum()
    assert 0.6 < inside < 0.9  # mostly the 4 mm disc, the rest spread by the foam
    np.testing.assert_allclose(weights @ offsets, 0.0, atol=1e-9)  # centred on the taxel


def test_taps_are_raw_icub_counts_with_rest_near_244():
    taps = np.asarray(simulate_taps(PARAMS, jax.random.PRNGKey(0), ANGLES, 0.0))
    assert taps.shape == (72, 100, 12) and taps.dtype == np.uint8
    rest = np.median(taps[:, :5, :], axis=(0, 1))
    assert np.all((rest >= 234) & (rest <= 247))
    assert 240 <= np.median(rest) <= 246
    assert taps[:, HOLD].min() < rest.min() - 100  # pressure lowers the counts, strongly


def test_quantisation_clips_instead_of_wrapping():
    strong = PARAMS._replace(full_scale_counts=1000.0)
    taps = np.asarray(simulate_taps(strong, jax.random.PRNGKey(0), 0.0, -9.0))
    # the most pressed taxel saturates at 0; a wrap-around would read near 255
    assert taps[HOLD, 2].max() == 0


def test_same_key_same_tap_other_key_other_tap():
    sensor = SimulatedFingertip()
    pose = EdgePose(40.0, 0.3)
    a = sensor.tap(jax.random.PRNGKey(4), pose)
    np.testing.assert_array_equal(a, sensor.tap(jax.random.PRNGKey(4), pose))
    assert not np.array_equal(a, sensor.tap(jax.random.PRNGKey(5), pose))
    assert a.shape == (100, 12) and a.dtype == np.uint8


# in air: the band's last 1.4 mm (7 steps); the outermost taxels, 7.2 mm off the centre, reach
# over the edge until the tip's curvature lifts them above the calibrated press (1.9 mm)
AIR_MM = 7.55


@pytest.fixture(scope="module")
def band():
    """Hold means along the band for every orientation, ``[72, 90, 12]``, and the offsets."""
    offsets = np.arange(90) * 0.2 - 9.0
    taps = simulate_taps(PARAMS, jax.random.PRNGKey(1), ANGLES[:, None], offsets[None, :])
    return hold_mean(taps), offsets


def test_air_taps_alike_whatever_the_step(band):
    means, offsets = band
    air = means[:, offsets >= AIR_MM]
    noise = hold_mean(repeats(jax.random.PRNGKey(2), 30.0, 8.0)).std(0)
    # across steps, air taps vary no more than repeated taps at one pose do
    assert air.std(1).mean() < 1.2 * noise.mean()
    assert np.abs(air - np.asarray(PARAMS.rest_counts)).max() < 6.0


def test_edge_taps_change_strongly_with_the_step(band):
    means, offsets = band
    edge = means[:, np.abs(offsets) <= 2.0]
    air = means[:, offsets >= AIR_MM]
    flat = means[:, offsets <= -7.0]
    assert edge.std(1).max(-1).min() > 15.0  # at every orientation some taxel changes a lot
    assert edge.std(1).mean() > 8 * air.std(1).mean()
    # the flat surface carries little position information next to the edge
    assert flat.std(1).mean() < 0.4 * edge.std(1).mean()


def test_orientations_differ_with_the_edge_under_the_sensor():
    key = jax.random.PRNGKey(3)
    patterns = hold_mean(simulate_taps(PARAMS, key, ANGLES[:, None], np.zeros((72, 32))))
    mean = patterns.mean(1)  # [72, 12]
    single_tap_noise = np.linalg.norm(patterns - mean[:, None], axis=-1).mean()
    neighbour = np.linalg.norm(mean - np.roll(mean, 1, axis=0), axis=-1)  # 5 deg apart
    assert neighbour.min() > 3 * single_tap_noise / np.sqrt(32)
    assert neighbour.mean() > single_tap_noise  # one tap tells neighbours apart, on average
    opposite = np.linalg.norm(mean - np.roll(mean, 36, axis=0), axis=-1)  # 180 deg apart
    assert opposite.min() > 5 * neighbour.mean()


def test_angle_is_best_perceived_with_the_edge_under_the_centre():
    key = jax.random.PRNGKey(6)

    def neighbour_distance(offset_mm):
        mean = hold_mean(simulate_taps(PARAMS, key, ANGLES[:, None], np.full((72, 32), offset_mm)))
        mean = mean.mean(1)
        return np.linalg.norm(mean - np.roll(mean, 1, axis=0), axis=-1).mean()

    centre = neighbour_distance(0.0)
    assert centre > 1.5 * neighbour_distance(-4.5)
    assert centre > 1.5 * neighbour_distance(4.5)


def test_sessions_shift_rest_levels_and_gains_by_their_spreads():
    from palpate.world.fingertip import draw_session, nominal_session

    keys = jax.random.split(jax.random.PRNGKey(7), 400)
    sessions = jax.vmap(lambda k: draw_session(PARAMS, k))(keys)
    nominal = nominal_session(PARAMS)
    rest = np.asarray(sessions.rest_counts - nominal.rest_counts)
    gain = np.asarray(sessions.taxel_gain / nominal.taxel_gain - 1.0)
    place = np.asarray(sessions.placement_mm)
    for values, sd in ((rest, PARAMS.session_rest_sd_counts), (gain, PARAMS.session_gain_sd),
                       (place, PARAMS.session_placement_sd_mm)):  # fmt: skip
        assert abs(values.std() / sd - 1.0) < 0.1 and abs(values.mean()) < 0.15 * sd
    # a tap at rest reads the session's own rest levels
    session = jax.tree.map(lambda x: x[0], sessions)
    taps = np.asarray(simulate_taps(PARAMS, jax.random.PRNGKey(0), np.zeros(64), 8.0, session))
    np.testing.assert_allclose(taps[:, :8].mean((0, 1)), session.rest_counts, atol=0.3)


def test_simulated_noise_is_consistent_with_real_rest_readings():
    """Real iCub rest readings (design.md): noise within a trial 0.27-0.46 counts, a rest
    level's spread from trial to trial 0.33-0.85. The simulated drift from tap to tap falls in
    the second range; the noise within a tap in the first, widened by rounding to whole counts
    (which adds 1/12 count^2)."""
    taps = np.asarray(simulate_taps(PARAMS, jax.random.PRNGKey(1), np.zeros(400), 8.0), float)
    within = taps[:, 20:80].std(1).mean()  # within a tap, in air
    between = taps[:, 20:80].mean(1).std(0).mean()  # a tap's level from tap to tap
    assert np.sqrt(0.27**2 + 1 / 12) <= within <= np.sqrt(0.46**2 + 1 / 12)
    assert 0.33 <= between <= 0.85
