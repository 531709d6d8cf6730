"""Plant models (the paper's two-link arm, a reference trajectory generator) and their FMU slaves.

Pure numpy apart from the FMU slave modules.
"""

__version__ = "0.1.0"
