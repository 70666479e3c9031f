"""``python -m chutefem``: the same command line as ``chutefem``."""

from .cli import main

main()
