#!/usr/bin/env python
"""Reproduce the paper's simulations (Figs 2-8) and check its claims (see --help).

The program is ``clic.cli.reproduce``, installed as the command ``clic-reproduce``; this file runs it from a
checkout.
"""

import sys

from clic.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main())
