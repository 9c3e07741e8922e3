"""Shared, mechanism-independent pieces of tendonsim.

The mechanism packages (`jaxtensegrity`, `jaxgripper`) import from here; this
package imports none of them. It holds what both need once: the pytree <-> JSON
helpers with validation, the smooth one-sided functions used by the force laws,
and the error type the command line turns into one-line messages.
"""

__version__ = "0.1.0"
