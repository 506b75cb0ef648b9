"""Where to look: one face of the newest frame, sampled from softmax(beta * score)."""

from gazed.attention.fixation import (
    Attention,
    Choice,
    Face,
    decision_score,
    pixel_to_angles,
    should_move,
    softmax,
)

__all__ = ["Attention", "Choice", "Face", "decision_score", "pixel_to_angles", "should_move", "softmax"]
