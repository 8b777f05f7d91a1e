"""Scripted stability studies: sweeps with continued equilibria and tracked modes, exact eigenvalue
sensitivities through the equilibrium, critical parameters; serial, in processes or on Dask."""

from .critical import CriticalPoint, critical
from .grid import Grid, grid, points
from .plots import plot_modes, plot_root_locus, plot_stability_map
from .sensitivity import Sensitivity, sensitivity
from .sweep import EXECUTORS, Sweep, sweep
from .tracking import mac

__all__ = ["EXECUTORS", "CriticalPoint", "Grid", "Sensitivity", "Sweep", "critical", "grid", "mac", "plot_modes", "plot_root_locus",
           "plot_stability_map", "points", "sensitivity", "sweep"]
