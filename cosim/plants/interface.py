"""The signal names every plant shares; the loop wires plants by these and nothing else.

Defined in :mod:`cosim.config.names` (the input files name them too, and the configuration layer
sits below the plants); this module is where the blocks take them from.
"""

from cosim.config.names import COMMAND_NAMES, OUTPUT_NAMES, SURFACES

__all__ = ["COMMAND_NAMES", "OUTPUT_NAMES", "SURFACES"]
