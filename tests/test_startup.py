"""Start-up without torch: the shipped options' schemas from the cache, and a fast, complete --help."""

import dataclasses
import os
import subprocess
import sys
import typing
from typing import Annotated

import pytest
from omegaconf import OmegaConf

from failsafe_nav.arguments import Check, at_least
from failsafe_nav.config.schema import shipped_options
from failsafe_nav.config.schema_cache import PACKAGE, live_schemas, shipped_schemas, sources_digest, type_spec
from tests.helpers import run_main


def shape_of(schema) -> tuple:
    """What a schema means to a config: each field's type with its checks (as the cache writes them)
    and the defaults it composes to."""
    hints = typing.get_type_hints(schema, include_extras=True)
    types = [(f.name, type_spec(hints[f.name])) for f in dataclasses.fields(schema)]
    return types, OmegaConf.to_container(OmegaConf.structured(schema))


def test_the_cached_schemas_are_the_classes_own(tmp_path):
    options = list(shipped_options(PACKAGE / "conf"))
    live = live_schemas(options)
    written = shipped_schemas(options, cache_dir=tmp_path)  # cold: built from the classes, then written
    (cache,) = tmp_path.glob("schemas-*.json")
    read = shipped_schemas(options, cache_dir=tmp_path)  # warm: read back from the file
    assert len(live) == len(read) == len(options) > 20
    for (group, name, schema), (_, _, again), (_, _, cached) in zip(live, written, read):
        assert again is schema  # the cold path returns the classes' own schemas
        assert cached is not schema and shape_of(cached) == shape_of(schema), (group, name)
    # a cached check still refuses what the class's refuses
    particle_filter = next(s for g, n, s in read if (g, n) == ("localiser", "particle_filter"))
    checks = typing_checks(particle_filter, "num_particles")
    assert [c.passes(0) for c in checks] == [False] and [c.passes(1) for c in checks] == [True]
    assert cache.stat().st_size > 1000


def typing_checks(schema, name: str) -> list[Check]:
    hint = typing.get_type_hints(schema, include_extras=True)[name]
    return [m for m in hint.__metadata__ if isinstance(m, Check)]


@dataclasses.dataclass
class OddConfig:
    """A schema with a check the cache cannot write down (a bare lambda, no factory)."""

    anything: Annotated[int, Check(lambda v: v != 3, "not 3")] = 1
    counted: Annotated[int, at_least(1)] = 2


def test_an_uncacheable_schema_is_built_from_its_class_and_nothing_is_written(tmp_path):
    options = [("map", "odd", f"{__name__}.OddConfig")]
    assert shipped_schemas(options, cache_dir=tmp_path) == [("map", "odd", OddConfig)]
    assert list(tmp_path.iterdir()) == []


def test_an_edited_source_or_option_is_never_read_from_a_stale_cache(tmp_path):
    package = tmp_path / "pkg"
    (package / "conf" / "map").mkdir(parents=True)
    (package / "a.py").write_text("def f(x: int = 1): ...\n")
    (package / "conf" / "map" / "m.yaml").write_text("size: 1\n")
    first = sources_digest(package)
    (package / "a.py").write_text("def f(x: int = 2): ...\n")
    second = sources_digest(package)
    (package / "conf" / "map" / "m.yaml").write_text("size: 2\n")
    assert len({first, second, sources_digest(package)}) == 3
    assert sources_digest(PACKAGE) == sources_digest(PACKAGE)


@pytest.mark.slow  # two fresh interpreters, the first building the cache from the classes
def test_a_warm_help_imports_no_torch_and_lists_the_same_options(tmp_path):
    environment = {**os.environ, "XDG_CACHE_HOME": str(tmp_path)}
    command = [sys.executable, "-X", "importtime", "-m", "failsafe_nav.train", "--help"]
    cold = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=300)
    warm = subprocess.run(command, env=environment, capture_output=True, text=True, timeout=300)
    assert cold.returncode == warm.returncode == 0
    assert cold.stdout == warm.stdout and "localiser: dead_reckoning, ekf_slam" in warm.stdout

    def imported(result) -> set[str]:
        return {line.split("|")[-1].strip() for line in result.stderr.splitlines() if line.startswith("import time")}

    assert "torch" in imported(cold)  # the cold start-up built the schemas from the classes
    assert not {"torch", "tensordict", "torchrl"} & imported(warm)


def test_help_lists_the_options_of_the_commands_own_search_path(tmp_path):
    (tmp_path / "map").mkdir()
    (tmp_path / "map" / "ring.yaml").write_text("_target_: my_maps.RingMap\n")
    (tmp_path / "localiser").mkdir()
    (tmp_path / "localiser" / "labelled.yaml").write_text("_target_: my_filters.Labelled\n")
    result = run_main("failsafe_nav.train", "--help", f"hydra.searchpath=[file://{tmp_path}]")
    assert result.returncode == 0, result.stderr
    lines = {line.split(":")[0].strip(): line for line in result.stdout.splitlines() if ": " in line}
    assert "ring" in lines["map"].split(": ")[1].split(", ") and "mixed" in lines["map"]
    assert "labelled" in lines["localiser"]
    plain = run_main("failsafe_nav.train", "--help")
    assert "ring" not in plain.stdout and "schema" not in plain.stdout.split("Main keys")[0]
