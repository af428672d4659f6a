"""No traceback from any override: seeded draws of overrides over every key of the composed config.

Each draw picks an option of each component group, a key of that composition (nested component keys
included) and a bad or odd value for it (wrong types, out of range, huge, NaN and inf, empty and null,
lists, deletions, new keys), then runs the start-up path a command runs before its first frame:
compose, validate, the memory estimate and building every part (a :class:`Trainer`, or a planner and
its env). It must end cleanly or with one of the user errors the commands print as one line and exit
2 for; anything else would be a traceback. ``FAILSAFE_NAV_FUZZ_DRAWS`` sets the number of draws (a
few hundred here; thousands in a long run).
"""

import functools
import os
import tempfile
from collections import Counter

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, MissingConfigException
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import DictConfig, OmegaConf

from failsafe_nav import ConfigError, load_config
from failsafe_nav.arguments import build_from
from failsafe_nav.config import config_dir
from failsafe_nav.config.compose import group_options
from failsafe_nav.config.schema import register_all
from failsafe_nav.training.trainer import Trainer

pytestmark = pytest.mark.slow

DRAWS = int(os.environ.get("FAILSAFE_NAV_FUZZ_DRAWS", "200"))
GROUPS = ("localiser", "map", "agent", "reward")
VALUES = ("abc", "-1", "0", "1", "-0.5", "1e12", "99999999999", "nan", "inf", "-inf", "''", "null", "[]")
VALUES += ("[1,2]", "[abc]", "{}", "true", "{a: 1}")
# small enough that a draw that passes builds in well under a second
TINY = ("env.num_envs=2", "train.validation_episodes=2", "eval.episodes=2", "recorder=none", "train.progress_bar=false")
# the composition errors the commands print as one line (config.cli.one_line_composition_errors)
ONE_LINE = (ConfigError, ConfigCompositionException, MissingConfigException)


@functools.cache
def keys_under(option: str | None) -> tuple[str, ...]:
    """Every key (containers and leaves) of the config composed with the one group ``option``
    (``localiser=particle_filter``; None: the defaults), not validated: an option may need a key of
    its own, such as map=file's path."""
    register_all()
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[*([option] if option else []), *TINY])
    found = []

    def walk(node: DictConfig, prefix: str) -> None:
        for key, value in node.items_ex(resolve=False):
            path = f"{prefix}.{key}" if prefix else str(key)
            found.append(path)
            if isinstance(value, DictConfig):  # a list is set as a whole
                walk(value, path)

    walk(cfg, "")
    return tuple(found)


def keys_of(options: tuple[str, ...]) -> tuple[str, ...]:
    """The keys of the composition of ``options`` (one per group): each group's node as its option
    composes it, the rest as the defaults do. One composition per option, not per drawn combination
    (the draws' combinations are nearly all distinct, and a composition costs about half a second)."""
    groups = {option.split("=")[0] for option in options}
    keys = [key for key in keys_under(None) if key.split(".")[0] not in groups]
    for option in options:
        group = option.split("=")[0]
        keys += [key for key in keys_under(option) if key.split(".")[0] == group]
    return tuple(keys)


def start_up(overrides: list[str]) -> None:
    """What a command does before its first frame; a user error propagates."""
    cfg = load_config(overrides)
    with tempfile.TemporaryDirectory() as folder:
        if cfg.agent.get("_target_", "").endswith("Planner"):
            build_from(cfg.agent)  # a planner evaluates only: it builds, and needs no trainer
        else:
            trainer = Trainer(cfg, folder)
            trainer.env.close()


@st.composite
def overrides(draw) -> list[str]:
    options = tuple(f"{group}={draw(st.sampled_from(group_options(group)))}" for group in GROUPS)
    key = draw(st.sampled_from(keys_of(options)))
    value = draw(st.sampled_from(VALUES))
    form = draw(st.sampled_from(("set", "set", "set", "delete", "add", "force")))
    override = {
        "set": f"{key}={value}",
        "delete": f"~{key}",
        "add": f"+{key}.extra={value}",
        "force": f"++{key}={value}",
    }
    return [*options, *TINY, override[form]]


def start_up_outcome(drawn: list[str]) -> str:
    """``built`` or ``refused`` (a user error in one line); anything else raises, as the command would."""
    try:
        start_up(drawn)
    except ONE_LINE as err:
        message = str(err).strip()
        assert message and not (isinstance(err, ConfigError) and "\n" in message), (drawn, message)
        return "refused"
    return "built"


def test_no_override_ends_in_a_traceback():
    outcomes = Counter()

    @settings(
        max_examples=DRAWS,
        derandomize=True,  # seeded: the same draws every run
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        database=None,
    )
    @given(overrides())
    def draw(drawn):
        outcomes[start_up_outcome(drawn)] += 1

    draw()
    # the draws reach both ends: most single odd values are refused by design (181 of the 200 seeded
    # draws), and the ones that start up (19) exercise the memory estimate and the build
    assert outcomes["built"] >= DRAWS // 20 and outcomes["refused"] >= DRAWS // 20, outcomes


def test_the_draws_reach_nested_component_keys():
    keys = keys_of(("localiser=particle_filter", "map=mixed", "agent=dqn", "reward=failsafe"))
    assert {"localiser.num_particles", "map.components", "agent.hidden_sizes", "reward.goal_tolerance"} <= set(keys)
    assert any(k.startswith("map.components.") and k.count(".") >= 3 for k in keys)
    assert OmegaConf.is_config(load_config(list(TINY)))
