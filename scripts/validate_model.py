#!/usr/bin/env python
"""Check a robot's dynamics and regressors against independent references (see --help).

The program is ``clic.cli.validate``, installed as the command ``clic-validate``; this file runs it from a
checkout.
"""

import sys

from clic.cli.validate import main

if __name__ == "__main__":
    sys.exit(main())
