"""``python -m unirider.evaluation``: the evaluation command (``unirider.evaluation.cli``)."""

from unirider.evaluation.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
