#!/usr/bin/env python
"""Run the robustness study, CLIC against the baselines under each factor (see --help).

The program is ``clic.cli.robustness``, installed as the command ``clic-robustness``; this file
runs it from a checkout.
"""

import sys

from clic.cli.robustness import main

if __name__ == "__main__":
    sys.exit(main())
