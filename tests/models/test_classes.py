import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numpyro import handlers
from numpyro.infer import Predictive

from palpate.models import ClassSpace

SPACE = ClassSpace()


def test_sizes_and_units():
    assert SPACE.n_classes == 1296
    np.testing.assert_allclose(SPACE.angles_deg, np.arange(0, 360, 5))
    assert SPACE.displacements_mm.shape == (90,)
    np.testing.assert_allclose(np.diff(SPACE.displacements_mm), 0.2, atol=1e-9)
    # a position class's centre is the mean displacement of its 5 steps
    np.testing.assert_allclose(SPACE.positions_mm, np.arange(18) + 0.4, atol=1e-9)


def test_index_round_trip():
    index = jnp.arange(SPACE.n_classes)
    position, angle = SPACE.position_class(index), SPACE.angle_class(index)
    assert set(np.asarray(position)) == set(range(18))
    assert set(np.asarray(angle)) == set(range(72))
    np.testing.assert_array_equal(SPACE.index(position, angle), index)
    np.testing.assert_allclose(SPACE.angle_deg_of(index), np.asarray(angle) * 5.0)
    np.testing.assert_allclose(SPACE.position_mm_of(index), np.asarray(position) + 0.4, atol=1e-6)


def test_belief_reshapes_angle_major():
    belief = jnp.arange(SPACE.n_classes).reshape(SPACE.n_angles, SPACE.n_positions)
    assert int(belief[7, 3]) == int(SPACE.index(3, 7))


@pytest.mark.parametrize(
    "angle_deg, displacement_mm, angle_class, position_class",
    [(0.0, 0.0, 0, 0), (357.6, 0.0, 0, 0), (7.4, 17.8, 1, 17), (-5.0, 9.99, 71, 9),
     (180.0, -3.0, 36, 0), (90.0, 30.0, 18, 17)],
)  # fmt: skip
def test_class_of_physical_pose(angle_deg, displacement_mm, angle_class, position_class):
    expected = SPACE.index(position_class, angle_class)
    assert int(SPACE.class_of(angle_deg, displacement_mm)) == expected


def _enumerate_hierarchy(space, **priors):
    """Log joint of the numpyro hierarchy at every (angle, position): brute-force enumeration."""
    angle, position = np.meshgrid(np.arange(space.n_angles), np.arange(space.n_positions),
                                  indexing="ij")  # fmt: skip
    data = {"angle": jnp.asarray(angle.ravel()), "position": jnp.asarray(position.ravel())}
    with handlers.seed(rng_seed=0), handlers.condition(data=data):
        trace = handlers.trace(space.hierarchy).get_trace(**priors)
    log_joint = trace["angle"]["fn"].log_prob(data["angle"])
    log_joint = log_joint + trace["position"]["fn"].log_prob(data["position"])
    np.testing.assert_array_equal(
        trace["class"]["value"], space.index(data["position"], data["angle"])
    )
    return log_joint


def test_uniform_hierarchy_matches_closed_form():
    log_joint = _enumerate_hierarchy(SPACE)
    np.testing.assert_allclose(log_joint, -np.log(1296.0), rtol=1e-6)
    np.testing.assert_allclose(SPACE.log_prior(), log_joint, rtol=1e-6)


def test_informative_hierarchy_matches_closed_form():
    rng = np.random.default_rng(0)
    angle_probs = rng.dirichlet(np.ones(SPACE.n_angles))
    position_probs = rng.dirichlet(np.ones(SPACE.n_positions), size=SPACE.n_angles)
    log_joint = _enumerate_hierarchy(SPACE, angle_probs=angle_probs, position_probs=position_probs)
    np.testing.assert_allclose(
        SPACE.log_prior(angle_probs, position_probs), log_joint, rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(jnp.exp(log_joint).sum(), 1.0, rtol=1e-5)


def test_hierarchy_samples_follow_prior():
    space = ClassSpace(n_angles=4, n_positions=3, steps_per_position=1, edge_mm=1.5)
    angle_probs = np.array([0.1, 0.2, 0.3, 0.4])
    position_probs = np.array([0.5, 0.3, 0.2])
    predictive = Predictive(space.hierarchy, num_samples=20000)
    draws = predictive(jax.random.PRNGKey(1), angle_probs, position_probs)["class"]
    freq = np.bincount(np.asarray(draws), minlength=space.n_classes) / draws.size
    expected = np.exp(np.asarray(space.log_prior(angle_probs, position_probs)))
    np.testing.assert_allclose(freq, expected, atol=0.012)
