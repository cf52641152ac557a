"""``python -m stagelab ...``: the ``stagelab`` command line, as the console script runs it (:func:`stagelab.cli.main`)."""

from stagelab.cli import main

if __name__ == "__main__":
    main()
