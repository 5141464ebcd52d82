"""The flow-matching action-chunk policy: dataset, normaliser, network, loss and sampler,
training, checkpoints. Imports torch; nothing in ``egospeedup.sim`` imports this package."""
