"""Evaluation: one seeded rollout of the held-out episodes (``rollout``) and the pure reductions of
it, one module per family of figures (``outcomes``, ``localisation``, ``stop_rules``), composed by
``episodes``. Writing an evaluation to a folder, its references and its printout are ``reporting``'s."""

from failsafe_nav.evaluation.episodes import evaluate_policy, run_episodes, summarise
from failsafe_nav.evaluation.outcomes import OUTCOME_RATES, OUTCOMES, classify, wilson_interval

__all__ = ["OUTCOME_RATES", "OUTCOMES", "classify", "evaluate_policy", "run_episodes", "summarise", "wilson_interval"]
