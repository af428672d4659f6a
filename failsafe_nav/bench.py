"""``python -m failsafe_nav.bench``: the benchmark command (its code: ``failsafe_nav/tools/bench.py``)."""

from failsafe_nav.tools.bench import console_main, main

__all__ = ["console_main", "main"]

if __name__ == "__main__":
    main()
