"""The tracker: crops, scale-aware anchors, input checks and the inference-backend seam."""
