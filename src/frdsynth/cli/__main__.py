"""``python -m frdsynth.cli``: the same as the ``frdsynth`` command."""

from . import main

main(prog_name="frdsynth")
