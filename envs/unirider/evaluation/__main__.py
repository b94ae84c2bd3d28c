"""``python -m unirider.evaluation [NAME] …``: the evaluation, or one of its subcommands
(``unirider.evaluation.cli.SUBCOMMANDS``: ``suite``, ``push-curve``, ``dataset``), exactly as the
console script ``unirider-evaluate`` runs them."""

from unirider.evaluation.cli import SUBCOMMANDS, main

__all__ = ["SUBCOMMANDS", "main"]

if __name__ == "__main__":
    raise SystemExit(main(prog="python -m unirider.evaluation"))
