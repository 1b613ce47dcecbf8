"""shiftsynth: controller synthesis by input-sequence (shift) abstractions.

The method is that of Zamani, Tkachev and Abate, "Towards Scalable Synthesis
of Stochastic Control Systems": for an incrementally stable stochastic system a
symbolic state is the sequence of the last N inputs, its transitions are a
shift, and its output is the state reached from a source state. The pipeline
is ``specs -> abstractor -> solvers -> exporters / refine``, orchestrated by
:mod:`shiftsynth.cli`.
"""

__version__ = "0.1.0"

__all__ = ("__version__",)
