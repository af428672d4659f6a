"""What an evaluation leaves and how it reads: one evaluation written to its folder (``run_folder``)
with its references on the same episodes (``references``), what the commands print of it
(``printout``) and its stop-rule figure (``stop_rule_figure``); and for ``failsafe_nav.report``, a
sweep's runs found and aggregated (``aggregate``), rliable statistics (``statistics``), plots
(``plots``) and markdown tables (``markdown``)."""
