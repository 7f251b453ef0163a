"""Applications on top of the library: the ``plan.py`` CLI, figures and the OMPL benchmark."""
