#!/usr/bin/env python
"""Run a study, a parameter sweep or Monte Carlo on Dask (see --help).

The program is ``clic.cli.study``, installed as the command ``clic-study``; this file runs it
from a checkout.
"""

import sys

from clic.cli.study import main

if __name__ == "__main__":
    sys.exit(main())
