"""Child process for test_bag.py: ``suture-perception replay ...`` through ``cli.main``.

Only the ``replay`` subcommand is registered, so this test exercises the dispatcher's
real argument parsing and error handling (exit 2, one line) for ``bag.py`` without
depending on the other subcommands' modules. The full CLI is covered by test_colcon.py.
"""
import sys

from suture_perception import cli

cli.SUBCOMMANDS = {"replay": cli.SUBCOMMANDS["replay"]}
sys.exit(cli.main(sys.argv[1:]))
