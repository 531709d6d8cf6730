"""IT2-AFSTC, FSTC and FSMC controllers: fuzzy core, control laws and their FMU slaves.

Pure numpy apart from the FMU slave modules; importing this package imports no FMI code.
"""

__version__ = "0.1.0"
