#!/usr/bin/env python
"""Simulate a closed-loop run and animate it in Meshcat, the main job (see --help).

The program is ``clic_viz.cli``, installed as the command ``clic-animate``; this file runs it from a
checkout.
"""

import sys

from clic_viz.cli import main

if __name__ == "__main__":
    sys.exit(main())
