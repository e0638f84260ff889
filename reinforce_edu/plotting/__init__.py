"""Plotting helpers of the book: grid worlds, estimates and training curves (matplotlib, no plt.show)."""

from .grid import *
from .estimates import *
from .training import *
from .groups import *
