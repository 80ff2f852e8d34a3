"""Many runs: studies on Dask, the paper's batch, the robustness study, the benchmarks.

:mod:`.engine` (one batch engine: local or remote Dask, in-process for zero workers, Ctrl-C,
locking), :mod:`.study` (TOML studies: expansion, resumable tables, summaries),
:mod:`.reproduction` and :mod:`.report` (the paper's runs and claims), :mod:`.robustness`
(one factor at a time), :mod:`.benchmark` (speed).
"""
