"""Ready-made set-ups of the seed's test cases and applications."""
