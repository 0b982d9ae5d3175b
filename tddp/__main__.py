"""``python -m tddp``: the ``tddp`` command."""

from tddp.cli import main

main()
