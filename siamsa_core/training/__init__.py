"""Training pipeline of SiamSA (spec section 8), separate from the network and the tracker.

``config`` (typed settings and presets), ``sources`` (data readers), ``pairs`` (Siamese pair
sampling and augmentation), ``labels`` and ``losses`` (targets and losses of every head),
``engine`` (optimiser, schedule, distributed loop, checkpoints, validation).
"""
