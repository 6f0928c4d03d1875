"""Asymmetric actor-critic: the critic reads the true state, the actor the sensors.

Trained on ``privileged=True`` environments (``vivenv.envs.privileged``),
whose observation is ``{"obs": <sensors>, "privileged": <true model state>}``.
``AsymmetricPolicy`` is SB3's ``MultiInputActorCriticPolicy`` with separate
feature extractors: the actor's (``KeysExtractor(("obs",))``) passes on the
sensor entry only, the critic's the sensors and the privileged state. The
state-value baseline is then a function of the Markov state rather than of a
partial observation, which lowers the variance of PPO's advantages; the
deployed policy still maps sensors to actions.

Deployment (``agents.control.policy.PolicyController``): the controller is
given the sensor observation only; ``deployed_observation`` builds the model's
dict with the privileged entry filled with NaN. The actor never reads it, so
the actions are those of any privileged value bit for bit; if it ever did,
the NaN would reach the action and show. This module lives in ``control``
(not ``training``) because loading a trained model unpickles the policy class.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor

from vivenv.envs.privileged import OBS_KEY, PRIVILEGED_KEY

#: What each half of the network reads.
ACTOR_KEYS = (OBS_KEY,)
CRITIC_KEYS = (OBS_KEY, PRIVILEGED_KEY)
#: Policy keywords this class sets itself.
FIXED_KWARGS = ("share_features_extractor", "features_extractor_class",
                "features_extractor_kwargs")  # fmt: skip


def is_asymmetric(space: Any) -> bool:
    """True for a dict observation space with the sensor and privileged entries."""
    return isinstance(space, spaces.Dict) and set(space.spaces) == set(CRITIC_KEYS)


def check_space(space: Any) -> spaces.Dict:
    """``space`` if it is ``{"obs": Box, "privileged": Box}``, else ValueError."""
    if not is_asymmetric(space) or not all(isinstance(s, spaces.Box) for s in space.values()):
        raise ValueError(
            f"AsymmetricPolicy needs a dict observation {{'obs': Box, 'privileged': Box}} "
            f"(env_kwargs.privileged: true), got {space}"
        )
    return space


def actor_obs_size(space: Any) -> int:
    """Number of observation entries a deployed controller feeds the model."""
    if is_asymmetric(space):
        return int(np.prod(space[OBS_KEY].shape))
    return int(np.prod(space.shape))


def deployed_observation(space: spaces.Dict, obs: Any) -> dict[str, np.ndarray]:
    """The model input of a deployed controller: the sensors, and NaN for the true state.

    ``obs`` is the sensor observation, ``(n_obs,)`` or ``(n_envs, n_obs)``. A
    dict (an environment built with ``privileged=True``) is refused: a
    deployed controller has no true state to pass.
    """
    if isinstance(obs, dict):
        raise ValueError(
            "an asymmetric policy is deployed on the sensor observation only; "
            "got a dict observation (build the env without privileged=True)"
        )
    obs = np.asarray(obs, dtype=np.float32)
    n_priv = int(np.prod(space[PRIVILEGED_KEY].shape))
    unknown = np.full((*obs.shape[:-1], n_priv), np.nan, dtype=np.float32)
    return {OBS_KEY: obs, PRIVILEGED_KEY: unknown}


class KeysExtractor(BaseFeaturesExtractor):
    """The named entries of a dict observation, flattened and concatenated in that order."""

    def __init__(self, observation_space: spaces.Dict, keys: tuple[str, ...]) -> None:
        dims = [get_flattened_obs_dim(observation_space[k]) for k in keys]
        super().__init__(observation_space, features_dim=int(sum(dims)))
        self.keys = tuple(keys)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([th.flatten(observations[k], start_dim=1) for k in self.keys], dim=1)


class AsymmetricMlpExtractor(th.nn.Module):
    """``MlpExtractor``'s policy and value networks on inputs of different widths.

    SB3's ``MlpExtractor`` feeds both networks one feature vector; here the
    policy network takes ``pi_dim`` features (the sensors) and the value
    network ``vf_dim`` (sensors and true state). The layers are SB3's own.
    """

    def __init__(self, pi_dim: int, vf_dim: int, net_arch: Any, activation_fn: type,
                 device: Any) -> None:  # fmt: skip
        super().__init__()
        pi = MlpExtractor(pi_dim, net_arch, activation_fn, device)
        vf = MlpExtractor(vf_dim, net_arch, activation_fn, device)
        self.policy_net, self.value_net = pi.policy_net, vf.value_net
        self.latent_dim_pi, self.latent_dim_vf = pi.latent_dim_pi, vf.latent_dim_vf

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        raise RuntimeError("AsymmetricMlpExtractor: actor and critic read different features")

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class AsymmetricPolicy(MultiInputActorCriticPolicy):
    """PPO policy whose actor reads ``obs["obs"]`` and whose critic reads both entries.

    Takes ``MultiInputActorCriticPolicy``'s keywords (``net_arch``,
    ``activation_fn``, ``log_std_init``, ...) except the feature-extractor
    ones, which it sets: two extractors, never shared.
    """

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Space,
                 lr_schedule: Any, **kwargs: Any) -> None:  # fmt: skip
        check_space(observation_space)
        given = [k for k in FIXED_KWARGS if k in kwargs]
        if given:
            raise ValueError(f"policy_kwargs.{given[0]}: AsymmetricPolicy sets it itself")
        super().__init__(observation_space, action_space, lr_schedule,
                         features_extractor_class=KeysExtractor,
                         features_extractor_kwargs={"keys": ACTOR_KEYS},
                         share_features_extractor=False, **kwargs)  # fmt: skip

    def _build(self, lr_schedule: Any) -> None:
        # The base class made two copies of the actor's extractor; the critic's reads more.
        self.vf_features_extractor = KeysExtractor(self.observation_space, CRITIC_KEYS)
        super()._build(lr_schedule)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = AsymmetricMlpExtractor(
            self.pi_features_extractor.features_dim, self.vf_features_extractor.features_dim,
            self.net_arch, self.activation_fn, self.device,
        )  # fmt: skip

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        for key in FIXED_KWARGS:  # set by __init__, which refuses them
            data.pop(key, None)
        return data
