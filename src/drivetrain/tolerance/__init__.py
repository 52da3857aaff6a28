"""Manufacturing tolerances of magnetic gears: sampling, the perturbed gear, the ``tolerance`` study."""
