"""``python cli_driver.py RUNNER ARGS...``: the ``ecaaf`` command with the campaign's default
runner replaced by ``RUNNER`` ("module:function"), for tests that run the command in a real
subprocess (not part of the package)."""

import sys

import ecaaf.experiments.campaign as campaign
from ecaaf.cli import main

if __name__ == "__main__":
    campaign.DEFAULT_RUNNER = sys.argv[1]
    sys.exit(main(sys.argv[2:]))
