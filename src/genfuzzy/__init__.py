"""genfuzzy: genetic-fuzzy inverse identification and online inverse control of a robot arm.

A reference implementation of A. A. Ali and E. A. Abd, "Genetic-Fuzzy Inverse Controller for a
Robot Arm Suitable for On Line Applications" (2005), and beyond.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
