"""Speed benchmarks of the hot path and their table (issue 7; ``docs/performance.md``).

``pytest benchmarks/perf --benchmark-only --benchmark-json .benchmarks/speed.json`` times one
estimator update, one plant step, one controller call and the raw compiled kernels, each next
to its pure-Python reference; ``python -m benchmarks.perf.table .benchmarks/speed.json``
prints the markdown table and checks the targets of :data:`benchmarks.perf.table.TARGETS_US`.
"""
