"""Guidance: path following (:mod:`.path`) and mission execution (:mod:`.mission`)."""
