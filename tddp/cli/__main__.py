"""``python -m tddp.cli``: the ``tddp`` command."""

from tddp.cli import main

main()
