"""Sweep reporting for ``failsafe_nav.report``: finding a sweep's runs and aggregating them
(``aggregate``), rliable statistics (``statistics``), plots (``plots``) and markdown tables
(``markdown``)."""
