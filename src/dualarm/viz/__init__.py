"""Seeing a run: animations (:mod:`.animate`), field pictures (:mod:`.field`) and the
interactive HTML page (:mod:`.view`)."""
