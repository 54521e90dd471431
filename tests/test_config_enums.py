"""String settings of the config dataclasses are typed ``Literal[...]``, and each Literal lists
exactly the values its component accepts: every listed value is accepted, and a value outside
the list is refused where the config is checked (a CLI or type checker reading the annotation
then offers and checks the same choices as the code)."""

from __future__ import annotations

import dataclasses
import typing

import pytest

from jaxloco import commands, env, evaluation, networks, ppo, randomization, rewards, robot, terrain

CONFIGS = (env.EnvConfig, env.ObsScales, env.NoiseConfig, robot.RobotConfig,
           rewards.RewardWeights, randomization.RandomizationConfig, evaluation.EvalConfig,
           networks.NetworkConfig, ppo.PPOConfig, commands.CommandConfig, terrain.TerrainConfig)


def _check_env(**kw):
    env.EnvConfig(**kw)


def _check_commands(**kw):
    commands.CommandConfig(**kw)


def _check_network(**kw):
    networks.make_actor_critic(networks.NetworkConfig(**kw))


def _check_ppo(**kw):
    ppo.make_ppo(networks.make_actor_critic(), ppo.PPOConfig(**kw))


# (config class, field, the function that checks a value of it)
ENUMS = [
    (env.EnvConfig, "stability", _check_env),
    (env.EnvConfig, "terrain_collision", _check_env),
    (env.EnvConfig, "base_height_reference", _check_env),
    (commands.CommandConfig, "mode", _check_commands),
    (networks.NetworkConfig, "encoder", _check_network),
    (networks.NetworkConfig, "activation", _check_network),
    (networks.NetworkConfig, "conv_impl", _check_network),
    (networks.NetworkConfig, "attention_impl", _check_network),
    (networks.NetworkConfig, "compute_dtype", _check_network),
    (networks.NetworkConfig, "matmul_precision", _check_network),
    (ppo.PPOConfig, "schedule", _check_ppo),
    (ppo.PPOConfig, "advantage_normalization", _check_ppo),
]


def _hints(cls) -> dict[str, object]:
    return typing.get_type_hints(cls)


def test_no_config_field_is_a_bare_string():
    bare = [f"{cls.__name__}.{f.name}" for cls in CONFIGS for f in dataclasses.fields(cls)
            if _hints(cls)[f.name] is str]
    assert not bare, f"type these as Literal[...]: {bare}"


@pytest.mark.parametrize(("cls", "field", "check"), ENUMS,
                         ids=[f"{c.__name__}.{f}" for c, f, _ in ENUMS])
def test_the_literal_lists_exactly_the_accepted_values(cls, field, check):
    hint = _hints(cls)[field]
    assert typing.get_origin(hint) is typing.Literal, hint
    values = typing.get_args(hint)
    assert getattr(cls(), field) in values  # the default is one of them
    for value in values:
        check(**{field: value})
    with pytest.raises(ValueError, match=field):
        check(**{field: "no-such-" + field})


def test_build_model_accepts_every_terrain_collision_and_nothing_else():
    assert set(typing.get_args(robot.TerrainCollision)) == set(robot.TERRAIN_COLLISION)
    with pytest.raises(ValueError, match="terrain_collision"):
        robot.build_model(terrain_collision="legs")
