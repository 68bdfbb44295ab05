"""SPARC Studio: a robot learns social action selection under a human supervisor's countdown."""

__version__ = "0.1.0"
