"""Watching riders: ``unirider-view`` opens a Rerun recording of an evaluation
(``unirider.viewer.view``; recordings are written by ``unirider.evaluation.recording``), and
``unirider-live`` serves a page where a rider rides in real time and a user pushes it
(``unirider.viewer.session``: the rider and its clock; ``unirider.viewer.live``: the page).
Both need the optional extra ``viewer`` (``pip install 'unirider[viewer]'``)."""
