"""``python -m aco_bench`` = the ``aco-bench`` command."""

from aco_bench.cli import main

main()
