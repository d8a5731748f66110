"""Scene caches as torch data: building a missing cache, the Dataset and the Lightning DataModule."""
