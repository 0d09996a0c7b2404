"""reachlab: optimal control and inverse optimal control of planar arm reaching.

Pure science library (no web, queue or database code); see ``reachlab.arm`` for the model,
``reachlab.costs`` for the eight costs, ``reachlab.ocp`` for the direct solver, ``reachlab.io``
for motion-capture readers and ``reachlab.analysis`` for the paper's motion analysis.
"""

from reachlab.errors import InputError, MarkerMapError, ParameterError, ReachlabError

__version__ = "0.1.0"

__all__ = ["InputError", "MarkerMapError", "ParameterError", "ReachlabError", "__version__"]
