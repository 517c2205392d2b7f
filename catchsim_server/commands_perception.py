"""Perception and thrower commands: throw, tracker samples, camera images, ground truth."""
