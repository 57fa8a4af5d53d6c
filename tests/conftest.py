import surfels  # noqa: F401  (sets numba's threading-layer defaults before any kernel runs)
