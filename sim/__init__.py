"""sim: simulator of the subsea teleoperation study (paper III, IV).

May import ``nirsflow`` (log schemas, extinction coefficients, MBLL); never
the reverse.
"""

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())
