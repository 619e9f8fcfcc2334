"""Standard MARL learners on the suite (issue 18): ``python -m benchmarks.marl.<learner>``, one
command per (learner, scenario, seed) cell, and ``python -m benchmarks.marl.run_table`` for the
whole table. docs/marl_benchmark.md describes them."""
