"""Co-simulation master (fmpy-driven), system files, experiments, metrics, plots and CLI."""

__version__ = "0.1.0"
