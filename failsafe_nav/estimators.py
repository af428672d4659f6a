"""``python -m failsafe_nav.estimators``: the estimator tables (their code: ``failsafe_nav/tools/estimators.py``)."""

from failsafe_nav.tools.estimators import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
