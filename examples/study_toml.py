"""A study from a TOML file: a grid over CLIC's learning rate and the sensors' noise.

    python examples/study_toml.py [--workers N] [OUT]

Each run of ``gain_sweep.toml`` is a row of ``OUT/runs.csv`` (default: a temporary folder) as
soon as it finishes; running again skips the finished ones. ``--workers 0`` (the default here)
runs in this process; ``--workers 2`` on a local Dask cluster (``pip install -e ".[study]"``),
the engine every clic study, the paper's batch and the robustness study run on.
"""

import argparse
import tempfile
from pathlib import Path

from clic.studies.engine import Engine
from clic.studies.study import load_study, read_rows, run_study

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("out", nargs="?", help="the study's folder (default: a temporary one)")
parser.add_argument("--workers", type=int, default=0, help="Dask workers (0: in this process)")
args = parser.parse_args()

study = load_study(Path(__file__).with_name("gain_sweep.toml"))
with tempfile.TemporaryDirectory() as tmp:
    table = run_study(study, args.out or tmp, Engine(workers=args.workers))
    rows = sorted(read_rows(table), key=lambda row: (float(row["noise"]), float(row["gamma"])))
    print(f"{'noise':>5s} {'gamma':>5s} {'max |e| last 2 s':>17s} {'theta error':>11s}")
    for row in rows:
        print(f"{row['noise']:>5s} {row['gamma']:>5s} {float(row['e_max_last2s']):17.4f} "
              f"{float(row['theta_rel_error']):11.2%}")
