"""Training side of the grasp networks: labels, augmentation, datasets, trainer, evaluation.

Modules that need torch (trainer) import it themselves; labels / augment / datasets / evaluate
are numpy + OpenCV only.
"""
