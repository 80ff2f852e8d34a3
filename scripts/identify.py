#!/usr/bin/env python
"""Identify a robot's parameters from a log of t, q, dq and tau (see --help).

The program is ``clic.cli.identify``, installed as the command ``clic-identify``; this file runs
it from a checkout.
"""

import sys

from clic.cli.identify import main

if __name__ == "__main__":
    sys.exit(main())
