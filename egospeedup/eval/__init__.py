"""Closed-loop evaluation: trial statistics (:mod:`.stats`) and report rendering (:mod:`.report`)."""
