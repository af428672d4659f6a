"""``python -m failsafe_nav.train [overrides]``: train a navigator (agent=dqn|drqn|ppo; Hydra entry point).

``resume=RUN_DIR`` continues a run in place; a run whose output dir already holds its own
checkpoint (a requeued cluster job, the same sweep started again) continues from it
(``train.auto_resume``).
"""

from __future__ import annotations

from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from failsafe_nav.config.cli import hydra_main


def train(cfg: DictConfig, output_dir: str) -> dict:
    # imported here, not at the top: the library imports torch, which --help, tab completion and a
    # config error must not wait for (docs/performance.md, start-up)
    from failsafe_nav.training.commands import train_command

    hydra = HydraConfig.get()
    return train_command(cfg, output_dir, list(hydra.overrides.task), multirun=hydra.mode == RunMode.MULTIRUN)


main = hydra_main("config")(train)

if __name__ == "__main__":
    main()
