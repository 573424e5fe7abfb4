"""``python -m exolog``: the command line, as the ``exolog`` script."""

from .cli import main

main()
