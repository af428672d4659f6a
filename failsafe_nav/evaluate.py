"""``python -m failsafe_nav.evaluate checkpoint=PATH [overrides]``: evaluate a trained policy.

``checkpoint`` is a training run dir (its ``best.pt``, else ``latest.pt``) or a checkpoint file.
The config is the training run's own overrides (its ``.hydra/overrides.yaml``, so the same maps,
env and reward) followed by this command's, which win: ``localiser=particle_filter`` evaluates a
policy trained with ground truth under the particle filter.
"""

from __future__ import annotations

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from failsafe_nav.config.cli import hydra_main


def evaluate(cfg: DictConfig, output_dir: str) -> dict:
    # imported here, not at the top: the library imports torch, which --help, tab completion and a
    # config error must not wait for (docs/performance.md, start-up)
    from failsafe_nav.training.commands import evaluate_command

    hydra = HydraConfig.get()
    return evaluate_command(cfg, output_dir, list(hydra.overrides.task), list(hydra.searchpath))


main = hydra_main("evaluate")(evaluate)

if __name__ == "__main__":
    main()
