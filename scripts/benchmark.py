#!/usr/bin/env python
"""Benchmark the CLIC control tick and whole simulations (see --help).

The program is ``clic.cli.bench``, installed as the command ``clic-bench``; this file runs it from a
checkout.
"""

import sys

from clic.cli.bench import main

if __name__ == "__main__":
    sys.exit(main())
