"""The evaluation toolkit of unirider, built on the environment front (``unirider``)."""
