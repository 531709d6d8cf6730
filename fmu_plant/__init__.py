"""Plant models (the two-link arm of the paper, a reference trajectory generator) and their FMU slaves.

Pure numpy apart from the FMU slave modules.
"""

__version__ = "0.1.0"
