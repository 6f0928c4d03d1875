"""Helpers shared by the environment tests."""

import numpy as np


def rollout(env, actions, seed):
    """Observations, rewards and infos of one seeded episode prefix."""
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info))
        if term or trunc:
            break
    return out


def assert_same(run1, run2):
    assert len(run1) == len(run2)
    for (o1, r1, i1), (o2, r2, i2) in zip(run1, run2, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        assert i1 == i2


def random_actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 1)).astype(np.float32)


def assert_all_parameters_changed(before, model):
    """Every policy parameter moved from its snapshot ``before`` during training."""
    after = list(model.policy.parameters())
    assert all(
        not np.array_equal(b.numpy(), a.detach().numpy())
        for b, a in zip(before, after, strict=True)
    )
