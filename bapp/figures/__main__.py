import sys

from bapp.figures.cli import main

sys.exit(main())
