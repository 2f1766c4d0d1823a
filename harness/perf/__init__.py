"""Performance tracking: runs compared metric by metric against a committed baseline.

`rules` says how each metric is judged, `compare` judges two runs and prints the table,
`baseline` keeps the committed reference run, `history` the per-machine trend, `ab` times two
revisions interleaved in one job, `identity` hashes what produced each experiment's numbers, and
`commands` is their command line (`python -m harness compare|baseline|history|ab`).
"""
