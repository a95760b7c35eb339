"""nirsflow: fNIRS + behavioural analysis of teleoperation studies.

The analysis half of the project (see ``docs/design.md``). It never imports
``sim``: everything here must run on real recordings with the simulator absent.
"""

import logging

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = ["__version__"]
