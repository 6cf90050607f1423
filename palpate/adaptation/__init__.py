"""Forward model, PIG learning of the angle shift, confidence and strategies (to come)."""
