"""Real robot logs read into arrays (the UTIAS MRCLAM format: :mod:`estimation.datasets.mrclam`)."""
