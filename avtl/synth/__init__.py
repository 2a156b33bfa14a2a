"""The synthetic crossing world: street images, crossing audio and labelled robot videos.

Every generator takes a seed and is deterministic: the same seed and options give the same pixels, samples
and labels.
"""
