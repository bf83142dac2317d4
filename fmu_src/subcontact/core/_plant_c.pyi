"""Type stub of the Cython extension module _plant_c, built by setup.py from _plant_c.pyx.

Its functions take and return Python floats and tuples of them, documented in the .pyx."""

from typing import Any

def __getattr__(name: str) -> Any: ...
