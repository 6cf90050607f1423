"""The task: objects on the table and the sensor's pose relative to their edge."""

from palpate.exploration.objects import Circle, Contour, EdgePose

__all__ = ["Circle", "Contour", "EdgePose"]
