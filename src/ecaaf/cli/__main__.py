import sys

from ecaaf.cli import main

sys.exit(main())
