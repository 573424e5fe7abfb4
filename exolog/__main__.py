"""``python -m exolog``: the command line."""

from .cli import main

main(prog_name="exolog")
