"""Fixtures shared by several test files: a scenario that loads and runs in about a second."""

#: 4 s, two reference periods of 2 s, a 30-row window, two warm-start generations.
TINY = {
    "duration": 4.0,
    "reference": {"period": 2.0},
    "identifier": {"window": 30, "warm_generations": 2},
    "excitation": {"duration": 5.0},
}
#: :data:`TINY` as a scenario file.
TINY_TOML = """\
duration = 4.0
[reference]
period = 2.0
[identifier]
window = 30
warm_generations = 2
[excitation]
duration = 5.0
"""
